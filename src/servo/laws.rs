//! The control laws of [`super::Ibvs`], each a type of its own with the memory it needs: the
//! classic law (Mono- and Stereo-IBVS: one stage), `switched`'s two stages (a turn about the
//! target's centre, then the hybrid law) and `switched_strict`'s three (the paper's pure
//! rotation, pure translation and hybrid motion). The controller gathers the features and
//! stacks the error; a law turns the stack into a twist.

use std::f64::consts::{FRAC_PI_2, TAU};

use nalgebra::{DMatrix, DVector, Rotation2, Vector2, Vector3, Vector6};

use super::config::{ControllerConfig, ControllerKind, SwitchConfig};
use super::observation::{Goal, Observation, Stage, POINTS};
use crate::camera::StereoRig;

/// Per-image features the law uses this step, and their target-velocity estimates.
pub(super) struct Used {
    pub s: [[Option<Vector2<f64>>; POINTS]; 2],
    pub ff: [[Vector2<f64>; POINTS]; 2],
    pub lost: bool,
}

/// The features in use stacked: e = s − s*, the feed-forward, the interaction matrix, and
/// what the laws decide their stage by.
pub(super) struct Stacked {
    pub e: DVector<f64>,
    pub ff: DVector<f64>,
    pub j: DMatrix<f64>,
    /// The largest feature error, px.
    pub error_px: f64,
    /// The images' rotation against the goal (averaged on the circle), and each image's own.
    pub theta: f64,
    pub image_thetas: [f64; 2],
}

/// What a law reads besides the stack.
pub(super) struct LawInput<'a> {
    pub stack: &'a Stacked,
    pub used: &'a Used,
    pub obs: &'a Observation,
    pub dt: f64,
    pub config: &'a ControllerConfig,
    pub rig: &'a StereoRig,
    pub goal: &'a Goal,
    pub depth: &'a [f64; POINTS],
    pub cameras: &'static [usize],
    /// The twist commanded at the previous step.
    pub last_twist: Vector6<f64>,
}

/// A law's twist, the condition number of the matrix it inverted (NaN: none) and its stage.
pub(super) type Command = (Vector6<f64>, f64, Stage);

/// The law of a controller kind, with its memory.
#[derive(Debug, Clone)]
pub(super) enum Law {
    /// Mono- and Stereo-IBVS: twist = −L⁺·(λ·e + ∂ê/∂t).
    Classic,
    TwoStage(TwoStage),
    ThreeStage(ThreeStage),
}

impl Law {
    pub fn new(kind: ControllerKind) -> Law {
        match kind {
            ControllerKind::Mono | ControllerKind::Stereo => Law::Classic,
            ControllerKind::Switched => Law::TwoStage(TwoStage::default()),
            ControllerKind::SwitchedStrict => Law::ThreeStage(ThreeStage::default()),
        }
    }

    /// The command of this step; None when it cannot be computed (a non-finite feature, depth
    /// or matrix), which stops the arm.
    pub fn command(&mut self, input: &LawInput) -> Option<Command> {
        match self {
            Law::Classic => {
                let s = input.stack;
                let (t, cond) = full_law(&s.j, &s.e, &s.ff, input.config.gain.at(s.error_px))?;
                Some((t, cond, Stage::Hybrid))
            }
            Law::TwoStage(law) => law.command(input),
            Law::ThreeStage(law) => law.command(input),
        }
    }

    /// A switched law's memory (none for the classic law).
    fn memory(&mut self) -> Option<&mut Memory> {
        match self {
            Law::Classic => None,
            Law::TwoStage(law) => Some(&mut law.0),
            Law::ThreeStage(law) => Some(&mut law.0),
        }
    }

    /// A new goal: the stage is chosen afresh (a turn's way and rate are kept).
    pub fn new_goal(&mut self) {
        if let Some(m) = self.memory() {
            m.stage = None;
        }
    }

    /// The target was lost: the arm stops, and a turn starts again from rest.
    pub fn lost(&mut self) {
        if let Some(m) = self.memory() {
            m.stage = Some(Stage::Lost);
            m.turning.rate = 0.0;
        }
    }
}

