//! What goes wrong with a robot description or its kinematics.

use thiserror::Error;

/// Errors from building or querying a robot model.
#[derive(Debug, Error)]
#[non_exhaustive]
pub enum RobotError {
    #[error("cannot read robot description {path}: {source}")]
    Io { path: String, source: std::io::Error },
    #[error("robot description {path} is not valid URDF: {message}")]
    Parse { path: String, message: String },
    #[error("robot description {path}: {message}")]
    Structure { path: String, message: String },
    #[error("robot description {path}: joint '{joint}' has type {kind}, which a serial chain cannot use (use revolute, continuous, prismatic or fixed)")]
    UnsupportedJoint { path: String, joint: String, kind: String },
    #[error("robot description {path}: the movable joints branch at link '{link}' (joints {joints}); a serial chain needs one path of movable joints")]
    Branches { path: String, link: String, joints: String },
    #[error("robot description {path}: a visual of link '{link}': {message}")]
    Mesh { path: String, link: String, message: String },
    #[error("no link named '{0}' in the robot model")]
    UnknownLink(String),
    #[error("expected {expected} joint values, got {got}")]
    WrongDof { expected: usize, got: usize },
    /// `why`: what stopped the search (a joint at its limit, the edge of the workspace), with how
    /// far its closest configuration was; `residual`: that distance as one number (m + rad).
    #[error(
        "{link} cannot reach {target}: {why}; move the target closer to the arm or change the start configuration"
    )]
    Unreachable { link: String, target: String, why: String, residual: f64 },
    #[error("joint '{joint_name}' at {position:.5} rad is outside its limits [{min:.5}, {max:.5}]")]
    OutOfLimit { joint_name: String, position: f64, min: f64, max: f64 },
}
