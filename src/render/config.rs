//! What one view is: its camera, its pixels and its depth range.

use crate::camera::Intrinsics;

/// What a view's pixels are.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PixelFormat {
    /// 8-bit gray (luma), what the vision stage reads.
    Gray,
    /// 8-bit RGBA, for image sequences and figures.
    Rgba,
    /// Gray in linear light as 16-bit floats (11 bits of mantissa: a relative step of 2⁻¹¹
    /// at any level), what a physical sensor model reads: the same values as `Gray`, neither
    /// rounded to 1/255 nor clamped. [`crate::render::Renderer::pixels`] holds them as
    /// little-endian f16 pairs; [`crate::render::Renderer::linear_levels`] decodes them.
    GrayLinear,
}

impl PixelFormat {
    pub(super) fn texture(self) -> wgpu::TextureFormat {
        match self {
            PixelFormat::Gray => wgpu::TextureFormat::R8Unorm,
            PixelFormat::Rgba => wgpu::TextureFormat::Rgba8Unorm,
            PixelFormat::GrayLinear => wgpu::TextureFormat::R16Float,
        }
    }

    /// Bytes per pixel of the read-back pixels.
    pub fn bytes_per_pixel(self) -> usize {
        match self {
            PixelFormat::Gray => 1,
            PixelFormat::Rgba => 4,
            PixelFormat::GrayLinear => 2,
        }
    }

    /// A one-channel (gray) format.
    pub fn is_gray(self) -> bool {
        matches!(self, PixelFormat::Gray | PixelFormat::GrayLinear)
    }

    pub fn channels(self) -> usize {
        match self {
            PixelFormat::Gray | PixelFormat::GrayLinear => 1,
            PixelFormat::Rgba => 4,
        }
    }
}

/// Settings of one view.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RenderConfig {
    pub camera: Intrinsics,
    pub format: PixelFormat,
    /// Samples per pixel: 1, or 4 for multisampling (edge coverage in quarter pixels).
    pub samples: u32,
    pub near: f64,
    pub far: f64,
    /// Draw target cubes with exact analytic pixel coverage (a box-filtering sensor); false draws
    /// them as ordinary geometry, aliased at one sample per pixel.
    pub analytic_target: bool,
}

impl RenderConfig {
    pub fn new(camera: Intrinsics, format: PixelFormat, samples: u32) -> Self {
        RenderConfig { camera, format, samples, near: 0.01, far: 20.0, analytic_target: true }
    }
}
