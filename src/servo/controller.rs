//! Image-based visual servoing laws behind one interface: Mono-IBVS with a depth policy,
//! Stereo-IBVS with disparity depth, and the paper's three-stage switched stereo controller, each
//! with an optional predictor feeding the feed-forward term (the README's "The switched controller").
//!
//! Features are normalized, undistorted image coordinates; the output is always the twist of the
//! `rig` frame, in that frame.

use crate::setting::InvalidSetting;
use std::collections::VecDeque;

use nalgebra::{DMatrix, DVector, Vector2, Vector3, Vector6};

pub use super::config::{
    ControllerConfig, ControllerKind, DepthPolicy, Gain, InteractionChoice, PredictorKind, SwitchConfig,
};
use super::interaction::{point, rig_to_camera};
use super::laws::{Law, LawInput, Stacked, Used};
pub use super::observation::{Goal, Observation, Stage, POINTS};
use super::predictor::FeatureFilter;
use crate::camera::StereoRig;

/// One control step's result.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ControlOutput {
    /// Commanded twist (v, ω) of the rig, in the rig frame.
    pub twist: Vector6<f64>,
    pub stage: Stage,
    /// Condition number of the interaction matrix the law inverted (NaN when none was).
    pub cond: f64,
    /// The depth of each point the controller used (NaN where it used none).
    pub depth: [f64; POINTS],
    /// Largest feature error in pixels over the features the law used.
    pub error_px: f64,
    /// In-image rotation of the current quadrilateral against the goal, radians.
    pub image_rotation: f64,
}

/// A visual servoing controller: one observation in, one rig twist out.
pub trait Controller {
    fn step(&mut self, observation: &Observation, dt: f64) -> ControlOutput;
    /// Forgets all history (filters, estimates, stage).
    fn reset(&mut self);
}

/// The project's IBVS controller family, configured by [`ControllerConfig`].
#[derive(Debug, Clone)]
pub struct Ibvs {
    config: ControllerConfig,
    rig: StereoRig,
    goal: Goal,
    filters: [[FeatureFilter; POINTS]; 2],
    /// The twists this controller commanded, most recent last (latency_frames + 1 of them).
    history: VecDeque<Vector6<f64>>,
    /// The law and its memory (the stage, a turn in progress).
    law: Law,
    depth: [f64; POINTS],
    /// Online inverse-depth estimator (mono): per point, Σ weighted (a·b) and Σ weighted (a·a).
    depth_num: [f64; POINTS],
    depth_den: [f64; POINTS],
    previous: Option<[Vector2<f64>; POINTS]>,
}

impl Ibvs {
    pub fn new(config: ControllerConfig, rig: StereoRig, goal: Goal) -> Result<Self, InvalidSetting> {
        config.validate()?;
        Ok(Ibvs {
            law: Law::new(config.kind),
            config,
            rig,
            goal,
            filters: Default::default(),
            history: VecDeque::new(),
            depth: goal.depth,
            depth_num: [0.0; POINTS],
            depth_den: [0.0; POINTS],
            previous: None,
        })
    }

    pub fn config(&self) -> &ControllerConfig {
        &self.config
    }

    pub fn goal(&self) -> &Goal {
        &self.goal
    }

    /// Replaces the goal (a new phase of a task), keeping the filters.
    pub fn set_goal(&mut self, goal: Goal) {
        self.goal = goal;
        self.depth = goal.depth;
        self.law.new_goal();
    }

    /// The twist computed `age` steps ago (1 = the previous step); zero before the start.
    ///
    /// With L frames of latency, the twist computed at step k acts from frame k+L to k+L+1, so
    /// the motion between the previous frame and this one is `applied(L + 1)`.
    fn applied(&self, age: usize) -> Vector6<f64> {
        if age == 0 || age > self.history.len() {
            Vector6::zeros()
        } else {
            self.history[self.history.len() - age]
        }
    }

    fn remember(&mut self, twist: Vector6<f64>) {
        self.history.push_back(twist);
        while self.history.len() > self.config.latency_frames + 1 {
            self.history.pop_front();
        }
    }

