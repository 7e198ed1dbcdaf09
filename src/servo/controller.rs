//! Image-based visual servoing laws behind one interface: Mono-IBVS with a depth policy,
//! Stereo-IBVS with disparity depth, and the paper's three-stage switched stereo controller, each
//! with an optional predictor feeding the feed-forward term (the README's "The switched controller").
//!
//! Features are normalized, undistorted image coordinates; the output is always the twist of the
//! `rig` frame, in that frame.

use crate::setting::InvalidSetting;
use std::collections::VecDeque;

use nalgebra::{DMatrix, DVector, Point3, Vector2, Vector3, Vector6};

use super::interaction::{point, rig_to_camera};
use super::laws::{Law, LawInput, Stacked, Used};
use super::predictor::{FeatureFilter, PredictorConfig};
use crate::camera::StereoRig;

/// Features per image: the four corners of the cube's top face.
pub const POINTS: usize = 4;

/// What the vision stage measured in one frame (normalized, undistorted coordinates).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Observation {
    pub left: [Option<Vector2<f64>>; POINTS],
    pub right: [Option<Vector2<f64>>; POINTS],
    /// The simulator's true depths, used only by the oracle depth policy.
    pub true_depth: Option<[f64; POINTS]>,
    /// The rig's twist actually executed since the previous frame (from the joint encoders),
    /// when known. Without it the predictor assumes the commanded twists were executed, and
    /// attributes any difference (an arm at its acceleration limit, say) to the target.
    pub rig_twist: Option<Vector6<f64>>,
    /// The target's velocity (m/s, rig frame) while this step's command acts, when the caller
    /// models the target's world motion; the `world` predictor feeds it forward.
    pub target_velocity: Option<Vector3<f64>>,
    /// How far the rig can turn about its optical axis before a joint reaches its limit (the
    /// wrist's range), positive and negative turn (rad, both ≥ 0), when the body knows. The
    /// rotation stage then takes the long way round at once where the short way is blocked.
    pub turn_room: Option<[f64; 2]>,
}

/// The desired features s* in both images and their depths Z* (in the rig frame).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Goal {
    pub left: [Vector2<f64>; POINTS],
    pub right: [Vector2<f64>; POINTS],
    pub depth: [f64; POINTS],
}

impl Goal {
    /// The goal seen when the four points sit at `points_in_rig` (all in front of both cameras).
    pub fn from_points(rig: &StereoRig, points_in_rig: &[Point3<f64>; POINTS]) -> Option<Goal> {
        let mut goal =
            Goal { left: [Vector2::zeros(); POINTS], right: [Vector2::zeros(); POINTS], depth: [0.0; POINTS] };
        for (i, p) in points_in_rig.iter().enumerate() {
            if p.z <= 0.0 {
                return None;
            }
            let l = p - rig.camera_offset(0);
            let r = p - rig.camera_offset(1);
            goal.left[i] = Vector2::new(l.x / l.z, l.y / l.z);
            goal.right[i] = Vector2::new(r.x / r.z, r.y / r.z);
            goal.depth[i] = p.z;
        }
        Some(goal)
    }

    fn image(&self, camera: usize) -> &[Vector2<f64>; POINTS] {
        if camera == 0 {
            &self.left
        } else {
            &self.right
        }
    }
}

/// The stage of a step: pure rotation, pure translation or hybrid motion. Single-stage controllers always report `Hybrid`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Stage {
    Rotation,
    Translation,
    Hybrid,
    /// The target is lost: zero twist.
    Lost,
}

impl Stage {
    pub fn as_str(&self) -> &'static str {
        match self {
            Stage::Rotation => "rotation",
            Stage::Translation => "translation",
            Stage::Hybrid => "hybrid",
            Stage::Lost => "lost",
        }
    }
}

/// Which controller.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ControllerKind {
    /// Mono-IBVS on the left camera.
    Mono,
    /// Stereo-IBVS with disparity depth.
    Stereo,
    /// The switched stereo controller: a turn at the arm's capacity with the translation and
    /// tilt corrected at the same time while the target is turned far, then the stereo law.
    Switched,
    /// The paper's strict three-stage law: pure rotation, then pure translation, then hybrid.
    SwitchedStrict,
}

