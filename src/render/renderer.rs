use std::collections::HashMap;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;

use nalgebra::{Isometry3, Matrix4, Point3, Vector3};
use wgpu::util::DeviceExt;

use super::config::{PixelFormat, RenderConfig};
use super::device::Gpu;
use super::error::RenderError;
use super::mesh::{self, MeshData, Vertex, WorldVertex};
use super::overlay::{project_target, OverlayGpu, OverlayVertex, MAX_TARGETS, MAX_VERTICES_PER_TARGET};
use super::scene::{Material, Scene, SceneObject, Shape};
use crate::camera::PixelRect;
use crate::mesh::{Texture, TriMesh};

/// A view registered with the renderer.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct ViewId(usize);

struct Readback {
    buffer: wgpu::Buffer,
    ready: Arc<AtomicBool>,
}

/// What views render into: a colour target (and its multisampled twin), a depth buffer and two
/// read-back buffers. A stereo pair shares one, side by side: one render pass and one copy for
/// both eyes (a software rasterizer spends much of a small frame on each pass's setup and
/// synchronisation, and shares the pair's tiles between its threads).
struct Surface {
    color: wgpu::Texture,
    color_view: wgpu::TextureView,
    msaa_view: Option<wgpu::TextureView>,
    depth_view: wgpu::TextureView,
    width: u32,
    height: u32,
    /// Bytes per row of the read-back buffers: a copy pads rows to 256 bytes.
    padded_row: u32,
    /// Two read-back buffers, so frame k can be read while frame k+1 renders.
    readback: [Readback; 2],
    /// Submissions that draw into it and are not collected yet (a window surface in use is
    /// never given up).
    pending: u32,
}

/// A surface that windows of views render into (areas of interest), kept for reuse: its
/// pixel format, samples and size, and when it was last used.
struct WindowSurface {
    key: (PixelFormat, u32, u32, u32),
    surface: usize,
    last_used: u64,
}

/// Window surfaces kept at most; the least recently used is given up for a new size.
const MAX_WINDOW_SURFACES: usize = 24;
/// Meshes kept on the device before those no scene holds any longer are let go.
const MESH_STORE: usize = 512;
/// Window slots are rounded up to this many pixels each way, so that a window that grows or
/// shrinks a little reuses its surface.
const WINDOW_GRANULE: u32 = 32;

/// Where a view's pixels go in the current frame: its surface, where the camera's pixel (0, 0)
/// lands in it (left of or above the surface for a window), and the part of the camera's
/// image drawn and read back.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Placement {
    surface: usize,
    offset: (i32, i32),
    rect: PixelRect,
}

/// How one view draws the current frame, decided before its surface's pass.
#[derive(Default)]
struct ViewFrame {
    /// The target cubes drawn with analytic coverage (else as boxes).
    overlay_ok: bool,
    /// Per target cube, far to near: its depth, its uniform slot, the vertex ranges of its
    /// interior and of its rim.
    draws: Vec<(f32, u32, std::ops::Range<u32>, std::ops::Range<u32>)>,
    /// Everything lies above the table's top: the table is drawn first, without depth.
    clear_of_table: bool,
    /// The table fills the view: the dark squares' vertex count in `cover`.
    cover: Option<u32>,
    /// The clear colour this view wants (the background, or the table's light squares).
    clear: [f64; 3],
    /// The mesh draws of the frame that can show in this view, those wholly outside the
    /// view's frustum left out.
    meshes: Vec<MeshDraw>,
}

/// Device copies of shared data (meshes, textures), each made once and kept while anyone
/// else still holds the data: past `MESH_STORE` entries, those no one else holds are let go.
struct DeviceStore<T, G> {
    /// (the data's id, the data, its device copy).
    entries: Vec<(u64, Arc<T>, G)>,
    /// Where each lies in `entries`, by the data's id.
    index: HashMap<u64, usize>,
}

impl<T, G> Default for DeviceStore<T, G> {
    fn default() -> Self {
        DeviceStore { entries: Vec::new(), index: HashMap::new() }
    }
}

impl<T, G> DeviceStore<T, G> {
    /// The entry of `data` (whose id is `id`), made by `make` the first time.
    fn entry(&mut self, data: &Arc<T>, id: u64, make: impl FnOnce() -> G) -> usize {
        if let Some(&e) = self.index.get(&id) {
            return e;
        }
        if self.entries.len() >= MESH_STORE {
            self.entries.retain(|(_, d, _)| Arc::strong_count(d) > 1);
            self.index = self.entries.iter().enumerate().map(|(e, (id, _, _))| (*id, e)).collect();
        }
        self.entries.push((id, data.clone(), make()));
        self.index.insert(id, self.entries.len() - 1);
        self.entries.len() - 1
    }

    /// The data of an entry and its device copy.
    fn get(&self, entry: usize) -> (&Arc<T>, &G) {
        let (_, data, copy) = &self.entries[entry];
        (data, copy)
    }
}

/// One draw of a mesh: its entry in `meshes_on_device`, its texture's in `textures`, its
/// instances.
type MeshDraw = (usize, Option<usize>, std::ops::Range<u32>);

struct View {
    config: RenderConfig,
    /// Its surface and where in it the view lies (its left edge, pixels).
    surface: usize,
    origin_x: u32,
    uniform: wgpu::Buffer,
    bind_group: wgpu::BindGroup,
    overlay_uniform: wgpu::Buffer,
    overlay_bind_group: wgpu::BindGroup,
    /// The targets' interior and rim triangles (see shaders/target.wgsl), rewritten each frame.
    overlay_vertices: wgpu::Buffer,
    /// The dark checker squares in sight when the table fills this view (see
    /// `mesh::checker_top_cover`), rewritten each frame, and its capacity in vertices.
    cover: wgpu::Buffer,
    cover_capacity: usize,
    frame: ViewFrame,
    /// Where the frame being drawn goes.
    placement: Placement,
    /// The last frame read back, without padding, and the part of the image it holds.
    pixels: Vec<u8>,
    pixels_rect: PixelRect,
    /// Given back by its user (see [`Renderer::release_view`]); `add_view` reuses it.
    released: bool,
}

struct GpuMesh {
    vertices: wgpu::Buffer,
    indices: wgpu::Buffer,
    count: u32,
}

#[repr(C)]
#[derive(Clone, Copy, Debug, bytemuck::Pod, bytemuck::Zeroable)]
struct Instance {
    model: [[f32; 4]; 4],
    scale_material: [f32; 4],
    color: [f32; 4],
}

#[repr(C)]
#[derive(Clone, Copy, Debug, bytemuck::Pod, bytemuck::Zeroable)]
struct ViewUniform {
    clip_from_world: [[f32; 4]; 4],
    light: [f32; 4],
    image: [f32; 4],
}

/// A frame submitted to the GPU, to be read back with [`Renderer::collect`].
#[derive(Debug)]
#[must_use = "collect the submission to read its pixels"]
pub struct Submission {
    /// Its number among the renderer's submissions.
    serial: u64,
    slot: usize,
    views: Vec<(ViewId, Placement)>,
    surfaces: Vec<usize>,
}

