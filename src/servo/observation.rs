//! What a controller sees and aims at: the measured features of a frame, the goal, and the
//! stage a step is in.

use nalgebra::{Point3, Vector2, Vector3, Vector6};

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
    /// How long before this step each feature was seen (left, right; s): the middle of its
    /// row's exposure. The predictor carries a feature over its age; 0 (the default) takes it
    /// as seen now.
    pub age: [[f64; POINTS]; 2],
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

    pub(super) fn image(&self, camera: usize) -> &[Vector2<f64>; POINTS] {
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