impl ControllerKind {
    /// Every controller, in the order of the documentation.
    pub const ALL: [ControllerKind; 4] =
        [ControllerKind::Mono, ControllerKind::Stereo, ControllerKind::Switched, ControllerKind::SwitchedStrict];

    pub fn as_str(&self) -> &'static str {
        match self {
            ControllerKind::Mono => "mono",
            ControllerKind::Stereo => "stereo",
            ControllerKind::Switched => "switched",
            ControllerKind::SwitchedStrict => "switched_strict",
        }
    }
}

/// Where Mono-IBVS takes its depths from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum DepthPolicy {
    /// The desired depth Z* of each point (the classic choice).
    Desired,
    /// One constant depth, `depth_constant`.
    Constant,
    /// The simulator's true depth (for comparison only: a real camera has no such thing).
    Oracle,
    /// An online estimate from the feature motion and the commanded twist.
    Estimated,
}

/// Which interaction matrix the law inverts.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum InteractionChoice {
    /// L(s, Ẑ), at the current features and depths.
    Current,
    /// L(s*, Z*), at the goal.
    Desired,
    /// ½(L(s, Ẑ) + L(s*, Z*)).
    Mean,
}

/// Gain λ: a constant, or ViSP's adaptive gain λ(x) = (λ0 − λ∞)·exp(−λ′0·x/(λ0 − λ∞)) + λ∞ of the
/// largest feature error x in pixels. With λ∞ > λ0 the gain is large far away and small near
/// convergence; with λ0 > λ∞ (ViSP's usual setting) it shortens the exponential tail instead.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
#[serde(untagged)]
pub enum Gain {
    Constant(f64),
    Adaptive {
        /// λ at zero error (1/s).
        at_zero: f64,
        /// λ at infinite error (1/s).
        at_infinity: f64,
        /// dλ/dx at zero, per pixel of error.
        slope_at_zero: f64,
    },
}

/// A gain is a number, or a table of all three adaptive parameters; anything else is an error
/// that says which (rather than serde's "did not match any variant").
impl<'de> serde::Deserialize<'de> for Gain {
    fn deserialize<D: serde::Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        struct Visitor;
        impl<'de> serde::de::Visitor<'de> for Visitor {
            type Value = Gain;
            fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
                f.write_str("a gain: a number, or { at_zero, at_infinity, slope_at_zero }")
            }
            fn visit_f64<E: serde::de::Error>(self, v: f64) -> Result<Gain, E> {
                Ok(Gain::Constant(v))
            }
            fn visit_i64<E: serde::de::Error>(self, v: i64) -> Result<Gain, E> {
                Ok(Gain::Constant(v as f64))
            }
            fn visit_u64<E: serde::de::Error>(self, v: u64) -> Result<Gain, E> {
                Ok(Gain::Constant(v as f64))
            }
            fn visit_map<A: serde::de::MapAccess<'de>>(self, mut map: A) -> Result<Gain, A::Error> {
                let (mut at_zero, mut at_infinity, mut slope_at_zero) = (None, None, None);
                while let Some(key) = map.next_key::<String>()? {
                    let slot = match key.as_str() {
                        "at_zero" => &mut at_zero,
                        "at_infinity" => &mut at_infinity,
                        "slope_at_zero" => &mut slope_at_zero,
                        other => {
                            return Err(serde::de::Error::custom(format!(
                            "unknown gain key `{other}`: an adaptive gain has at_zero, at_infinity and slope_at_zero"
                        )))
                        }
                    };
                    *slot = Some(map.next_value::<f64>()?);
                }
                match (at_zero, at_infinity, slope_at_zero) {
                    (Some(at_zero), Some(at_infinity), Some(slope_at_zero)) => {
                        Ok(Gain::Adaptive { at_zero, at_infinity, slope_at_zero })
                    }
                    _ => {
                        let missing: Vec<&str> =
                            [("at_zero", at_zero), ("at_infinity", at_infinity), ("slope_at_zero", slope_at_zero)]
                                .iter()
                                .filter(|(_, v)| v.is_none())
                                .map(|(k, _)| *k)
                                .collect();
                        Err(serde::de::Error::custom(format!(
                            "an adaptive gain needs all of at_zero, at_infinity and slope_at_zero (missing: {}); or give a number",
                            missing.join(", ")
                        )))
                    }
                }
            }
        }
        deserializer.deserialize_any(Visitor)
    }
}

