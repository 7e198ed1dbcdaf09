//! Visual servoing: interaction matrices, the IBVS controllers (mono, stereo, the three-stage
//! switched controller), the target-motion predictor, the mapping from a twist to limited joint
//! velocities, and a free-flying camera for pure IBVS studies.
//!
//! Pure math with no I/O: it never sees pixels or a renderer, only normalized features, and it
//! never sees a robot description beyond a Jacobian and joint limits.

pub mod config;
pub mod controller;
pub mod interaction;
pub mod joints;
mod laws;
pub mod lie;
pub mod observation;
pub mod predictor;
pub mod track;

pub use controller::{
    ControlOutput, Controller, ControllerConfig, ControllerKind, DepthPolicy, Gain, Goal, Ibvs, InteractionChoice,
    Observation, PredictorKind, Stage, SwitchConfig, POINTS,
};
pub use joints::JointConfig;
pub use lie::{exp_twist, FreeFlyer};
pub use predictor::{FeatureFilter, PredictorConfig};