    fn cameras(&self) -> &'static [usize] {
        match self.config.kind {
            ControllerKind::Mono => &[0],
            _ => &[0, 1],
        }
    }

    /// Runs the predictor (or passes measurements through) and gathers the features to use.
    fn gather(&mut self, obs: &Observation, dt: f64) -> Used {
        let mut used = Used { s: [[None; POINTS]; 2], ff: [[Vector2::zeros(); POINTS]; 2], lost: false };
        let cams = self.cameras();
        for &c in cams {
            // A measurement that is not a finite point (a detector of one's own may report NaN)
            // is no measurement.
            let meas =
                (if c == 0 { &obs.left } else { &obs.right }).map(|m| m.filter(|p| p.x.is_finite() && p.y.is_finite()));
            let offset = self.rig.camera_offset(c);
            let w = rig_to_camera(&offset);
            for i in 0..POINTS {
                match self.config.predictor {
                    PredictorKind::None => used.s[c][i] = meas[i],
                    PredictorKind::Rls | PredictorKind::World => {
                        let cfg = self.config.rls;
                        let latency = self.config.latency_frames;
                        let depth = self.depth[i];
                        let camera_velocity = |p: Vector2<f64>, twist: &Vector6<f64>| -> Vector2<f64> {
                            point(p.x, p.y, depth) * w * twist
                        };
                        let since_last = obs.rig_twist.unwrap_or_else(|| self.applied(latency + 1));
                        let ahead: Vec<Vector6<f64>> = (0..latency).map(|j| self.applied(latency - j)).collect();
                        let f = &mut self.filters[c][i];
                        if f.is_initialized() {
                            let u = camera_velocity(f.position(), &since_last);
                            f.predict(&cfg, dt, u);
                        }
                        match meas[i] {
                            Some(z) => f.update(&cfg, z),
                            None => f.miss(),
                        }
                        // A feature unmeasured for longer than the predictor bridges drops out;
                        // the law goes on with the others.
                        if !f.is_initialized() || f.lost_frames > cfg.max_lost_frames {
                            continue;
                        }
                        // The target's own image motion: the filter's estimate, or the one its
                        // world motion implies (a target moving at V moves the image as the
                        // rig moving at −V would).
                        let world = match (self.config.predictor, obs.target_velocity) {
                            (PredictorKind::World, Some(v)) => Some(Vector6::new(-v.x, -v.y, -v.z, 0.0, 0.0, 0.0)),
                            _ => None,
                        };
                        let target_velocity = |f: &FeatureFilter, p: Vector2<f64>| match &world {
                            Some(twist) => camera_velocity(p, twist),
                            None => f.target_velocity(),
                        };
                        // Cover the capture-to-command latency: where the feature will be when
                        // this command starts to act.
                        let mut p = f.position();
                        // From when the feature was seen to now, the rig moving at the twist of
                        // the last period.
                        let age = obs.age[c][i];
                        if age > 0.0 && meas[i].is_some() {
                            p += age * (target_velocity(f, p) + camera_velocity(p, &since_last));
                        }
                        for twist in &ahead {
                            p += dt * (target_velocity(f, p) + camera_velocity(p, twist));
                        }
                        used.s[c][i] = Some(p);
                        used.ff[c][i] = target_velocity(f, p);
                    }
                }
            }
        }
        // Three points in one image fix the six degrees of freedom (the interaction matrix of
        // three points has rank 6 away from singular configurations): the law runs while some
        // image it uses holds three, and stops the arm when none does.
        used.lost = !cams.iter().any(|&c| used.s[c].iter().filter(|s| s.is_some()).count() >= 3);
        used
    }

    /// Depths for this step, by the controller's policy.
    fn update_depths(&mut self, obs: &Observation, used: &Used, dt: f64) {
        match self.config.kind {
            ControllerKind::Stereo | ControllerKind::Switched | ControllerKind::SwitchedStrict => {
                for i in 0..POINTS {
                    if let (Some(l), Some(r)) = (used.s[0][i], used.s[1][i]) {
                        let d = l.x - r.x;
                        if d > 1e-9 {
                            self.depth[i] = self.rig.baseline / d;
                        }
                    }
                }
            }
            ControllerKind::Mono => match self.config.depth {
                DepthPolicy::Desired => self.depth = self.goal.depth,
                DepthPolicy::Constant => self.depth = [self.config.depth_constant; POINTS],
                DepthPolicy::Oracle => {
                    if let Some(z) = obs.true_depth {
                        self.depth = z;
                    }
                }
                DepthPolicy::Estimated => self.estimate_depth(obs, dt),
            },
        }
    }

    /// Corke's online depth estimate: ṡ − Lω·ω = (1/Z)·Lt′·v per point, solved for 1/Z by
    /// recursive least squares with forgetting, starting from Z*.
    fn estimate_depth(&mut self, obs: &Observation, dt: f64) {
        let w = rig_to_camera(&self.rig.camera_offset(0));
        let cam_twist = w * obs.rig_twist.unwrap_or_else(|| self.applied(self.config.latency_frames + 1));
        let v = Vector3::new(cam_twist[0], cam_twist[1], cam_twist[2]);
        let om = Vector3::new(cam_twist[3], cam_twist[4], cam_twist[5]);
        let current: Option<Vec<Vector2<f64>>> = obs.left.iter().copied().collect();
        if let (Some(prev), Some(cur)) = (self.previous, current.as_ref()) {
            let lambda = self.config.depth_forgetting;
            for i in 0..POINTS {
                let (x, y) = (prev[i].x, prev[i].y);
                let (lt, lw) = super::interaction::point_split(x, y);
                let a = lt * v;
                let b = (cur[i] - prev[i]) / dt - lw * om;
                // Prior: 1/Z* with the weight of a small motion, so the estimate starts at Z*.
                if self.depth_den[i] == 0.0 {
                    self.depth_den[i] = 1e-4;
                    self.depth_num[i] = 1e-4 / self.goal.depth[i];
                }
                self.depth_num[i] = lambda * self.depth_num[i] + a.dot(&b);
                self.depth_den[i] = lambda * self.depth_den[i] + a.dot(&a);
                let rho = self.depth_num[i] / self.depth_den[i];
                if rho > 1e-3 {
                    self.depth[i] = (1.0 / rho).clamp(0.02, 20.0);
                }
            }
        } else if self.previous.is_none() {
            self.depth = self.goal.depth;
        }
        self.previous = current.map(|c| [c[0], c[1], c[2], c[3]]);
    }

    /// e = s − s*, the feed-forward and the interaction matrices stacked over the features in
    /// use, with the largest error and the images' rotations.
    fn stack(&self, used: &Used) -> Stacked {
        let cams = self.cameras();
        let fx = self.rig.left.fx;
        // Stack e = s − s* and the interaction matrices over the features in use.
        let rows: usize = cams.iter().map(|&c| used.s[c].iter().filter(|s| s.is_some()).count() * 2).sum();
        let mut e = DVector::zeros(rows);
        let mut ff = DVector::zeros(rows);
        let mut j = DMatrix::zeros(rows, 6);
        let mut error_px: f64 = 0.0;
        // The images' rotations, averaged on the circle: near a half turn one image may read
        // +179° and the other −179°, whose mean is 180°, not 0°.
        let (mut theta_sin, mut theta_cos) = (0.0, 0.0);
        // Each image's own rotation (the rotation stage turns each image back by it).
        let mut image_thetas = [0.0; 2];
        let mut row = 0;
        for &c in cams {
            let w = rig_to_camera(&self.rig.camera_offset(c));
            let goal = self.goal.image(c);
            let (mut des, mut cur) = (Vec::with_capacity(POINTS), Vec::with_capacity(POINTS));
            for i in 0..POINTS {
                let Some(s) = used.s[c][i] else { continue };
                let sd = goal[i];
                let l_cur = point(s.x, s.y, self.depth[i]) * w;
                let l_des = point(sd.x, sd.y, self.goal.depth[i]) * w;
                let l = match self.config.interaction {
                    InteractionChoice::Current => l_cur,
                    InteractionChoice::Desired => l_des,
                    InteractionChoice::Mean => (l_cur + l_des) * 0.5,
                };
                j.fixed_view_mut::<2, 6>(row, 0).copy_from(&l);
                e.fixed_rows_mut::<2>(row).copy_from(&(s - sd));
                ff.fixed_rows_mut::<2>(row).copy_from(&used.ff[c][i]);
                error_px = error_px.max((s - sd).norm() * fx);
                des.push(sd);
                cur.push(s);
                row += 2;
            }
            // The rotation of an image needs two of its points.
            if cur.len() >= 2 {
                let theta = image_rotation(&des, &cur);
                image_thetas[c] = theta;
                theta_sin += theta.sin();
                theta_cos += theta.cos();
            }
        }
        let theta = half_turn_positive(theta_sin.atan2(theta_cos));
        Stacked { e, ff, j, error_px, theta, image_thetas }
    }

    fn lost_output(&mut self) -> ControlOutput {
        self.remember(Vector6::zeros());
        self.law.lost();
        ControlOutput {
            twist: Vector6::zeros(),
            stage: Stage::Lost,
            cond: f64::NAN,
            depth: [f64::NAN; POINTS],
            error_px: f64::NAN,
            image_rotation: f64::NAN,
        }
    }
}

