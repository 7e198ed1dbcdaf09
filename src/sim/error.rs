//! Why a run cannot start or go on.

use crate::robot::RobotError;

/// Why a run could not start.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum SimError {
    #[error(transparent)]
    Robot(#[from] RobotError),
    #[error("the start pose cannot be reached: {0}")]
    StartUnreachable(RobotError),
    #[error("the pre-grasp pose cannot be reached: {0}")]
    GoalUnreachable(RobotError),
    #[error("the pre-place pose above the fixture at ({0:.3}, {1:.3}) cannot be reached within the joint limits at any quarter turn: move the fixture (fixture.position) closer to the arm")]
    PlaceUnreachable(f64, f64),
    #[error("the robot description has no '{0}' link (the simulator needs 'rig' and 'tcp')")]
    MissingLink(String),
    #[error("at the start, corner {corner} of the cube is not in view of the {camera} camera: move the cube or change task.start_offset")]
    NotInView { corner: usize, camera: &'static str },
    #[error("the renderer: {0}")]
    Render(#[from] crate::render::RenderError),
    /// A setting a component of the run cannot work with.
    #[error("invalid setting: {0}")]
    Setting(#[from] crate::setting::InvalidSetting),
    #[error("invalid setting: {0}")]
    Invalid(String),
    /// An output of the run (its log, a video) could not be written.
    #[error("cannot write {what}: {}", crate::io_message(source))]
    Write { what: &'static str, source: std::io::Error },
    /// The caller asked the run to stop (Ctrl-C in Python) before its end.
    #[error("stopped before its end, as asked (an interrupt): nothing was written")]
    Stopped,
    /// A frame's images could not be written.
    #[error("cannot write frames: {}", crate::io_message(.0))]
    Frames(#[source] std::io::Error),
}
