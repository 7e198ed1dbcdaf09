//! What views render into and are read back from: surfaces (a stereo pair side by side, or
//! windows of views), their read-back buffers, and the views themselves.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;

use super::pipelines::DEPTH_FORMAT;
use crate::camera::PixelRect;
use crate::render::config::{PixelFormat, RenderConfig};

/// A view registered with the renderer.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct ViewId(pub(super) usize);

pub(super) struct Readback {
    pub(super) buffer: wgpu::Buffer,
    pub(super) ready: Arc<AtomicBool>,
}

/// What views render into: a colour target (and its multisampled twin), a depth buffer and two
/// read-back buffers. A stereo pair shares one, side by side: one render pass and one copy for
/// both eyes (a software rasterizer spends much of a small frame on each pass's setup and
/// synchronisation, and shares the pair's tiles between its threads).
pub(super) struct Surface {
    pub(super) color: wgpu::Texture,
    pub(super) color_view: wgpu::TextureView,
    pub(super) msaa_view: Option<wgpu::TextureView>,
    pub(super) depth_view: wgpu::TextureView,
    pub(super) width: u32,
    pub(super) height: u32,
    /// Bytes per row of the read-back buffers: a copy pads rows to 256 bytes.
    pub(super) padded_row: u32,
    /// Two read-back buffers, so frame k can be read while frame k+1 renders.
    pub(super) readback: [Readback; 2],
    /// Submissions that draw into it and are not collected yet (a window surface in use is
    /// never given up).
    pub(super) pending: u32,
}

/// A surface that windows of views render into (areas of interest), kept for reuse: its
/// pixel format, samples and size, and when it was last used.
pub(super) struct WindowSurface {
    pub(super) key: (PixelFormat, u32, u32, u32),
    pub(super) surface: usize,
    pub(super) last_used: u64,
}

/// Window surfaces kept at most; the least recently used is given up for a new size.
pub(super) const MAX_WINDOW_SURFACES: usize = 24;

/// Window slots are rounded up to this many pixels each way, so that a window that grows or
/// shrinks a little reuses its surface.
pub(super) const WINDOW_GRANULE: u32 = 32;

/// Where a view's pixels go in the current frame: its surface, where the camera's pixel (0, 0)
/// lands in it (left of or above the surface for a window), and the part of the camera's
/// image drawn and read back.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct Placement {
    pub(super) surface: usize,
    pub(super) offset: (i32, i32),
    pub(super) rect: PixelRect,
}

/// One draw of a mesh: its entry in `Uploaded::meshes_on_device`, its texture's in `Uploaded::textures`, its
/// instances.
pub(super) type MeshDraw = (usize, Option<usize>, std::ops::Range<u32>);

/// One target cube's overlay draw: its depth, its uniform slot, the vertex ranges of its
/// interior and of its rim, whether it has a tag.
pub(super) type TargetDraw = (f32, u32, std::ops::Range<u32>, std::ops::Range<u32>, bool);

/// How one view draws the current frame, decided before its surface's pass.
#[derive(Default)]
pub(super) struct ViewFrame {
    /// The target cubes drawn with analytic coverage (else as boxes).
    pub(super) overlay_ok: bool,
    /// Per target cube, far to near.
    pub(super) draws: Vec<TargetDraw>,
    /// Everything lies above the table's top: the table is drawn first, without depth.
    pub(super) clear_of_table: bool,
    /// The table fills the view: the dark squares' vertex count in `cover`.
    pub(super) cover: Option<u32>,
    /// The clear colour this view wants (the background, or the table's light squares).
    pub(super) clear: [f64; 3],
    /// The mesh draws of the frame that can show in this view, those wholly outside the
    /// view's frustum left out.
    pub(super) meshes: Vec<MeshDraw>,
    /// Lit by the scene's own lights (`View::lit`).
    pub(super) lit: bool,
    /// The table has a procedural texture: drawn whole, its pattern per pixel.
    pub(super) textured_table: bool,
}

pub(super) struct View {
    pub(super) config: RenderConfig,
    /// Its surface and where in it the view lies (its left edge, pixels).
    pub(super) surface: usize,
    pub(super) origin_x: u32,
    pub(super) uniform: wgpu::Buffer,
    pub(super) bind_group: wgpu::BindGroup,
    pub(super) overlay_uniform: wgpu::Buffer,
    pub(super) overlay_bind_group: wgpu::BindGroup,
    /// The targets' interior and rim triangles (see shaders/target.wgsl), rewritten each frame.
    pub(super) overlay_vertices: wgpu::Buffer,
    /// The dark checker squares in sight when the table fills this view (see
    /// `mesh::checker_top_cover`), rewritten each frame, and its capacity in vertices.
    pub(super) cover: wgpu::Buffer,
    pub(super) cover_capacity: usize,
    pub(super) frame: ViewFrame,
    /// Where the frame being drawn goes.
    pub(super) placement: Placement,
    /// The last frame read back, without padding, and the part of the image it holds.
    pub(super) pixels: Vec<u8>,
    pub(super) pixels_rect: PixelRect,
    /// Given back by its user (see [`Renderer::release_view`]); `add_view` reuses it.
    pub(super) released: bool,
}