/// In-image rotation (radians, in (−π, π]) that takes the desired quadrilateral onto the current
/// one, about their centroids; positive turns x toward y.
pub fn image_rotation(desired: &[Vector2<f64>], current: &[Vector2<f64>]) -> f64 {
    let n = desired.len() as f64;
    let cd = desired.iter().sum::<Vector2<f64>>() / n;
    let cc = current.iter().sum::<Vector2<f64>>() / n;
    let (mut cross, mut dot) = (0.0, 0.0);
    for (d, c) in desired.iter().zip(current) {
        let (d, c) = (d - cd, c - cc);
        cross += d.x * c.y - d.y * c.x;
        dot += d.dot(&c);
    }
    half_turn_positive(cross.atan2(dot))
}

/// An angle from atan2 with an exact half turn read as +π (atan2 gives −π for a −0 sine):
/// turn the positive way.
fn half_turn_positive(theta: f64) -> f64 {
    if theta <= -std::f64::consts::PI + 1e-12 {
        std::f64::consts::PI
    } else {
        theta
    }
}

impl Controller for Ibvs {
    fn step(&mut self, obs: &Observation, dt: f64) -> ControlOutput {
        let used = self.gather(obs, dt);
        if used.lost {
            return self.lost_output();
        }
        self.update_depths(obs, &used, dt);
        let cams = self.cameras();
        let stack = self.stack(&used);
        let input = LawInput {
            stack: &stack,
            used: &used,
            obs,
            dt,
            config: &self.config,
            rig: &self.rig,
            goal: &self.goal,
            depth: &self.depth,
            cameras: cams,
            last_twist: self.applied(1),
        };
        // A law that cannot be computed (a non-finite feature, depth or matrix) stops the arm.
        let Some((twist, cond, stage)) = self.law.command(&input) else { return self.lost_output() };
        if !twist.iter().all(|v| v.is_finite()) {
            return self.lost_output();
        }
        self.remember(twist);
        let mut depth = self.depth;
        for (i, d) in depth.iter_mut().enumerate() {
            if cams.iter().all(|&c| used.s[c][i].is_none()) {
                *d = f64::NAN;
            }
        }
        ControlOutput { twist, stage, cond, depth, error_px: stack.error_px, image_rotation: stack.theta }
    }

    fn reset(&mut self) {
        self.filters = Default::default();
        self.history.clear();
        self.law = Law::new(self.config.kind);
        self.depth = self.goal.depth;
        self.depth_num = [0.0; POINTS];
        self.depth_den = [0.0; POINTS];
        self.previous = None;
    }
}