/// What a switched law remembers from step to step: its stage and the turn in progress.
#[derive(Debug, Clone, Copy, Default)]
pub(super) struct Memory {
    stage: Option<Stage>,
    turning: Turning,
}

/// A turn about the optical axis in progress: which way it goes, whether it was found blocked,
/// and the rate it turns at.
#[derive(Debug, Clone, Copy, Default)]
pub(super) struct Turning {
    /// Frames the rig has not followed the commanded turn.
    blocked_frames: usize,
    /// The sign of ω_z the turn is locked to after the short way was found blocked (a wrist
    /// joint at its limit), or out of the wrist's range from the start.
    lock: Option<f64>,
    /// The turn rate commanded last (rad/s, image frame).
    rate: f64,
}

impl Turning {
    /// The angle the rotation stage turns through: θ, or the long way round (θ ∓ 2π) when the
    /// body reports no room for the short way and room for the long one
    /// ([`Observation::turn_room`]), or once the short way was found blocked (the rig does not
    /// follow the commanded turn: a wrist joint at its limit) for 0.3 s, well past the arm's
    /// acceleration ramp. The way, once chosen, holds until the hybrid stage.
    fn angle(&mut self, input: &LawInput, theta: f64) -> f64 {
        let obs = input.obs;
        // The rig turns by θ (ω_z has its sign). Where the body says the short way is out of
        // the wrist's range and the long way is not, take the long way from the start.
        if let (None, Some([up, down])) = (self.lock, obs.turn_room) {
            let (short, long) = if theta > 0.0 { (up, down) } else { (down, up) };
            let margin = 0.05;
            if theta.abs() + margin > short && TAU - theta.abs() + margin <= long {
                self.lock = Some(-theta.signum());
            }
        }
        // Blocked: the rig turns at under a tenth of the rate asked (as far as the rig's angular
        // speed limit lets it be asked).
        let last = input.last_twist[5];
        let commanded = last.signum() * last.abs().min(input.config.switching.turn_rate_limit);
        let blocked =
            commanded.abs() > 0.1 && obs.rig_twist.is_some_and(|t| t[5] * commanded < 0.1 * commanded * commanded);
        self.blocked_frames = if blocked { self.blocked_frames + 1 } else { 0 };
        if self.lock.is_none() && self.blocked_frames as f64 * input.dt >= 0.3 && theta.abs() > FRAC_PI_2 {
            self.lock = Some(-commanded.signum());
        }
        match self.lock {
            Some(sign) if theta * sign < 0.0 => theta - TAU * theta.signum(),
            _ => theta,
        }
    }
}

/// `switched`: a turn about the target's centre while |θ| is large (with hysteresis), then the
/// hybrid law at its own gain.
#[derive(Debug, Clone, Copy, Default)]
pub(super) struct TwoStage(Memory);

impl TwoStage {
    fn command(&mut self, input: &LawInput) -> Option<Command> {
        let (s, sw) = (input.stack, input.config.switching);
        let th = s.theta.abs().to_degrees();
        let next = match self.0.stage {
            Some(Stage::Rotation) if th >= sw.rotation_exit_deg => Stage::Rotation,
            _ if th > sw.rotation_enter_deg => Stage::Rotation,
            _ => Stage::Hybrid,
        };
        self.0.stage = Some(next);
        if next == Stage::Rotation {
            let turn = self.0.turning.angle(input, s.theta);
            let (t, cond) = self.turn_law(input, turn)?;
            return Some((t, cond, Stage::Rotation));
        }
        self.0.turning.lock = None;
        self.0.turning.rate = 0.0;
        let (t, cond) = full_law(&s.j, &s.e, &s.ff, sw.hybrid_gain.at(s.error_px))?;
        Some((t, cond, Stage::Hybrid))
    }

