//! Camera geometry: pinhole intrinsics with OpenCV's conventions, Brown–Conrady distortion with an
//! exact (iterative) inverse, the wgpu clip-space matrix that reproduces the pinhole, the parallel
//! stereo rig and triangulation from disparity (the README's "Frames and conventions").
//!
//! Pure math; the only I/O-adjacent piece is [`calib`], which parses calibration text handed to it.

pub mod calib;
mod intrinsics;
pub mod remap;
mod stereo;
mod window;

pub use intrinsics::{Distortion, Intrinsics};
pub use stereo::{EpipolarBound, StereoRig, Triangulated};
pub use window::PixelRect;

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