/// The views, and the surfaces they render into.
pub(super) struct Outputs {
    pub(super) views: Vec<View>,
    pub(super) surfaces: Vec<Surface>,
    pub(super) window_surfaces: Vec<WindowSurface>,
    /// The read-back slot the next submission uses.
    pub(super) next_slot: usize,
    /// Scratch for the views of one surface, kept to allocate nothing per frame.
    pub(super) member_scratch: Vec<ViewId>,
}

impl Surface {
    /// A colour target (with its multisampled twin), depth buffer and read-back buffers.
    pub(super) fn new(device: &wgpu::Device, format: PixelFormat, samples: u32, width: u32, height: u32) -> Surface {
        let size = wgpu::Extent3d { width, height, depth_or_array_layers: 1 };
        let texture = |label, format, samples, usage| {
            device.create_texture(&wgpu::TextureDescriptor {
                label: Some(label),
                size,
                mip_level_count: 1,
                sample_count: samples,
                dimension: wgpu::TextureDimension::D2,
                format,
                usage,
                view_formats: &[],
            })
        };
        let color = texture(
            "color",
            format.texture(),
            1,
            wgpu::TextureUsages::RENDER_ATTACHMENT | wgpu::TextureUsages::COPY_SRC,
        );
        let msaa_view = (samples > 1).then(|| {
            texture("msaa", format.texture(), samples, wgpu::TextureUsages::RENDER_ATTACHMENT)
                .create_view(&Default::default())
        });
        let depth = texture("depth", DEPTH_FORMAT, samples, wgpu::TextureUsages::RENDER_ATTACHMENT);
        let align = wgpu::COPY_BYTES_PER_ROW_ALIGNMENT;
        let padded_row = (width * format.bytes_per_pixel() as u32).div_ceil(align) * align;
        let readback = [0, 1].map(|_| Readback {
            buffer: device.create_buffer(&wgpu::BufferDescriptor {
                label: Some("readback"),
                size: padded_row as u64 * height as u64,
                usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
                mapped_at_creation: false,
            }),
            ready: Arc::new(AtomicBool::new(false)),
        });
        Surface {
            color_view: color.create_view(&Default::default()),
            color,
            msaa_view,
            depth_view: depth.create_view(&Default::default()),
            width,
            height,
            padded_row,
            readback,
            pending: 0,
        }
    }
}

impl Outputs {
    /// A window surface of this format, samples and size that no submission in flight draws
    /// into: one kept from before, or a new one (in place of the least recently used when
    /// enough are kept and it is not in use).
    pub(super) fn window_surface(
        &mut self,
        device: &wgpu::Device,
        now: u64,
        format: PixelFormat,
        samples: u32,
        width: u32,
        height: u32,
    ) -> usize {
        let key = (format, samples, width, height);
        let surfaces = &self.surfaces;
        if let Some(w) = self.window_surfaces.iter_mut().find(|w| w.key == key && surfaces[w.surface].pending == 0) {
            w.last_used = now;
            return w.surface;
        }
        let surface = Surface::new(device, format, samples, width, height);
        if self.window_surfaces.len() >= MAX_WINDOW_SURFACES {
            let oldest = (0..self.window_surfaces.len())
                .filter(|&k| self.surfaces[self.window_surfaces[k].surface].pending == 0)
                .min_by_key(|&k| self.window_surfaces[k].last_used);
            if let Some(k) = oldest {
                let index = self.window_surfaces[k].surface;
                self.surfaces[index] = surface;
                self.window_surfaces[k] = WindowSurface { key, surface: index, last_used: now };
                return index;
            }
        }
        self.surfaces.push(surface);
        let index = self.surfaces.len() - 1;
        self.window_surfaces.push(WindowSurface { key, surface: index, last_used: now });
        index
    }

    /// Starts reading a surface's read-back buffer back once the GPU has filled it.
    pub(super) fn map_readback(&self, surface: usize, slot: usize) {
        let rb = &self.surfaces[surface].readback[slot];
        let ready = rb.ready.clone();
        rb.buffer.map_async(wgpu::MapMode::Read, .., move |r| {
            if r.is_ok() {
                ready.store(true, Ordering::Release);
            }
        });
    }
}