    /// The rotation stage (see [`super::SwitchConfig`]): the twist whose image velocity best
    /// matches the quadrilateral turning about its centroid at ω(turn) while the error left once
    /// the turn is taken out shrinks at the hybrid gain, the target's motion fed forward.
    /// Returns the twist and the condition number of the stacked interaction matrix.
    fn turn_law(&mut self, input: &LawInput, turn: f64) -> Option<(Vector6<f64>, f64)> {
        let (stack, sw) = (input.stack, input.config.switching);
        let fx = input.rig.left.fx;
        let profile = turn.signum()
            * (sw.rotation_gain * turn.abs()).min((2.0 * sw.turn_accel * turn.abs()).sqrt()).min(sw.turn_rate_limit);
        // The turn speeds up at `turn_accel` at most (the profile itself brakes at it): a rate
        // the arm can follow keeps the turn on the centroid.
        let step = sw.turn_accel * input.dt;
        let last = self.0.turning.rate;
        let rate = if profile.abs() > last.abs() || profile * last < 0.0 {
            profile.clamp(last - step, last + step)
        } else {
            profile
        };
        self.0.turning.rate = rate;
        // Per image, the quadrilateral is its centroid c and its shape turned by θ. Turned back
        // about c, each point q_i = c + R(−θ)(s_i − c) should reach s*_i along q̇_i = −λ(q_i − s*_i)
        // while θ̇ = −ω: differentiating s_i = c + R(θ)(q_i − c) gives, with d_i = s_i − c,
        // ṡ_i = −λ(c − c*) − ω·(−d_y, d_x) − λ(d_i − R(θ)(s*_i − c*)).
        let mut parts: Vec<(Vector2<f64>, Vector2<f64>, Vector2<f64>)> = Vec::new();
        let mut untwisted_px: f64 = 0.0;
        for &c in input.cameras {
            let goal = input.goal.image(c);
            let present: Vec<usize> = (0..POINTS).filter(|&i| input.used.s[c][i].is_some()).collect();
            let cur: Vec<Vector2<f64>> = present.iter().filter_map(|&i| input.used.s[c][i]).collect();
            let des: Vec<Vector2<f64>> = present.iter().map(|&i| goal[i]).collect();
            let n = cur.len().max(1) as f64;
            let theta_c = stack.image_thetas[c];
            let (centre, centre_goal) = (cur.iter().sum::<Vector2<f64>>() / n, des.iter().sum::<Vector2<f64>>() / n);
            let (back, forth) = (Rotation2::new(-theta_c), Rotation2::new(theta_c));
            for (s, sd) in cur.iter().zip(&des) {
                let d = s - centre;
                let shape = d - forth * (sd - centre_goal);
                untwisted_px = untwisted_px.max((centre - centre_goal + back * shape).norm() * fx);
                parts.push((centre - centre_goal, d, shape));
            }
        }
        let lambda = sw.hybrid_gain.at(untwisted_px);
        let mut wanted = DVector::zeros(stack.j.nrows());
        for (row, (offset, d, shape)) in parts.iter().enumerate() {
            let v = -(offset + shape) * lambda - rate * Vector2::new(-d.y, d.x);
            wanted.fixed_rows_mut::<2>(2 * row).copy_from(&v);
        }
        let (pinv, cond) = pinv_cond(&stack.j)?;
        let t = pinv * (wanted - &stack.ff);
        Some((Vector6::from_iterator(t.iter().copied()), cond))
    }
}

/// `switched_strict`, the paper's law: pure rotation while |θ| is large, pure translation while
/// the error the translation can correct is large, the hybrid law near the goal (each with
/// hysteresis).
#[derive(Debug, Clone, Copy, Default)]
pub(super) struct ThreeStage(Memory);

