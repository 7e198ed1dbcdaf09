//! Headless wgpu rendering of the scene from the eye-in-hand cameras (and an optional external
//! camera): device selection from the environment, instanced unit meshes with simple lighting and
//! procedural materials, off-screen targets read back with the row padding stripped, and the
//! sensor model (pixel noise) applied to what the vision stage sees.
//!
//! It knows the camera model (to build the exact pinhole projection in clip space) and nothing of vision or
//! control: it draws a [`Scene`] handed to it and returns pixels.

pub mod depth;
mod device;
mod mesh;
mod overlay;
mod renderer;
mod scene;
pub mod sensor;

pub use device::{open, share_cores_with_lavapipe, AdapterChoice, Gpu};
pub use renderer::{PixelFormat, RenderConfig, Renderer, Submission, ViewId};
pub use scene::{Material, Scene, SceneObject, Shape};

use thiserror::Error;

/// Errors from the renderer.
#[derive(Debug, Error)]
#[non_exhaustive]
pub enum RenderError {
    #[error(
        "no graphics adapter found (tried {tried}). On a CPU-only Linux machine install Mesa's \
         lavapipe Vulkan driver: `sudo apt-get install mesa-vulkan-drivers libvulkan1`; or use \
         GL through EGL/llvmpipe with WGPU_BACKEND=gl (package libegl-mesa0)"
    )]
    NoAdapter { tried: String },
    #[error("WGPU_ADAPTER_NAME={wanted} matches no adapter; available: {available}")]
    NoMatchingAdapter { wanted: String, available: String },
    #[error("cannot open a device on {adapter}: {message}")]
    Device { adapter: String, message: String },
    #[error("reading the rendered image back failed: {0}")]
    Readback(String),
    #[error("invalid render settings: {0}")]
    Invalid(String),
}
