//! Everything that configures a controller: its kind, gains, switching rules, depth policy
//! and predictor.

use super::predictor::PredictorConfig;
use crate::setting::InvalidSetting;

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