impl ThreeStage {
    fn command(&mut self, input: &LawInput) -> Option<Command> {
        let (s, sw) = (input.stack, input.config.switching);
        let fx = input.rig.left.fx;
        let jv = s.j.columns(0, 3).into_owned();
        let (jv_pinv, jv_cond) = pinv_cond(&jv)?;
        let correctable = &jv * (&jv_pinv * &s.e);
        let e_t = (0..s.e.len() / 2)
            .map(|k| Vector2::new(correctable[2 * k], correctable[2 * k + 1]).norm() * fx)
            .fold(0.0, f64::max);
        match self.select(&sw, s.theta, e_t) {
            Stage::Rotation => {
                // Turn about the line through the target's centre parallel to the optical
                // axis: the quadrilateral turns about its centroid and stays in view.
                // ω_z = λ·θ reduces θ (the image turns by −ω_z); v = p_c × ω.
                let turn = self.0.turning.angle(input, s.theta);
                let omega = Vector3::new(0.0, 0.0, sw.rotation_gain * turn);
                let v = target_centre(input).cross(&omega);
                Some((Vector6::new(v.x, v.y, v.z, omega.x, omega.y, omega.z), f64::NAN, Stage::Rotation))
            }
            Stage::Translation => {
                let v = -jv_pinv * (s.e.scale(sw.translation_gain) + &s.ff);
                Some((Vector6::new(v[0], v[1], v[2], 0.0, 0.0, 0.0), jv_cond, Stage::Translation))
            }
            stage => {
                self.0.turning.lock = None;
                let (t, cond) = full_law(&s.j, &s.e, &s.ff, input.config.gain.at(s.error_px))?;
                Some((t, cond, stage))
            }
        }
    }

    /// The three-stage rule with its hysteresis.
    fn select(&mut self, s: &SwitchConfig, theta: f64, error_px: f64) -> Stage {
        let th = theta.abs().to_degrees();
        let next = match self.0.stage {
            None | Some(Stage::Lost) => {
                if th > s.rotation_enter_deg {
                    Stage::Rotation
                } else if error_px > s.hybrid_enter_px {
                    Stage::Translation
                } else {
                    Stage::Hybrid
                }
            }
            Some(Stage::Rotation) => {
                if th >= s.rotation_exit_deg {
                    Stage::Rotation
                } else if error_px > s.hybrid_exit_px {
                    Stage::Translation
                } else {
                    Stage::Hybrid
                }
            }
            Some(Stage::Translation) if th > s.rotation_enter_deg => Stage::Rotation,
            Some(Stage::Translation) if error_px < s.hybrid_enter_px => Stage::Hybrid,
            Some(Stage::Translation) => Stage::Translation,
            Some(Stage::Hybrid) if th > s.rotation_enter_deg => Stage::Rotation,
            Some(Stage::Hybrid) if error_px > s.hybrid_exit_px => Stage::Translation,
            Some(Stage::Hybrid) => Stage::Hybrid,
        };
        self.0.stage = Some(next);
        next
    }
}

/// The centre of the target's points in the rig frame, from the features in use and depths.
fn target_centre(input: &LawInput) -> Vector3<f64> {
    let (mut sum, mut n) = (Vector3::zeros(), 0.0);
    for &c in input.cameras {
        let offset = input.rig.camera_offset(c);
        for i in 0..POINTS {
            if let Some(s) = input.used.s[c][i] {
                let z = input.depth[i];
                sum += Vector3::new(s.x * z, s.y * z, z) + offset;
                n += 1.0;
            }
        }
    }
    sum / n
}

/// twist = −L⁺·(λ·e + ∂ê/∂t), and the condition number of L (None: L is not finite).
fn full_law(j: &DMatrix<f64>, e: &DVector<f64>, ff: &DVector<f64>, lambda: f64) -> Option<(Vector6<f64>, f64)> {
    let (pinv, cond) = pinv_cond(j)?;
    let t = -pinv * (e.scale(lambda) + ff);
    Some((Vector6::from_iterator(t.iter().copied()), cond))
}

/// Pseudo-inverse and condition number (σ_max/σ_min) of a matrix; None for a matrix that is not
/// finite or whose SVD does not converge.
fn pinv_cond(m: &DMatrix<f64>) -> Option<(DMatrix<f64>, f64)> {
    let svd = super::joints::bounded_svd(m.clone())?;
    let s = &svd.singular_values;
    let (max, min) = (s.max(), s.min());
    let tol = max * 1e-10;
    let pinv = svd.pseudo_inverse(tol).unwrap_or_else(|_| DMatrix::zeros(m.ncols(), m.nrows()));
    Some((pinv, if min > 0.0 { max / min } else { f64::INFINITY }))
}