impl Gain {
    pub fn at(&self, error_px: f64) -> f64 {
        match *self {
            Gain::Constant(l) => l,
            Gain::Adaptive { at_zero, at_infinity, slope_at_zero } => {
                let span = at_zero - at_infinity;
                if span.abs() < 1e-12 {
                    at_zero
                } else {
                    span * (-slope_at_zero * error_px / span).exp() + at_infinity
                }
            }
        }
    }

    fn validate(&self, name: &str) -> Result<(), InvalidSetting> {
        let ok = match *self {
            Gain::Constant(l) => l > 0.0 && l.is_finite(),
            Gain::Adaptive { at_zero, at_infinity, slope_at_zero } => {
                at_zero > 0.0
                    && at_infinity > 0.0
                    && slope_at_zero.is_finite()
                    && at_zero.is_finite()
                    && at_infinity.is_finite()
            }
        };
        if ok {
            Ok(())
        } else {
            Err(InvalidSetting::new(
                name,
                self.describe(),
                "must be a positive number or { at_zero, at_infinity, slope_at_zero } with positive gains",
            ))
        }
    }

    /// The gain as a scenario writes it.
    fn describe(&self) -> String {
        match *self {
            Gain::Constant(l) => l.to_string(),
            Gain::Adaptive { at_zero, at_infinity, slope_at_zero } => {
                format!("{{ at_zero = {at_zero}, at_infinity = {at_infinity}, slope_at_zero = {slope_at_zero} }}")
            }
        }
    }
}

/// The switching rules and stage gains of both switched controllers, with hysteresis on every
/// quantity a rule switches on.
///
/// θ is the in-image rotation of the current quadrilateral against the desired one (about their
/// centroids, averaged over both images): the one error an IBVS law corrects badly, by
/// retreating along the optical axis (Chaumette's classic failure).
///
/// **`switched`** (the default) has two stages.
/// - *rotation* while |θ| is large: any stage → rotation when |θ| > `rotation_enter_deg`, back to
///   hybrid when |θ| < `rotation_exit_deg`. The law asks the features for the image velocity of
///   the quadrilateral turning about its centroid at the rate ω(θ) = sign θ · min(λ_r·|θ|,
///   √(2·a·|θ|), ω_max) (λ_r = `rotation_gain`, a = `turn_accel`, ω_max the rig's angular speed
///   limit, `robot.joints.max_angular_speed`): the arm's capacity while far, braking at a
///   constant deceleration, and an exponential tail. At the same time the error that is left
///   once the turn is taken out (the current quadrilateral turned back by −θ about its centroid,
///   against the goal) is corrected at the hybrid gain λ (`hybrid_gain`): offset, distance and tilt shrink
///   during the turn instead of after it. The target's own image motion is fed forward. The
///   twist is the least-squares one for that image velocity through the stacked stereo
///   interaction matrix of all 6 degrees of freedom.
///   Where the body reports that the wrist has no room for the short way round
///   ([`Observation::turn_room`]) and has it for the long way, the turn goes the long way.
/// - *hybrid* otherwise: the Stereo-IBVS law at `hybrid_gain`, so that wherever the rotation is
///   small the two controllers differ by their gain only.
///
/// **`switched_strict`** is the paper's three stages, strictly in sequence. e_t is the part of
/// the feature error that a pure translation can remove: the largest per-feature norm, in
/// pixels, of J_v·J_v⁺·e (J_v the translational columns of the stacked interaction matrix).
/// Using e_t rather than the whole error matters: a tilt leaves an error that no translation
/// removes, and a rule on the whole error would keep the translation stage on forever.
/// - any stage → rotation when |θ| > `rotation_enter_deg`; the rotation stage commands
///   ω_z = λ_r·θ about the line through the target's centre along the optical axis, and no other
///   motion;
/// - rotation → translation (or hybrid, if e_t is already below `hybrid_exit_px`) when
///   |θ| < `rotation_exit_deg`;
/// - translation → hybrid when e_t < `hybrid_enter_px`; hybrid → translation when
///   e_t > `hybrid_exit_px`. The translation stage commands v = −J_v⁺·(λ_t·e + ∂ê/∂t)
///   (λ_t = `translation_gain`).
///
/// Because each exit threshold lies strictly inside its entry threshold, noise smaller than the
/// gap cannot make the stage chatter.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SwitchConfig {
    pub rotation_enter_deg: f64,
    pub rotation_exit_deg: f64,
    pub hybrid_enter_px: f64,
    pub hybrid_exit_px: f64,
    /// λ_r of the rotation stage: the turn rate ω = λ_r·θ near the goal (1/s).
    pub rotation_gain: f64,
    /// λ_t of the strict law's pure-translation stage (1/s).
    pub translation_gain: f64,
    /// `switched`: λ of its hybrid stage, and of the offset's correction during the turn: the
    /// arm's capacity rather than the single laws' `gain` (see [`SwitchConfig::default`]).
    pub hybrid_gain: Gain,
    /// `switched`: the deceleration the turn brakes at, rad/s² (below the PRBT's 3.49 rad/s²
    /// joint limit, so the wrist that does most of a turn about the optical axis can follow).
    pub turn_accel: f64,
    /// `switched`: the fastest turn, rad/s. Not a key of its own: the simulator sets it from
    /// the rig's angular speed limit, `robot.joints.max_angular_speed`.
    #[serde(skip)]
    pub turn_rate_limit: f64,
}

