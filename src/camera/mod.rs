//! Camera geometry: pinhole intrinsics with OpenCV's conventions, Brown–Conrady distortion with an
//! exact (iterative) inverse, the wgpu clip-space matrix that reproduces the pinhole, the parallel
//! stereo rig and triangulation from disparity (the README's "Frames and conventions").
//!
//! Pure math; the only I/O-adjacent piece is [`calib`], which parses calibration text handed to it.

pub mod calib;
pub mod counter;
mod error;
mod intrinsics;
pub mod lens;
pub mod remap;
pub mod sensor;
pub mod shutter;
mod stereo;
mod window;

pub use error::CameraError;
pub use intrinsics::{Distortion, Intrinsics};
pub use shutter::{Shutter, SubFrames, Timing};
pub use stereo::{EpipolarBound, StereoRig, Triangulated};
pub use window::PixelRect;