/// The off-screen renderer. Keeps the device, pipelines, targets and buffers alive across frames
/// and allocates nothing per frame once its buffers have grown to the scene's size, but the
/// [`Submission`]'s two short lists.
pub struct Renderer {
    gpu: Gpu,
    layout: wgpu::BindGroupLayout,
    shader: wgpu::ShaderModule,
    pipeline_layout: wgpu::PipelineLayout,
    /// Pipelines keyed by (format, samples): back faces culled (closed meshes), and drawn
    /// (open meshes); then the same two for textured meshes.
    pipelines: Vec<((PixelFormat, u32), [wgpu::RenderPipeline; 4])>,
    /// Textured meshes: the texture's bind group (group 1), the layouts with it, the sampler.
    texture_layout: wgpu::BindGroupLayout,
    textured_pipeline_layout: wgpu::PipelineLayout,
    sampler: wgpu::Sampler,
    /// Textures uploaded so far, and their bind groups.
    textures: DeviceStore<Texture, wgpu::BindGroup>,
    /// The backdrop's pipelines (checker objects, drawn flat), keyed by (format, samples): drawn
    /// first with no depth work, and drawn after the other geometry with depth.
    backdrop_pipelines: Vec<((PixelFormat, u32), [wgpu::RenderPipeline; 2])>,
    /// The checker objects the backdrop mesh was built from, the mesh's buffer, its capacity
    /// and vertex count: rebuilt only when those objects change (the table never does).
    backdrop_objects: Vec<SceneObject>,
    backdrop: wgpu::Buffer,
    backdrop_capacity: usize,
    backdrop_count: u32,
    cover_scratch: Vec<WorldVertex>,
    /// Corners of every non-backdrop object's bounding box (world), for `mesh::clear_of_box`.
    bounds: Vec<Point3<f64>>,
    overlay_layout: wgpu::BindGroupLayout,
    /// Bytes between the targets' slots in a view's overlay uniform buffer.
    overlay_stride: u64,
    overlay_shader: wgpu::ShaderModule,
    overlay_pipeline_layout: wgpu::PipelineLayout,
    /// Pipelines keyed by (format, samples): the targets' interiors, then their rims.
    overlay_pipelines: Vec<((PixelFormat, u32), [wgpu::RenderPipeline; 2])>,
    /// Scratch for the overlay's vertices and for the views of one surface, kept to allocate
    /// nothing per frame.
    overlay_vertices: Vec<OverlayVertex>,
    rim_scratch: Vec<OverlayVertex>,
    member_scratch: Vec<ViewId>,
    /// Target cubes of the current scene: (world_from_cube, edge length).
    targets: Vec<(Isometry3<f64>, f64)>,
    meshes: [GpuMesh; 3],
    /// Triangle meshes uploaded so far.
    meshes_on_device: DeviceStore<TriMesh, GpuMesh>,
    /// This frame's mesh draws: (entry of `meshes_on_device`, entry of `textures` if textured,
    /// its instances), and the first instance's place in the buffer (`bounds` holds 8 corners
    /// per instance from there).
    mesh_draws: Vec<MeshDraw>,
    frame_base: u32,
    /// Scratch for sorting the frame's meshes: (mesh entry, texture entry, object index).
    mesh_scratch: Vec<(usize, Option<usize>, usize)>,
    instances: wgpu::Buffer,
    instance_capacity: usize,
    instance_data: Vec<Instance>,
    /// Per mesh kind, the range of instances in `instance_data`; the fourth holds the target
    /// cubes, drawn as boxes only where the analytic overlay cannot draw them (near plane).
    ranges: [std::ops::Range<u32>; 4],
    views: Vec<View>,
    surfaces: Vec<Surface>,
    window_surfaces: Vec<WindowSurface>,
    /// Submissions so far: the clock of `WindowSurface::last_used`.
    submissions: u64,
    next_slot: usize,
    /// Batching (see [`Renderer::set_batching`]): the commands recorded since the last flush,
    /// and the read-back buffers (surface, slot) they fill.
    batching: bool,
    batch: Option<(wgpu::CommandEncoder, Vec<(usize, usize)>)>,
    /// The serial of the last submission handed to the GPU.
    flushed: u64,
    /// Where the next frame's instances go in `instances` (past a batch's earlier frames'),
    /// and the views in the batch being recorded.
    instance_base: usize,
    batch_views: Vec<ViewId>,
}

const SHADER: &str = concat!(include_str!("../../shaders/grid.wgsl"), include_str!("../../shaders/scene.wgsl"));
const TARGET_SHADER: &str = concat!(include_str!("../../shaders/grid.wgsl"), include_str!("../../shaders/target.wgsl"));
const DEPTH_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Depth32Float;
/// Triangles counter-clockwise seen from outside stay counter-clockwise in clip space: the
/// projection flips y (image rows run down, clip y up) and the optical frame looks along +z,
/// and the two flips cancel.
const FRONT_FACE: wgpu::FrontFace = wgpu::FrontFace::Ccw;

fn upload_mesh(device: &wgpu::Device, m: &MeshData, name: &str) -> GpuMesh {
    GpuMesh {
        vertices: device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some(name),
            contents: bytemuck::cast_slice(&m.vertices),
            usage: wgpu::BufferUsages::VERTEX,
        }),
        indices: device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some(name),
            contents: bytemuck::cast_slice(&m.indices),
            usage: wgpu::BufferUsages::INDEX,
        }),
        count: m.indices.len() as u32,
    }
}

fn shader_module(device: &wgpu::Device, label: &str, source: &str) -> wgpu::ShaderModule {
    device.create_shader_module(wgpu::ShaderModuleDescriptor {
        label: Some(label),
        source: wgpu::ShaderSource::Wgsl(source.into()),
    })
}

/// A bind group layout of one uniform buffer at binding 0 (bound at a dynamic offset if
/// `dynamic`), and the pipeline layout using it.
fn uniform_layouts(device: &wgpu::Device, label: &str, dynamic: bool) -> (wgpu::BindGroupLayout, wgpu::PipelineLayout) {
    let layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
        label: Some(label),
        entries: &[wgpu::BindGroupLayoutEntry {
            binding: 0,
            visibility: wgpu::ShaderStages::VERTEX_FRAGMENT,
            ty: wgpu::BindingType::Buffer {
                ty: wgpu::BufferBindingType::Uniform,
                has_dynamic_offset: dynamic,
                min_binding_size: None,
            },
            count: None,
        }],
    });
    let pipeline_layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
        label: Some(label),
        bind_group_layouts: &[Some(&layout)],
        immediate_size: 0,
    });
    (layout, pipeline_layout)
}

/// What sets the renderer's pipelines apart; the rest (depth format, front face, write mask)
/// they share.
struct PipelineSpec<'a> {
    label: &'a str,
    layout: &'a wgpu::PipelineLayout,
    module: &'a wgpu::ShaderModule,
    vertex: &'a str,
    buffers: &'a [Option<wgpu::VertexBufferLayout<'a>>],
    cull: Option<wgpu::Face>,
    depth_write: bool,
    depth_compare: wgpu::CompareFunction,
    /// Fragment entry points for gray and for RGBA targets.
    fragment: [&'a str; 2],
    format: PixelFormat,
    samples: u32,
    blend: Option<wgpu::BlendState>,
}

fn render_pipeline(device: &wgpu::Device, spec: &PipelineSpec) -> wgpu::RenderPipeline {
    device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
        label: Some(spec.label),
        layout: Some(spec.layout),
        vertex: wgpu::VertexState {
            module: spec.module,
            entry_point: Some(spec.vertex),
            compilation_options: Default::default(),
            buffers: spec.buffers,
        },
        primitive: wgpu::PrimitiveState { cull_mode: spec.cull, front_face: FRONT_FACE, ..Default::default() },
        depth_stencil: Some(wgpu::DepthStencilState {
            format: DEPTH_FORMAT,
            depth_write_enabled: Some(spec.depth_write),
            depth_compare: Some(spec.depth_compare),
            stencil: Default::default(),
            bias: Default::default(),
        }),
        multisample: wgpu::MultisampleState { count: spec.samples, ..Default::default() },
        fragment: Some(wgpu::FragmentState {
            module: spec.module,
            entry_point: Some(match spec.format {
                PixelFormat::Gray => spec.fragment[0],
                PixelFormat::Rgba => spec.fragment[1],
            }),
            compilation_options: Default::default(),
            targets: &[Some(wgpu::ColorTargetState {
                format: spec.format.texture(),
                blend: spec.blend,
                write_mask: wgpu::ColorWrites::ALL,
            })],
        }),
        multiview_mask: None,
        cache: None,
    })
}

