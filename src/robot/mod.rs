//! Serial-chain robot models: the project's own chain type, forward kinematics and geometric
//! Jacobians of any link, and joint limits.
//!
//! This module is pure math. Reading a URDF is confined to [`urdf`], the only file that sees
//! `urdf_rs` types; everything else works on [`Chain`]. It knows nothing about cameras, control or
//! rendering.

mod chain;
mod error;
mod ik;
mod meshes;
pub mod urdf;
mod warning;

pub use chain::{Chain, Geometry, JointKind, JointLimits, JointSpec, LinkSpec, Visual};
pub use error::RobotError;
pub use meshes::{MeshOptions, MAX_MESH_FILE_BYTES, MAX_TRIANGLES, MAX_VERTICES};
pub use warning::{Warning, WarningKind};

/// The PRBT's joint acceleration limit (from its data sheet), applied to every joint; URDF has no field for it.
pub const PRBT_ACCELERATION_LIMIT: f64 = 3.49;

/// The PRBT description shipped with the project (arm, gripper and stereo rig).
pub const PRBT_URDF: &str = include_str!("../../assets/prbt.urdf");

/// The UR-style arm's description (assets/ur_style), its meshes built in beside it.
pub const UR_STYLE_URDF: &str = include_str!("../../assets/ur_style/ur_style.urdf");
/// Its meshes, by their path relative to the description's folder.
pub(crate) const UR_STYLE_FILES: &[(&str, &[u8])] = &[
    ("meshes/base.stl", include_bytes!("../../assets/ur_style/meshes/base.stl")),
    ("meshes/shoulder.obj", include_bytes!("../../assets/ur_style/meshes/shoulder.obj")),
    ("meshes/upper_arm.obj", include_bytes!("../../assets/ur_style/meshes/upper_arm.obj")),
    ("meshes/forearm.dae", include_bytes!("../../assets/ur_style/meshes/forearm.dae")),
    ("meshes/wrist_1.stl", include_bytes!("../../assets/ur_style/meshes/wrist_1.stl")),
    ("meshes/wrist_2.stl", include_bytes!("../../assets/ur_style/meshes/wrist_2.stl")),
    ("meshes/wrist_3.obj", include_bytes!("../../assets/ur_style/meshes/wrist_3.obj")),
    ("meshes/gripper.dae", include_bytes!("../../assets/ur_style/meshes/gripper.dae")),
];
