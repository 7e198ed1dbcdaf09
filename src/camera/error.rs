//! What goes wrong with a camera model: invalid intrinsics, an unreadable calibration file, a
//! point that cannot be triangulated.

use thiserror::Error;

/// Errors from camera models and calibration files.
#[derive(Debug, Error)]
#[non_exhaustive]
pub enum CameraError {
    #[error("invalid camera intrinsics: {0}")]
    Invalid(String),
    #[error("cannot read calibration file {path}: {source}")]
    Io { path: String, source: std::io::Error },
    #[error("calibration file {path}: {message}")]
    Calibration { path: String, message: String },
    #[error("cannot triangulate: {0}")]
    Triangulation(String),
}