impl Renderer {
    pub fn new(gpu: Gpu) -> Self {
        let device = &gpu.device;
        let shader = shader_module(device, "scene.wgsl", SHADER);
        let (layout, pipeline_layout) = uniform_layouts(device, "view", false);
        let overlay_shader = shader_module(device, "target.wgsl", TARGET_SHADER);
        let (overlay_layout, overlay_pipeline_layout) = uniform_layouts(device, "overlay", true);
        let texture_layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("texture"),
            entries: &[
                wgpu::BindGroupLayoutEntry {
                    binding: 0,
                    visibility: wgpu::ShaderStages::FRAGMENT,
                    ty: wgpu::BindingType::Texture {
                        sample_type: wgpu::TextureSampleType::Float { filterable: true },
                        view_dimension: wgpu::TextureViewDimension::D2,
                        multisampled: false,
                    },
                    count: None,
                },
                wgpu::BindGroupLayoutEntry {
                    binding: 1,
                    visibility: wgpu::ShaderStages::FRAGMENT,
                    ty: wgpu::BindingType::Sampler(wgpu::SamplerBindingType::Filtering),
                    count: None,
                },
            ],
        });
        let textured_pipeline_layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("textured"),
            bind_group_layouts: &[Some(&layout), Some(&texture_layout)],
            immediate_size: 0,
        });
        let sampler = device.create_sampler(&wgpu::SamplerDescriptor {
            label: Some("texture"),
            address_mode_u: wgpu::AddressMode::Repeat,
            address_mode_v: wgpu::AddressMode::Repeat,
            mag_filter: wgpu::FilterMode::Linear,
            min_filter: wgpu::FilterMode::Linear,
            mipmap_filter: wgpu::MipmapFilterMode::Linear,
            ..Default::default()
        });
        let align = device.limits().min_uniform_buffer_offset_alignment as u64;
        let overlay_stride = (std::mem::size_of::<OverlayGpu>() as u64).div_ceil(align) * align;
        let upload = |m: MeshData, name: &str| upload_mesh(device, &m, name);
        let meshes = [
            upload(mesh::unit_box(), "box"),
            upload(mesh::unit_cylinder(32), "cylinder"),
            upload(mesh::unit_sphere(12, 24), "sphere"),
        ];
        let instance_capacity = 64;
        let instances = Self::instance_buffer(device, instance_capacity);
        let backdrop = Self::backdrop_buffer(device, 1024);
        Renderer {
            gpu,
            layout,
            shader,
            pipeline_layout,
            pipelines: Vec::new(),
            texture_layout,
            textured_pipeline_layout,
            sampler,
            textures: DeviceStore::default(),
            backdrop_pipelines: Vec::new(),
            backdrop_objects: Vec::new(),
            backdrop,
            backdrop_capacity: 1024,
            backdrop_count: 0,
            cover_scratch: Vec::new(),
            bounds: Vec::new(),
            overlay_layout,
            overlay_stride,
            overlay_shader,
            overlay_pipeline_layout,
            overlay_pipelines: Vec::new(),
            overlay_vertices: Vec::with_capacity(MAX_TARGETS * MAX_VERTICES_PER_TARGET),
            rim_scratch: Vec::with_capacity(MAX_VERTICES_PER_TARGET),
            member_scratch: Vec::new(),
            targets: Vec::new(),
            meshes,
            meshes_on_device: DeviceStore::default(),
            mesh_draws: Vec::new(),
            frame_base: 0,
            mesh_scratch: Vec::new(),
            instances,
            instance_capacity,
            instance_data: Vec::with_capacity(instance_capacity),
            ranges: [0..0, 0..0, 0..0, 0..0],
            views: Vec::new(),
            surfaces: Vec::new(),
            window_surfaces: Vec::new(),
            submissions: 0,
            next_slot: 0,
            batching: false,
            batch: None,
            flushed: 0,
            instance_base: 0,
            batch_views: Vec::new(),
        }
    }

    /// The adapter, as "name (backend)".
    pub fn adapter(&self) -> String {
        self.gpu.describe()
    }

    pub fn gpu(&self) -> &Gpu {
        &self.gpu
    }

    fn instance_buffer(device: &wgpu::Device, capacity: usize) -> wgpu::Buffer {
        device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("instances"),
            size: (capacity * std::mem::size_of::<Instance>()) as u64,
            usage: wgpu::BufferUsages::VERTEX | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        })
    }

    fn backdrop_buffer(device: &wgpu::Device, capacity: usize) -> wgpu::Buffer {
        device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("backdrop vertices"),
            size: (capacity * std::mem::size_of::<WorldVertex>()) as u64,
            usage: wgpu::BufferUsages::VERTEX | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        })
    }

    /// The backdrop: flat triangles in world coordinates, the scene's backmost surface (the
    /// table). Where everything else lies above it, it is drawn first without depth test or
    /// writes (the depth work of a full-frame surface is a large share of a software
    /// rasterizer's time); otherwise after the other geometry, testing and writing depth.
    fn backdrop_pipeline(&mut self, format: PixelFormat, samples: u32) {
        if self.backdrop_pipelines.iter().any(|(k, _)| *k == (format, samples)) {
            return;
        }
        let pipelines = [false, true].map(|after| self.backdrop_pipeline_variant(format, samples, after));
        self.backdrop_pipelines.push(((format, samples), pipelines));
    }

    /// `after`: drawn after the other geometry, testing and writing depth; else drawn first,
    /// with neither (nothing lies behind it).
    fn backdrop_pipeline_variant(&self, format: PixelFormat, samples: u32, after: bool) -> wgpu::RenderPipeline {
        let attrs = [
            wgpu::VertexAttribute { format: wgpu::VertexFormat::Float32x3, offset: 0, shader_location: 0 },
            wgpu::VertexAttribute { format: wgpu::VertexFormat::Float32x3, offset: 12, shader_location: 1 },
            wgpu::VertexAttribute { format: wgpu::VertexFormat::Float32x3, offset: 24, shader_location: 2 },
        ];
        render_pipeline(
            &self.gpu.device,
            &PipelineSpec {
                label: "backdrop",
                layout: &self.pipeline_layout,
                module: &self.shader,
                vertex: "vs_world",
                buffers: &[Some(wgpu::VertexBufferLayout {
                    array_stride: std::mem::size_of::<WorldVertex>() as u64,
                    step_mode: wgpu::VertexStepMode::Vertex,
                    attributes: &attrs,
                })],
                cull: Some(wgpu::Face::Back),
                depth_write: after,
                depth_compare: if after { wgpu::CompareFunction::Less } else { wgpu::CompareFunction::Always },
                fragment: ["fs_flat_gray", "fs_flat"],
                format,
                samples,
                blend: None,
            },
        )
    }

    fn pipeline(&mut self, format: PixelFormat, samples: u32) {
        if self.pipelines.iter().any(|(k, _)| *k == (format, samples)) {
            return;
        }
        let f32x4 = |loc: u32, off: u64| wgpu::VertexAttribute {
            format: wgpu::VertexFormat::Float32x4,
            offset: off,
            shader_location: loc,
        };
        let vertex_attrs = [
            wgpu::VertexAttribute { format: wgpu::VertexFormat::Float32x3, offset: 0, shader_location: 0 },
            wgpu::VertexAttribute { format: wgpu::VertexFormat::Float32x3, offset: 12, shader_location: 1 },
        ];
        let instance_attrs = [f32x4(2, 0), f32x4(3, 16), f32x4(4, 32), f32x4(5, 48), f32x4(6, 64), f32x4(7, 80)];
        let buffers = [
            Some(wgpu::VertexBufferLayout {
                array_stride: std::mem::size_of::<Vertex>() as u64,
                step_mode: wgpu::VertexStepMode::Vertex,
                attributes: &vertex_attrs,
            }),
            Some(wgpu::VertexBufferLayout {
                array_stride: std::mem::size_of::<Instance>() as u64,
                step_mode: wgpu::VertexStepMode::Instance,
                attributes: &instance_attrs,
            }),
        ];
        let textured_attrs = [
            wgpu::VertexAttribute { format: wgpu::VertexFormat::Float32x3, offset: 0, shader_location: 0 },
            wgpu::VertexAttribute { format: wgpu::VertexFormat::Float32x3, offset: 12, shader_location: 1 },
            wgpu::VertexAttribute { format: wgpu::VertexFormat::Float32x2, offset: 24, shader_location: 8 },
        ];
        let textured_buffers = [
            Some(wgpu::VertexBufferLayout {
                array_stride: std::mem::size_of::<Vertex>() as u64,
                step_mode: wgpu::VertexStepMode::Vertex,
                attributes: &textured_attrs,
            }),
            buffers[1].clone(),
        ];
        let variant = |label, cull, textured: bool| {
            render_pipeline(
                &self.gpu.device,
                &PipelineSpec {
                    label,
                    layout: if textured { &self.textured_pipeline_layout } else { &self.pipeline_layout },
                    module: &self.shader,
                    vertex: if textured { "vs_textured" } else { "vs_main" },
                    buffers: if textured { &textured_buffers } else { &buffers },
                    cull,
                    depth_write: true,
                    depth_compare: wgpu::CompareFunction::Less,
                    fragment: if textured { ["fs_textured_gray", "fs_textured"] } else { ["fs_gray", "fs_main"] },
                    format,
                    samples,
                    blend: None,
                },
            )
        };
        // Closed meshes, counter-clockwise from outside: back faces never show, so skip them.
        // An open mesh (a file's surface with holes) shows its inside through them.
        let back = Some(wgpu::Face::Back);
        let pipelines = [
            variant("scene", back, false),
            variant("scene, two-sided", None, false),
            variant("textured", back, true),
            variant("textured, two-sided", None, true),
        ];
        self.pipelines.push(((format, samples), pipelines));
    }

    fn overlay_pipeline(&mut self, format: PixelFormat, samples: u32) {
        if self.overlay_pipelines.iter().any(|(k, _)| *k == (format, samples)) {
            return;
        }
        let premultiplied_over = wgpu::BlendComponent {
            src_factor: wgpu::BlendFactor::One,
            dst_factor: wgpu::BlendFactor::OneMinusSrcAlpha,
            operation: wgpu::BlendOperation::Add,
        };
        let attributes = [
            wgpu::VertexAttribute { format: wgpu::VertexFormat::Float32x4, offset: 0, shader_location: 0 },
            wgpu::VertexAttribute { format: wgpu::VertexFormat::Uint32x4, offset: 16, shader_location: 1 },
        ];
        // Interiors: flat colour, interpolated depth, no blending (the fast path); the depth
        // buffer is left to the rims. Rims: the coverage shader, blended, writing its depth so
        // that overlapping rims draw a pixel once.
        let buffers = [Some(wgpu::VertexBufferLayout {
            array_stride: std::mem::size_of::<OverlayVertex>() as u64,
            step_mode: wgpu::VertexStepMode::Vertex,
            attributes: &attributes,
        })];
        let make = |label, vertex, fragment, blend, depth_write| {
            render_pipeline(
                &self.gpu.device,
                &PipelineSpec {
                    label,
                    layout: &self.overlay_pipeline_layout,
                    module: &self.overlay_shader,
                    vertex,
                    buffers: &buffers,
                    cull: None,
                    depth_write,
                    depth_compare: wgpu::CompareFunction::Less,
                    fragment,
                    format,
                    samples,
                    blend,
                },
            )
        };
        let interior = make("target interior", "vs_interior", ["fs_interior_gray", "fs_interior"], None, false);
        let rim = make(
            "target rim",
            "vs_overlay",
            ["fs_overlay_gray", "fs_overlay"],
            Some(wgpu::BlendState { color: premultiplied_over, alpha: premultiplied_over }),
            true,
        );
        self.overlay_pipelines.push(((format, samples), [interior, rim]));
    }

    /// Registers a view (a camera with its own target and read-back buffers).
    pub fn add_view(&mut self, config: RenderConfig) -> Result<ViewId, RenderError> {
        Ok(self.add_views(config, 1)?[0])
    }

    /// Registers the two views of a stereo pair, with the same settings: they share one target
    /// side by side and render in one pass (two separate targets where the adapter's textures
    /// are too narrow for both).
    pub fn add_stereo_views(&mut self, config: RenderConfig) -> Result<[ViewId; 2], RenderError> {
        let max = self.gpu.device.limits().max_texture_dimension_2d;
        if config.camera.width.checked_mul(2).is_some_and(|w| w <= max) {
            let ids = self.add_views(config, 2)?;
            Ok([ids[0], ids[1]])
        } else {
            Ok([self.add_view(config)?, self.add_view(config)?])
        }
    }

    fn add_views(&mut self, config: RenderConfig, count: u32) -> Result<Vec<ViewId>, RenderError> {
        config.camera.validate().map_err(|e| RenderError::Invalid(e.to_string()))?;
        if config.samples != 1 && config.samples != 4 {
            return Err(RenderError::Invalid(format!("samples = {} (use 1 or 4)", config.samples)));
        }
        if !(config.near > 0.0 && config.far > config.near) {
            return Err(RenderError::Invalid(format!("near {} and far {} planes", config.near, config.far)));
        }
        // Views given back with the same settings are reused as they are, a whole surface at a
        // time: a program that runs many simulations on one renderer (a sweep) allocates its
        // targets once.
        for surface in 0..self.surfaces.len() {
            let ids: Vec<usize> = (0..self.views.len()).filter(|&k| self.views[k].surface == surface).collect();
            if ids.len() == count as usize
                && ids.iter().all(|&k| self.views[k].released && self.views[k].config == config)
            {
                for &k in &ids {
                    self.views[k].released = false;
                }
                return Ok(ids.into_iter().map(ViewId).collect());
            }
        }
        let max = self.gpu.device.limits().max_texture_dimension_2d;
        if config.camera.width * count > max || config.camera.height > max {
            return Err(RenderError::Invalid(format!(
                "image {}x{} exceeds the adapter's {max}",
                config.camera.width * count,
                config.camera.height
            )));
        }
        self.pipeline(config.format, config.samples);
        self.backdrop_pipeline(config.format, config.samples);
        self.overlay_pipeline(config.format, config.samples);
        let surface =
            self.new_surface(config.format, config.samples, config.camera.width * count, config.camera.height);
        self.surfaces.push(surface);
        let surface = self.surfaces.len() - 1;
        let device = &self.gpu.device;
        let mut ids = Vec::new();
        for k in 0..count {
            let uniform = device.create_buffer(&wgpu::BufferDescriptor {
                label: Some("view"),
                size: std::mem::size_of::<ViewUniform>() as u64,
                usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
                mapped_at_creation: false,
            });
            let bind_group = device.create_bind_group(&wgpu::BindGroupDescriptor {
                label: Some("view"),
                layout: &self.layout,
                entries: &[wgpu::BindGroupEntry { binding: 0, resource: uniform.as_entire_binding() }],
            });
            let overlay_uniform = device.create_buffer(&wgpu::BufferDescriptor {
                label: Some("overlay"),
                size: self.overlay_stride * MAX_TARGETS as u64,
                usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
                mapped_at_creation: false,
            });
            let overlay_bind_group = device.create_bind_group(&wgpu::BindGroupDescriptor {
                label: Some("overlay"),
                layout: &self.overlay_layout,
                entries: &[wgpu::BindGroupEntry {
                    binding: 0,
                    resource: wgpu::BindingResource::Buffer(wgpu::BufferBinding {
                        buffer: &overlay_uniform,
                        offset: 0,
                        size: std::num::NonZeroU64::new(std::mem::size_of::<OverlayGpu>() as u64),
                    }),
                }],
            });
            let overlay_vertices = device.create_buffer(&wgpu::BufferDescriptor {
                label: Some("overlay vertices"),
                size: (MAX_TARGETS * MAX_VERTICES_PER_TARGET * std::mem::size_of::<OverlayVertex>()) as u64,
                usage: wgpu::BufferUsages::VERTEX | wgpu::BufferUsages::COPY_DST,
                mapped_at_creation: false,
            });
            let cover_capacity = 1024;
            let cover = Self::backdrop_buffer(device, cover_capacity);
            let row = (config.camera.width * config.format.channels() as u32) as usize;
            self.views.push(View {
                config,
                surface,
                origin_x: k * config.camera.width,
                uniform,
                bind_group,
                overlay_uniform,
                overlay_bind_group,
                overlay_vertices,
                cover,
                cover_capacity,
                frame: ViewFrame { draws: Vec::with_capacity(MAX_TARGETS), ..Default::default() },
                placement: Placement {
                    surface,
                    offset: ((k * config.camera.width) as i32, 0),
                    rect: PixelRect::full(config.camera.width, config.camera.height),
                },
                pixels: vec![0; row * config.camera.height as usize],
                pixels_rect: PixelRect::full(config.camera.width, config.camera.height),
                released: false,
            });
            ids.push(ViewId(self.views.len() - 1));
        }
        Ok(ids)
    }

    /// A colour target (with its multisampled twin), depth buffer and read-back buffers.
    fn new_surface(&self, format: PixelFormat, samples: u32, width: u32, height: u32) -> Surface {
        let device = &self.gpu.device;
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
        let padded_row = (width * format.channels() as u32).div_ceil(align) * align;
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

    /// A window surface of this format, samples and size that no submission in flight draws
    /// into: one kept from before, or a new one (in place of the least recently used when
    /// enough are kept and it is not in use).
    fn window_surface(&mut self, format: PixelFormat, samples: u32, width: u32, height: u32) -> usize {
        let key = (format, samples, width, height);
        let now = self.submissions;
        let surfaces = &self.surfaces;
        if let Some(w) = self.window_surfaces.iter_mut().find(|w| w.key == key && surfaces[w.surface].pending == 0) {
            w.last_used = now;
            return w.surface;
        }
        let surface = self.new_surface(format, samples, width, height);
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

    /// Gives a view back: its id must not be used again; a later `add_view` with the same
    /// settings reuses its textures and buffers.
    pub fn release_view(&mut self, view: ViewId) {
        if let Some(v) = self.views.get_mut(view.0) {
            v.released = true;
        }
    }

    /// Views allocated (in use or given back for reuse).
    pub fn allocated_views(&self) -> usize {
        self.views.len()
    }

    pub fn view_config(&self, view: ViewId) -> &RenderConfig {
        &self.views[view.0].config
    }

    fn upload_scene(&mut self, scene: &Scene) {
        self.instance_data.clear();
        self.targets.clear();
        self.bounds.clear();
        let is_box = |o: &SceneObject| matches!(o.shape, Shape::Box { .. });
        let is_target = |o: &SceneObject| o.material == Material::TargetCube && is_box(o);
        let is_backdrop = |o: &SceneObject| o.material == Material::Checker && is_box(o);
        // The backdrop (checker boxes: the table), rebuilt when it changes.
        if !scene.objects.iter().filter(|o| is_backdrop(o)).eq(self.backdrop_objects.iter()) {
            self.backdrop_objects = scene.objects.iter().filter(|o| is_backdrop(o)).cloned().collect();
            let mut vertices = Vec::new();
            for o in &self.backdrop_objects {
                let Shape::Box { size } = o.shape else { unreachable!("backdrop objects are boxes") };
                vertices.extend(mesh::checker_box(&o.world_from_object, &size, [o.rgba[0], o.rgba[1], o.rgba[2]]));
            }
            // A batch's earlier frames keep the buffer they were recorded with: the writes of a
            // batch all land before any of its frames renders.
            if vertices.len() > self.backdrop_capacity || self.batch.is_some() {
                self.backdrop_capacity = self.backdrop_capacity.max(vertices.len().next_power_of_two());
                self.backdrop = Self::backdrop_buffer(&self.gpu.device, self.backdrop_capacity);
            }
            self.gpu.queue.write_buffer(&self.backdrop, 0, bytemuck::cast_slice(&vertices));
            self.backdrop_count = vertices.len() as u32;
        }
        // Ranges 0–2: boxes, cylinders, spheres; range 3: the target cubes (fallback only).
        for k in 0..4 {
            let start = self.instance_data.len() as u32;
            let objects = scene.objects.iter().filter(|o| {
                if k == 3 {
                    is_target(o)
                } else {
                    !is_target(o) && !is_backdrop(o) && shape_kind(&o.shape) == k
                }
            });
            for o in objects {
                let scale = match o.shape {
                    Shape::Box { size } => size,
                    Shape::Cylinder { radius, length } => Vector3::new(radius, radius, length),
                    Shape::Sphere { radius } => Vector3::repeat(radius),
                    Shape::Mesh { .. } => unreachable!("meshes are drawn after the simple shapes"),
                };
                if k == 3 {
                    self.targets.push((o.world_from_object, scale.x));
                }
                // The unit meshes span ±½ (box) or ±1 (cylinder radius, sphere) times the scale.
                let half = match o.shape {
                    Shape::Box { .. } => scale / 2.0,
                    Shape::Cylinder { .. } => Vector3::new(scale.x, scale.y, scale.z / 2.0),
                    _ => scale,
                };
                self.push_instance(o, scale, (-half, half));
            }
            self.ranges[k] = start..self.instance_data.len() as u32;
        }
        // Meshes (and their textures): uploaded the first time they are drawn, then one draw
        // per mesh and texture.
        self.mesh_draws.clear();
        let mut mesh_objects = std::mem::take(&mut self.mesh_scratch);
        mesh_objects.clear();
        for (i, o) in scene.objects.iter().enumerate() {
            if let Shape::Mesh { mesh, texture, .. } = &o.shape {
                let entry = self.mesh_entry(mesh);
                let texture = texture.as_ref().filter(|_| !mesh.uvs().is_empty()).map(|t| self.texture_entry(t));
                mesh_objects.push((entry, texture, i));
            }
        }
        mesh_objects.sort_unstable();
        for &(entry, texture, i) in &mesh_objects {
            let o = &scene.objects[i];
            let Shape::Mesh { mesh, scale, .. } = &o.shape else { unreachable!("only meshes") };
            let (lo, hi) = mesh.bounds();
            let k = self.instance_data.len() as u32;
            self.push_instance(o, *scale, (lo.coords.component_mul(scale), hi.coords.component_mul(scale)));
            match self.mesh_draws.last_mut() {
                Some((e, t, range)) if (*e, *t) == (entry, texture) => range.end = k + 1,
                _ => self.mesh_draws.push((entry, texture, k..k + 1)),
            }
        }
        self.mesh_scratch = mesh_objects;
        // While a batch is recorded, each frame's instances follow the last frame's in the
        // buffer (its writes all land before any of its frames renders); a batch that outgrows
        // the buffer goes on in a new one, the frames recorded so far keeping the old.
        let n = self.instance_data.len();
        if self.instance_base + n > self.instance_capacity {
            self.instance_capacity = self.instance_capacity.max((2 * n).next_power_of_two());
            self.instances = Self::instance_buffer(&self.gpu.device, self.instance_capacity);
            self.instance_base = 0;
        }
        let base = self.instance_base as u32;
        self.frame_base = base;
        for r in self.ranges.iter_mut().chain(self.mesh_draws.iter_mut().map(|(_, _, r)| r)) {
            *r = r.start + base..r.end + base;
        }
        let offset = (self.instance_base * std::mem::size_of::<Instance>()) as u64;
        self.gpu.queue.write_buffer(&self.instances, offset, bytemuck::cast_slice(&self.instance_data));
        if self.batching {
            self.instance_base += n;
        }
    }

    /// One object's instance (its model matrix scaled by `scale`), and the corners of its
    /// bounding box `(lower, upper)` in its scaled frame for `mesh::clear_of_box`.
    fn push_instance(&mut self, o: &SceneObject, scale: Vector3<f64>, (lo, hi): (Vector3<f64>, Vector3<f64>)) {
        for i in 0..8 {
            let c = |bit: usize, a: usize| if i & bit == 0 { lo[a] } else { hi[a] };
            self.bounds.push(o.world_from_object * Point3::new(c(1, 0), c(2, 1), c(4, 2)));
        }
        let model = o.world_from_object.to_homogeneous() * Matrix4::new_nonuniform_scaling(&scale);
        let material = match o.material {
            Material::Plain => 0.0,
            Material::TargetCube => 1.0,
            Material::Checker => 2.0,
        };
        self.instance_data.push(Instance {
            model: to_cols(&model),
            scale_material: [scale.x as f32, scale.y as f32, scale.z as f32, material],
            color: o.rgba,
        });
    }

    /// Where `mesh` lies in `meshes_on_device`, uploading it the first time.
    fn mesh_entry(&mut self, mesh: &Arc<TriMesh>) -> usize {
        let device = &self.gpu.device;
        self.meshes_on_device.entry(mesh, mesh.id(), || {
            let vertices = mesh
                .positions()
                .iter()
                .zip(mesh.normals())
                .enumerate()
                .map(|(i, (&position, &normal))| Vertex {
                    position,
                    normal,
                    uv: mesh.uvs().get(i).copied().unwrap_or_default(),
                })
                .collect();
            let indices = mesh.triangles().iter().flatten().copied().collect();
            upload_mesh(device, &MeshData { vertices, indices }, "robot mesh")
        })
    }

    /// Where `texture` lies in `textures`, uploading it (and making its bind group) the first
    /// time.
    fn texture_entry(&mut self, texture: &Arc<Texture>) -> usize {
        let (device, queue) = (&self.gpu.device, &self.gpu.queue);
        let (layout, sampler) = (&self.texture_layout, &self.sampler);
        self.textures.entry(texture, texture.id(), || {
            let (width, height) = texture.size();
            // Every level of the mip chain, one after the other (a distant texture is filtered,
            // not aliased).
            let (levels, data) = mesh::mip_chain(width, height, texture.rgba());
            let image = device.create_texture_with_data(
                queue,
                &wgpu::TextureDescriptor {
                    label: Some("mesh texture"),
                    size: wgpu::Extent3d { width, height, depth_or_array_layers: 1 },
                    mip_level_count: levels,
                    sample_count: 1,
                    dimension: wgpu::TextureDimension::D2,
                    format: wgpu::TextureFormat::Rgba8Unorm,
                    usage: wgpu::TextureUsages::TEXTURE_BINDING,
                    view_formats: &[],
                },
                wgpu::util::TextureDataOrder::LayerMajor,
                &data,
            );
            let view = image.create_view(&Default::default());
            device.create_bind_group(&wgpu::BindGroupDescriptor {
                label: Some("mesh texture"),
                layout,
                entries: &[
                    wgpu::BindGroupEntry { binding: 0, resource: wgpu::BindingResource::TextureView(&view) },
                    wgpu::BindGroupEntry { binding: 1, resource: wgpu::BindingResource::Sampler(sampler) },
                ],
            })
        })
    }

    /// Writes one view's uniforms and geometry for this frame and decides how it draws
    /// (`View::frame`).
    fn prepare_view(&mut self, id: ViewId, world_from_camera: &Isometry3<f64>, scene: &Scene) {
        let view = &self.views[id.0];
        let c = view.config;
        let clip = c.camera.clip_from_camera(c.near, c.far) * world_from_camera.inverse().to_homogeneous();
        let light = scene.light_toward.normalize();
        let uniform = ViewUniform {
            clip_from_world: to_cols(&clip),
            light: [light.x as f32, light.y as f32, light.z as f32, scene.ambient as f32],
            image: [c.camera.width as f32, c.camera.height as f32, view.origin_x as f32, 0.0],
        };
        self.gpu.queue.write_buffer(&view.uniform, 0, bytemuck::bytes_of(&uniform));
        // The target cubes with analytic coverage, unless one is too close to the near plane
        // (then all of them are drawn as ordinary boxes in this view).
        let camera_from_world = world_from_camera.inverse();
        let mut overlay = [OverlayGpu::default(); MAX_TARGETS];
        let mut frame = std::mem::take(&mut self.views[id.0].frame);
        frame.overlay_ok = c.analytic_target && self.targets.len() <= MAX_TARGETS;
        frame.draws.clear();
        let (vertices, rim) = (&mut self.overlay_vertices, &mut self.rim_scratch);
        vertices.clear();
        for (i, (world_from_cube, size)) in self.targets.iter().enumerate().take(MAX_TARGETS) {
            match project_target(&c.camera, &camera_from_world, world_from_cube, *size, scene, c.near, c.far) {
                Some(t) => {
                    overlay[i].target = t.gpu;
                    rim.clear();
                    let start = vertices.len() as u32;
                    t.push_geometry(i as u32, &c.camera, c.near, c.far, vertices, rim);
                    let middle = vertices.len() as u32;
                    vertices.extend_from_slice(rim);
                    frame.draws.push((t.gpu.depth[0], i as u32, start..middle, middle..vertices.len() as u32));
                }
                None => frame.overlay_ok = false,
            }
        }
        // Meshes wholly outside the view's frustum (all eight corners of the bounding box
        // beyond one of its planes) draw nothing: left out, they cost no vertex work.
        frame.meshes.clear();
        for (entry, texture, instances) in &self.mesh_draws {
            for k in instances.clone() {
                let local = (k - self.frame_base) as usize;
                let corners = &self.bounds[8 * local..8 * local + 8];
                let clipped: [nalgebra::Vector4<f64>; 8] = std::array::from_fn(|i| clip * corners[i].to_homogeneous());
                let beyond = |f: &dyn Fn(&nalgebra::Vector4<f64>) -> bool| clipped.iter().all(f);
                let outside = beyond(&|c| c.x < -c.w)
                    || beyond(&|c| c.x > c.w)
                    || beyond(&|c| c.y < -c.w)
                    || beyond(&|c| c.y > c.w)
                    || beyond(&|c| c.z < 0.0)
                    || beyond(&|c| c.z > c.w);
                if outside {
                    continue;
                }
                match frame.meshes.last_mut() {
                    Some((e, t, range)) if (*e, *t) == (*entry, *texture) && range.end == k => range.end = k + 1,
                    _ => frame.meshes.push((*entry, *texture, k..k + 1)),
                }
            }
        }
        // Far to near: a target's rim blends over the targets behind it, drawn before.
        frame.draws.sort_by(|a, b| b.0.total_cmp(&a.0));
        let view = &self.views[id.0];
        if frame.overlay_ok && !self.targets.is_empty() {
            for (i, slot) in overlay.iter_mut().enumerate().take(self.targets.len()) {
                slot.size = [c.camera.width as f32, c.camera.height as f32, view.origin_x as f32, 0.0];
                slot.intrinsics = [c.camera.fx as f32, c.camera.fy as f32, c.camera.cx as f32, c.camera.cy as f32];
                slot.clip = [c.near as f32, c.far as f32, 0.0, 0.0];
                let (x, y) = view.placement.offset;
                slot.origin = [x as f32, y as f32, 0.0, 0.0];
                self.gpu.queue.write_buffer(
                    &view.overlay_uniform,
                    i as u64 * self.overlay_stride,
                    bytemuck::bytes_of(slot),
                );
            }
            self.gpu.queue.write_buffer(&view.overlay_vertices, 0, bytemuck::cast_slice(vertices));
        }
        // Whether nothing else can lie behind the table in this view (every object's bounding
        // box above its top, the camera too): then the table is drawn first, with no depth test
        // or writes, and the rest over it; otherwise after the rest, writing depth.
        let eye = Point3::from(world_from_camera.translation.vector);
        frame.clear_of_table = match self.backdrop_objects.as_slice() {
            [] => true,
            [table] => {
                let Shape::Box { size } = table.shape else { unreachable!("backdrop objects are boxes") };
                mesh::clear_of_box(&table.world_from_object, &size, &eye, self.bounds.iter().copied())
            }
            _ => false,
        };
        // The table filling the view: clear to its light squares, draw the dark ones in sight.
        frame.clear = scene.background;
        frame.cover = None;
        if let (true, [table]) = (frame.clear_of_table, self.backdrop_objects.as_slice()) {
            let Shape::Box { size } = table.shape else { unreachable!("backdrop objects are boxes") };
            let albedo = [table.rgba[0], table.rgba[1], table.rgba[2]];
            self.cover_scratch.clear();
            if let Some(n) = mesh::checker_top_cover(
                &table.world_from_object,
                &size,
                albedo,
                &c,
                world_from_camera,
                &mut self.cover_scratch,
            ) {
                // Lit as shaders/scene.wgsl's vs_world lights the squares.
                let light = scene.ambient + (1.0 - scene.ambient) * n.dot(&scene.light_toward.normalize()).max(0.0);
                let rgb = albedo.map(|a| a as f64 * light);
                frame.clear = match c.format {
                    PixelFormat::Gray => [0.299 * rgb[0] + 0.587 * rgb[1] + 0.114 * rgb[2]; 3],
                    PixelFormat::Rgba => rgb,
                };
                let view = &mut self.views[id.0];
                if self.cover_scratch.len() > view.cover_capacity {
                    view.cover_capacity = self.cover_scratch.len().next_power_of_two();
                    view.cover = Self::backdrop_buffer(&self.gpu.device, view.cover_capacity);
                }
                self.gpu.queue.write_buffer(&view.cover, 0, bytemuck::cast_slice(&self.cover_scratch));
                frame.cover = Some(self.cover_scratch.len() as u32);
            }
        }
        self.views[id.0].frame = frame;
    }

    /// Renders `scene` from each (view, world_from_camera) pair in one submission and starts the
    /// read-back. World-from-camera poses are optical frames (x right, y down, z forward).
    pub fn submit(&mut self, scene: &Scene, views: &[(ViewId, Isometry3<f64>)]) -> Submission {
        self.submit_placed(scene, views, &[])
    }

    /// [`Renderer::submit`], rendering only a window of each view's image where one is given
    /// (an area of interest; None renders the whole image): the same camera and projection,
    /// so a window's pixels are the pixels of the whole image there, at a cost that scales
    /// with the window's area. [`Renderer::pixels`] then holds the window alone
    /// ([`Renderer::pixels_window`] says which). An error for a window that is empty or not
    /// inside its view's image, or a list of windows that does not match the views.
    pub fn submit_windows(
        &mut self,
        scene: &Scene,
        views: &[(ViewId, Isometry3<f64>)],
        windows: &[Option<PixelRect>],
    ) -> Result<Submission, RenderError> {
        if windows.len() != views.len() {
            return Err(RenderError::Invalid(format!("{} windows for {} views", windows.len(), views.len())));
        }
        for ((id, _), w) in views.iter().zip(windows) {
            let c = &self.views[id.0].config.camera;
            if let Some(w) = w {
                if w.is_empty() || !PixelRect::full(c.width, c.height).contains(w) {
                    return Err(RenderError::Invalid(format!(
                        "window {w:?} is empty or not inside the {}x{} image",
                        c.width, c.height
                    )));
                }
            }
        }
        Ok(self.submit_placed(scene, views, windows))
    }

    /// Decides where each view draws: its own surface for a whole image; for windows, one
    /// window surface per home surface (a stereo pair's windows side by side), sized up to
    /// whole granules so that it is reused from frame to frame.
    fn place(&mut self, views: &[(ViewId, Isometry3<f64>)], windows: &[Option<PixelRect>]) {
        let max = self.gpu.device.limits().max_texture_dimension_2d;
        let mut homes: Vec<usize> = Vec::new();
        for (k, (id, _)) in views.iter().enumerate() {
            let view = &mut self.views[id.0];
            let c = view.config.camera;
            view.placement = Placement {
                surface: view.surface,
                offset: (view.origin_x as i32, 0),
                rect: PixelRect::full(c.width, c.height),
            };
            if windows.get(k).copied().flatten().is_some() && !homes.contains(&view.surface) {
                homes.push(view.surface);
            }
        }
        for home in homes {
            let members: Vec<(ViewId, PixelRect)> = views
                .iter()
                .zip(windows)
                .filter_map(|((id, _), w)| w.filter(|_| self.views[id.0].surface == home).map(|w| (*id, w)))
                .collect();
            let slot = |w: u32| w.div_ceil(WINDOW_GRANULE) * WINDOW_GRANULE;
            let width: u32 = members.iter().map(|(_, w)| slot(w.width)).sum();
            let height = members.iter().map(|(_, w)| slot(w.height)).max().unwrap_or(0);
            if width > max || height > max {
                continue;
            }
            let c = self.views[members[0].0 .0].config;
            let surface = self.window_surface(c.format, c.samples, width, height);
            let mut x = 0;
            for (id, rect) in members {
                self.views[id.0].placement =
                    Placement { surface, offset: (x as i32 - rect.x as i32, -(rect.y as i32)), rect };
                x += slot(rect.width);
            }
        }
    }

    fn submit_placed(
        &mut self,
        scene: &Scene,
        views: &[(ViewId, Isometry3<f64>)],
        windows: &[Option<PixelRect>],
    ) -> Submission {
        // A view drawn twice in one batch would see its second frame's uniforms in both: the
        // batch so far goes first.
        if self.batching && views.iter().any(|(id, _)| self.batch_views.contains(id)) {
            self.flush();
        }
        self.upload_scene(scene);
        self.submissions += 1;
        let slot = self.next_slot;
        self.next_slot = 1 - slot;
        self.place(views, windows);
        for (id, world_from_camera) in views {
            self.prepare_view(*id, world_from_camera, scene);
        }
        // Views that share a surface when drawn whole clear to one colour: where they want
        // different ones (one eye sees past the table's edge), they all draw the table in full
        // on the background. Decided by that surface whether or not they draw windows, so that
        // a window's pixels are the whole image's.
        let mut homes: Vec<usize> = Vec::with_capacity(views.len());
        for (id, _) in views {
            let s = self.views[id.0].surface;
            if !homes.contains(&s) {
                homes.push(s);
            }
        }
        for home in homes {
            let mut members = std::mem::take(&mut self.member_scratch);
            members.clear();
            members.extend(views.iter().map(|(id, _)| *id).filter(|id| self.views[id.0].surface == home));
            let first = self.views[members[0].0].frame.clear;
            if members.iter().any(|id| self.views[id.0].frame.clear != first) {
                for id in &members {
                    let frame = &mut self.views[id.0].frame;
                    frame.cover = None;
                    frame.clear = scene.background;
                }
            }
            self.member_scratch = members;
        }
        // The surfaces drawn into, in the order their views come.
        let mut surfaces: Vec<usize> = Vec::with_capacity(views.len());
        for (id, _) in views {
            let s = self.views[id.0].placement.surface;
            if !surfaces.contains(&s) {
                surfaces.push(s);
            }
        }
        // Batching: the batch's command buffer so far, and the read-back buffers it fills.
        let (mut encoder, mut maps) = match self.batch.take() {
            Some(batch) => batch,
            None => (self.gpu.device.create_command_encoder(&Default::default()), Vec::new()),
        };
        for &surface_index in &surfaces {
            let mut members = std::mem::take(&mut self.member_scratch);
            members.clear();
            members.extend(
                views.iter().map(|(id, _)| *id).filter(|id| self.views[id.0].placement.surface == surface_index),
            );
            let [r, g, b] = self.views[members[0].0].frame.clear;
            let surface = &self.surfaces[surface_index];
            let (target, resolve) = match &surface.msaa_view {
                Some(msaa) => (msaa, Some(&surface.color_view)),
                None => (&surface.color_view, None),
            };
            {
                let mut pass = encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
                    label: Some("scene"),
                    color_attachments: &[Some(wgpu::RenderPassColorAttachment {
                        view: target,
                        depth_slice: None,
                        resolve_target: resolve,
                        ops: wgpu::Operations {
                            load: wgpu::LoadOp::Clear(wgpu::Color { r, g, b, a: 1.0 }),
                            store: if resolve.is_some() { wgpu::StoreOp::Discard } else { wgpu::StoreOp::Store },
                        },
                    })],
                    depth_stencil_attachment: Some(wgpu::RenderPassDepthStencilAttachment {
                        view: &surface.depth_view,
                        depth_ops: Some(wgpu::Operations {
                            load: wgpu::LoadOp::Clear(1.0),
                            store: wgpu::StoreOp::Discard,
                        }),
                        stencil_ops: None,
                    }),
                    timestamp_writes: None,
                    occlusion_query_set: None,
                    multiview_mask: None,
                });
                for id in &members {
                    self.draw_view(&mut pass, *id);
                }
            }
            encoder.copy_texture_to_buffer(
                wgpu::TexelCopyTextureInfo {
                    texture: &surface.color,
                    mip_level: 0,
                    origin: wgpu::Origin3d::ZERO,
                    aspect: wgpu::TextureAspect::All,
                },
                wgpu::TexelCopyBufferInfo {
                    buffer: &surface.readback[slot].buffer,
                    layout: wgpu::TexelCopyBufferLayout {
                        offset: 0,
                        bytes_per_row: Some(surface.padded_row),
                        rows_per_image: None,
                    },
                },
                wgpu::Extent3d { width: surface.width, height: surface.height, depth_or_array_layers: 1 },
            );
            self.member_scratch = members;
        }
        for &s in &surfaces {
            let surface = &mut self.surfaces[s];
            surface.pending += 1;
            surface.readback[slot].ready.store(false, Ordering::Release);
        }
        let submission = Submission {
            serial: self.submissions,
            slot,
            views: views.iter().map(|(v, _)| (*v, self.views[v.0].placement)).collect(),
            surfaces,
        };
        if self.batching {
            // Kept for the flush: one queue submission for every frame of the batch.
            maps.extend(submission.surfaces.iter().map(|&s| (s, slot)));
            self.batch = Some((encoder, maps));
            self.batch_views.extend(views.iter().map(|(id, _)| *id));
        } else {
            self.gpu.queue.submit(Some(encoder.finish()));
            for &s in &submission.surfaces {
                self.map_readback(s, slot);
            }
            self.flushed = self.submissions;
        }
        submission
    }

    /// Starts reading a surface's read-back buffer back once the GPU has filled it.
    fn map_readback(&self, surface: usize, slot: usize) {
        let rb = &self.surfaces[surface].readback[slot];
        let ready = rb.ready.clone();
        rb.buffer.map_async(wgpu::MapMode::Read, .., move |r| {
            if r.is_ok() {
                ready.store(true, Ordering::Release);
            }
        });
    }

    /// Batching: while on, [`Renderer::submit`] records its frame without handing it to the
    /// GPU, and [`Renderer::flush`] (or the first [`Renderer::collect`]) submits everything
    /// recorded in one submission: a program stepping many simulations in lock-step renders
    /// all their frames with one submission and one wait. Turning it off flushes.
    pub fn set_batching(&mut self, on: bool) {
        if !on {
            self.flush();
        }
        self.batching = on;
    }

    /// Submits the frames recorded while batching (nothing when there are none).
    pub fn flush(&mut self) {
        if let Some((encoder, maps)) = self.batch.take() {
            self.gpu.queue.submit(Some(encoder.finish()));
            for (s, slot) in maps {
                self.map_readback(s, slot);
            }
        }
        self.flushed = self.submissions;
        self.instance_base = 0;
        self.batch_views.clear();
    }

    /// Records one view's draws into its surface's pass, within its viewport.
    fn draw_view(&self, pass: &mut wgpu::RenderPass<'_>, id: ViewId) {
        let view = &self.views[id.0];
        let frame = &view.frame;
        let (w, h) = (view.config.camera.width, view.config.camera.height);
        let Placement { offset: (x, y), rect, .. } = view.placement;
        // The whole camera's viewport, placed so that the window lands in the surface; the
        // scissor keeps the draws to the window.
        pass.set_viewport(x as f32, y as f32, w as f32, h as f32, 0.0, 1.0);
        pass.set_scissor_rect((x + rect.x as i32) as u32, (y + rect.y as i32) as u32, rect.width, rect.height);
        pass.set_bind_group(0, &view.bind_group, &[]);
        let key = (view.config.format, view.config.samples);
        let [backdrop_first, backdrop_after] =
            &self.backdrop_pipelines.iter().find(|(k, _)| *k == key).expect("made with the view").1;
        let (buffer, count) = match frame.cover {
            Some(count) => (&view.cover, count),
            None => (&self.backdrop, self.backdrop_count),
        };
        if frame.clear_of_table && count > 0 {
            pass.set_pipeline(backdrop_first);
            pass.set_vertex_buffer(0, buffer.slice(..));
            pass.draw(0..count, 0..1);
        }
        let pipelines = &self.pipelines.iter().find(|(k, _)| *k == key).expect("made with the view").1;
        let culled = &pipelines[0];
        pass.set_pipeline(culled);
        pass.set_vertex_buffer(1, self.instances.slice(..));
        for k in 0..4 {
            if self.ranges[k].is_empty() || (k == 3 && frame.overlay_ok) {
                continue;
            }
            let mesh = &self.meshes[if k == 3 { 0 } else { k }];
            pass.set_vertex_buffer(0, mesh.vertices.slice(..));
            pass.set_index_buffer(mesh.indices.slice(..), wgpu::IndexFormat::Uint32);
            pass.draw_indexed(0..mesh.count, 0, self.ranges[k].clone());
        }
        // (culled, textured) of the pipeline set last.
        let mut set = (true, false);
        for (entry, texture, instances) in &frame.meshes {
            let (source, mesh) = self.meshes_on_device.get(*entry);
            let wanted = (source.is_closed(), texture.is_some());
            if wanted != set {
                set = wanted;
                pass.set_pipeline(&pipelines[usize::from(!set.0) + 2 * usize::from(set.1)]);
            }
            if let Some(t) = texture {
                pass.set_bind_group(1, self.textures.get(*t).1, &[]);
            }
            pass.set_vertex_buffer(0, mesh.vertices.slice(..));
            pass.set_index_buffer(mesh.indices.slice(..), wgpu::IndexFormat::Uint32);
            pass.draw_indexed(0..mesh.count, 0, instances.clone());
        }
        if !frame.clear_of_table && count > 0 {
            pass.set_pipeline(backdrop_after);
            pass.set_vertex_buffer(0, buffer.slice(..));
            pass.draw(0..count, 0..1);
        }
        if frame.overlay_ok && !self.targets.is_empty() {
            let [interior_pipeline, rim_pipeline] =
                &self.overlay_pipelines.iter().find(|(k, _)| *k == key).expect("made with the view").1;
            pass.set_vertex_buffer(0, view.overlay_vertices.slice(..));
            for (_, slot, interior, rim) in &frame.draws {
                let offset = (*slot as u64 * self.overlay_stride) as u32;
                pass.set_bind_group(0, &view.overlay_bind_group, &[offset]);
                pass.set_pipeline(interior_pipeline);
                pass.draw(interior.clone(), 0..1);
                pass.set_pipeline(rim_pipeline);
                pass.draw(rim.clone(), 0..1);
            }
        }
    }

    /// Waits for a submission and copies its pixels out of the padded buffers; afterwards
    /// [`Renderer::pixels`] returns them.
    pub fn collect(&mut self, submission: Submission) -> Result<(), RenderError> {
        // A frame still in the batch goes to the GPU now (with the rest of the batch).
        if submission.serial > self.flushed {
            self.flush();
        }
        self.gpu.device.poll(wgpu::PollType::wait_indefinitely()).map_err(|e| RenderError::Readback(e.to_string()))?;
        for &s in &submission.surfaces {
            let surface = &mut self.surfaces[s];
            surface.pending = surface.pending.saturating_sub(1);
            let rb = &surface.readback[submission.slot];
            if !rb.ready.load(Ordering::Acquire) {
                return Err(RenderError::Readback("the read-back buffer was not mapped".into()));
            }
            {
                let data = rb.buffer.get_mapped_range(..).map_err(|e| RenderError::Readback(e.to_string()))?;
                let stride = surface.padded_row as usize;
                for (id, p) in &submission.views {
                    if p.surface != s {
                        continue;
                    }
                    let view = &mut self.views[id.0];
                    let channels = view.config.format.channels();
                    let (x, y) = ((p.offset.0 + p.rect.x as i32) as usize, (p.offset.1 + p.rect.y as i32) as usize);
                    let row = p.rect.width as usize * channels;
                    view.pixels.resize(row * p.rect.height as usize, 0);
                    for (r, out) in view.pixels.chunks_exact_mut(row).enumerate() {
                        let start = (y + r) * stride + x * channels;
                        out.copy_from_slice(&data[start..start + row]);
                    }
                    view.pixels_rect = p.rect;
                }
            }
            rb.buffer.unmap();
        }
        Ok(())
    }

    /// The pixels of a view's last collected frame, rows top to bottom, without padding: the
    /// whole image, or the window it rendered ([`Renderer::pixels_window`]).
    pub fn pixels(&self, view: ViewId) -> &[u8] {
        &self.views[view.0].pixels
    }

    /// The part of the view's image that [`Renderer::pixels`] holds.
    pub fn pixels_window(&self, view: ViewId) -> PixelRect {
        self.views[view.0].pixels_rect
    }

    /// Renders and reads back in one call.
    pub fn render(&mut self, scene: &Scene, views: &[(ViewId, Isometry3<f64>)]) -> Result<(), RenderError> {
        let s = self.submit(scene, views);
        self.collect(s)
    }

    /// The last collected frame of a gray view as an image (the window alone, when it rendered
    /// one).
    pub fn gray_image(&self, view: ViewId) -> image::GrayImage {
        let v = &self.views[view.0];
        assert_eq!(v.config.format, PixelFormat::Gray, "gray_image of an RGBA view");
        image::GrayImage::from_raw(v.pixels_rect.width, v.pixels_rect.height, v.pixels.clone()).expect("sized")
    }

    /// The last collected frame of an RGBA view as an image (the window alone, when it
    /// rendered one).
    pub fn rgba_image(&self, view: ViewId) -> image::RgbaImage {
        let v = &self.views[view.0];
        assert_eq!(v.config.format, PixelFormat::Rgba, "rgba_image of a gray view");
        image::RgbaImage::from_raw(v.pixels_rect.width, v.pixels_rect.height, v.pixels.clone()).expect("sized")
    }
}

