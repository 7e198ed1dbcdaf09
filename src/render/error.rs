//! Errors from the renderer.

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
