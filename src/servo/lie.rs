//! SE(3) exponential map, for integrating twists exactly.

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3, Vector6};

use super::interaction::skew;

/// exp of a body twist (v, ω) applied for `dt`: the pose change of a frame moving with constant
/// twist expressed in its own frame. `frame_new = frame_old * exp(twist, dt)`.
pub fn exp_twist(twist: &Vector6<f64>, dt: f64) -> Isometry3<f64> {
    let v = Vector3::new(twist[0], twist[1], twist[2]) * dt;
    let w = Vector3::new(twist[3], twist[4], twist[5]) * dt;
    let theta = w.norm();
    let k = skew(&w);
    // V = I + (1 − cos θ)/θ² [ω]× + (θ − sin θ)/θ³ [ω]×², with series near θ = 0.
    let (a, b) = if theta < 1e-6 {
        (0.5 - theta * theta / 24.0, 1.0 / 6.0 - theta * theta / 120.0)
    } else {
        ((1.0 - theta.cos()) / (theta * theta), (theta - theta.sin()) / (theta * theta * theta))
    };
    let vmat = nalgebra::Matrix3::identity() + k * a + k * k * b;
    Isometry3::from_parts(Translation3::from(vmat * v), UnitQuaternion::from_scaled_axis(w))
}

/// A free-flying frame (a camera or the stereo rig with no arm) that integrates its commanded
/// body twist with the exponential map.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FreeFlyer {
    pub world_from_frame: Isometry3<f64>,
}

impl FreeFlyer {
    pub fn new(world_from_frame: Isometry3<f64>) -> Self {
        FreeFlyer { world_from_frame }
    }

    /// Moves with the constant body twist (v, ω) for `dt` seconds.
    pub fn step(&mut self, twist: &Vector6<f64>, dt: f64) {
        self.world_from_frame *= exp_twist(twist, dt);
    }
}