fn shape_kind(s: &Shape) -> usize {
    match s {
        Shape::Box { .. } => 0,
        Shape::Cylinder { .. } => 1,
        Shape::Sphere { .. } => 2,
        Shape::Mesh { .. } => usize::MAX,
    }
}

fn to_cols(m: &Matrix4<f64>) -> [[f32; 4]; 4] {
    let mut out = [[0.0f32; 4]; 4];
    for c in 0..4 {
        for r in 0..4 {
            out[c][r] = m[(r, c)] as f32;
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_device_store_makes_each_copy_once_and_lets_go_only_of_what_no_one_holds() {
        let mut store: DeviceStore<u32, usize> = DeviceStore::default();
        let mut made = 0;
        let held: Vec<Arc<u32>> = (0..3).map(Arc::new).collect();
        for (i, d) in held.iter().enumerate() {
            assert_eq!(
                store.entry(d, i as u64, || {
                    made += 1;
                    made
                }),
                i
            );
        }
        assert_eq!(store.entry(&held[1], 1, || unreachable!("made once")), 1);
        // Fill it with data no one else holds; the next new entry lets those go.
        for i in 3..MESH_STORE as u64 {
            store.entry(&Arc::new(0), i, || 0);
        }
        let e = store.entry(&Arc::new(7), 10_000, || 7);
        assert_eq!(store.entries.len(), 4, "the three held and the new one");
        assert_eq!(*store.get(e).1, 7);
        for (i, d) in held.iter().enumerate() {
            let e = store.entry(d, i as u64, || unreachable!("kept"));
            assert!(Arc::ptr_eq(store.get(e).0, d));
        }
    }
}