impl Default for SwitchConfig {
    /// The defaults, and why:
    /// - `rotation_enter_deg` 30, `rotation_exit_deg` 4: small turns the classic laws correct
    ///   with little retreat (in the `poses` sweep, at 45° Stereo-IBVS retreats 1.1 mm at most,
    ///   at 90° 3.3 cm); 4° leaves the hybrid stage a turn it corrects at once.
    /// - `rotation_gain` 4 /s and `turn_accel` 3 rad/s²: on `rotate-180` a gain of 3 leaves a
    ///   longer exponential tail (2.9 s in all), 4 brings the run to 2.6 s; above 4 the braking
    ///   at `turn_accel` decides. 3 rad/s² keeps the wrist, which does most of a turn
    ///   about the optical axis, below its 3.49 rad/s².
    /// - `hybrid_gain` 4 /s near the goal, 3 /s far from it: with the one frame of latency and
    ///   the 50 Hz loop, λ·(2 frames) = 0.16, well inside the delay margin; the single laws keep
    ///   the more cautious `gain` (3 → 2) their comparisons were made with.
    /// - the strict law's `hybrid_enter_px` 20, `hybrid_exit_px` 40 and `translation_gain` 2.
    fn default() -> Self {
        SwitchConfig {
            rotation_enter_deg: 30.0,
            rotation_exit_deg: 4.0,
            hybrid_enter_px: 20.0,
            hybrid_exit_px: 40.0,
            rotation_gain: 4.0,
            translation_gain: 2.0,
            hybrid_gain: Gain::Adaptive { at_zero: 4.0, at_infinity: 3.0, slope_at_zero: 0.3 },
            turn_accel: 3.0,
            turn_rate_limit: 1.57,
        }
    }
}

/// Everything that configures a controller.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ControllerConfig {
    pub kind: ControllerKind,
    /// Mono only: where the depths come from.
    pub depth: DepthPolicy,
    /// Mono with `depth = "constant"`: the depth in metres.
    pub depth_constant: f64,
    pub interaction: InteractionChoice,
    /// λ of the single-stage laws and of the switched controller's hybrid stage.
    pub gain: Gain,
    pub switching: SwitchConfig,
    /// The target-motion predictor: "world" (the default), "rls" (the paper's) or "none".
    pub predictor: PredictorKind,
    pub rls: PredictorConfig,
    /// Frames of latency between capture and command that the predictor covers. Not a key of
    /// its own in a scenario: the simulator sets it from the scenario's one `latency_frames`.
    #[serde(skip)]
    pub latency_frames: usize,
    /// Forgetting factor of the online depth estimator (mono, `depth = "estimated"`).
    pub depth_forgetting: f64,
}

/// Whether a controller runs the predictor.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PredictorKind {
    /// The measurements as they are.
    None,
    /// The paper's recursive estimator per feature and image: filtering, latency cover, lost
    /// frames bridged, and the target's image velocity from the image alone.
    Rls,
    /// The same filter, with the target's image velocity computed from its world motion
    /// (`Observation::target_velocity`, from a model of its tracked world path) where known.
    World,
}

impl PredictorKind {
    /// Every predictor.
    pub const ALL: [PredictorKind; 3] = [PredictorKind::None, PredictorKind::Rls, PredictorKind::World];

    pub fn as_str(&self) -> &'static str {
        match self {
            PredictorKind::None => "none",
            PredictorKind::Rls => "rls",
            PredictorKind::World => "world",
        }
    }
}

impl Default for ControllerConfig {
    fn default() -> Self {
        ControllerConfig {
            kind: ControllerKind::Switched,
            depth: DepthPolicy::Desired,
            depth_constant: 0.3,
            interaction: InteractionChoice::Current,
            gain: Gain::Adaptive { at_zero: 3.0, at_infinity: 2.0, slope_at_zero: 0.3 },
            switching: SwitchConfig::default(),
            predictor: PredictorKind::World,
            rls: PredictorConfig::default(),
            latency_frames: 1,
            depth_forgetting: 0.9,
        }
    }
}

impl ControllerConfig {
    pub fn validate(&self) -> Result<(), InvalidSetting> {
        self.gain.validate("controller.gain")?;
        let s = &self.switching;
        if !(s.rotation_exit_deg >= 0.0 && s.rotation_exit_deg < s.rotation_enter_deg) {
            return Err(InvalidSetting::new(
                "controller.switching.rotation_exit_deg",
                s.rotation_exit_deg,
                format!("must be below rotation_enter_deg ({}) for hysteresis", s.rotation_enter_deg),
            ));
        }
        if !(s.hybrid_enter_px > 0.0 && s.hybrid_enter_px < s.hybrid_exit_px) {
            return Err(InvalidSetting::new(
                "controller.switching.hybrid_enter_px",
                s.hybrid_enter_px,
                format!("must be positive and below hybrid_exit_px ({}) for hysteresis", s.hybrid_exit_px),
            ));
        }
        Gain::Constant(s.rotation_gain).validate("controller.switching.rotation_gain")?;
        Gain::Constant(s.translation_gain).validate("controller.switching.translation_gain")?;
        Gain::Constant(s.turn_accel).validate("controller.switching.turn_accel")?;
        s.hybrid_gain.validate("controller.switching.hybrid_gain")?;
        if !(s.turn_rate_limit > 0.0 && s.turn_rate_limit.is_finite()) {
            return Err(InvalidSetting::new(
                "robot.joints.max_angular_speed",
                s.turn_rate_limit,
                "must be a positive speed in rad/s (it limits the rotation stage's turn rate)",
            ));
        }
        if !(self.depth_constant > 0.0 && self.depth_constant.is_finite()) {
            return Err(InvalidSetting::new(
                "controller.depth_constant",
                self.depth_constant,
                "must be a positive depth in metres",
            ));
        }
        if !(self.depth_forgetting > 0.0 && self.depth_forgetting <= 1.0) {
            return Err(InvalidSetting::new(
                "controller.depth_forgetting",
                self.depth_forgetting,
                "must lie in (0, 1]",
            ));
        }
        self.rls.validate()
    }
}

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
