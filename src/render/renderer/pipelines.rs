//! Shaders, bind group layouts and render pipelines: made once per renderer, the pipelines
//! once per (pixel format, samples) that a view asks for.

use crate::render::config::PixelFormat;
use crate::render::mesh::{Vertex, WorldVertex};
use crate::render::overlay::{OverlayGpu, OverlayVertex};

pub(super) const DEPTH_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Depth32Float;

/// The vertex layouts' attributes: a mesh's position and normal; with its texture coordinates;
/// an instance's model matrix columns, scale and material, colour; a backdrop triangle's
/// position, normal and albedo; an overlay vertex's clip position and ids.
pub(super) const MESH_ATTRIBUTES: [wgpu::VertexAttribute; 2] = wgpu::vertex_attr_array![0 => Float32x3, 1 => Float32x3];
pub(super) const TEXTURED_ATTRIBUTES: [wgpu::VertexAttribute; 3] =
    wgpu::vertex_attr_array![0 => Float32x3, 1 => Float32x3, 8 => Float32x2];
pub(super) const INSTANCE_ATTRIBUTES: [wgpu::VertexAttribute; 6] = wgpu::vertex_attr_array![
    2 => Float32x4, 3 => Float32x4, 4 => Float32x4, 5 => Float32x4, 6 => Float32x4, 7 => Float32x4
];
pub(super) const WORLD_ATTRIBUTES: [wgpu::VertexAttribute; 3] =
    wgpu::vertex_attr_array![0 => Float32x3, 1 => Float32x3, 2 => Float32x3];
pub(super) const OVERLAY_ATTRIBUTES: [wgpu::VertexAttribute; 2] =
    wgpu::vertex_attr_array![0 => Float32x4, 1 => Uint32x4];

/// Premultiplied "over": what the targets' rims blend with.
pub(super) const PREMULTIPLIED_OVER: wgpu::BlendState = {
    let over = wgpu::BlendComponent {
        src_factor: wgpu::BlendFactor::One,
        dst_factor: wgpu::BlendFactor::OneMinusSrcAlpha,
        operation: wgpu::BlendOperation::Add,
    };
    wgpu::BlendState { color: over, alpha: over }
};

#[repr(C)]
#[derive(Clone, Copy, Debug, bytemuck::Pod, bytemuck::Zeroable)]
pub(super) struct Instance {
    pub(super) model: [[f32; 4]; 4],
    pub(super) scale_material: [f32; 4],
    pub(super) color: [f32; 4],
}

/// Shaders, bind group layouts and pipelines: made once per renderer, the pipelines once per
/// (pixel format, samples) a view asks for.
pub(super) struct Pipelines {
    pub(super) layout: wgpu::BindGroupLayout,
    pub(super) shader: wgpu::ShaderModule,
    pub(super) pipeline_layout: wgpu::PipelineLayout,
    /// Pipelines keyed by (format, samples): back faces culled (closed meshes), and drawn
    /// (open meshes); then the same two for textured meshes.
    pub(super) pipelines: Vec<((PixelFormat, u32), [wgpu::RenderPipeline; 4])>,
    /// Textured meshes: the texture's bind group (group 1), the layouts with it, the sampler.
    pub(super) texture_layout: wgpu::BindGroupLayout,
    pub(super) textured_pipeline_layout: wgpu::PipelineLayout,
    pub(super) sampler: wgpu::Sampler,
    /// The backdrop's pipelines (checker objects, drawn flat), keyed by (format, samples): drawn
    /// first with no depth work, and drawn after the other geometry with depth.
    pub(super) backdrop_pipelines: Vec<((PixelFormat, u32), [wgpu::RenderPipeline; 4])>,
    pub(super) overlay_layout: wgpu::BindGroupLayout,
    /// Bytes between the targets' slots in a view's overlay uniform buffer.
    pub(super) overlay_stride: u64,
    pub(super) overlay_shader: wgpu::ShaderModule,
    pub(super) overlay_pipeline_layout: wgpu::PipelineLayout,
    /// Pipelines keyed by (format, samples): the targets' interiors, then their rims; then the
    /// same for targets with a tag on their top face.
    pub(super) overlay_pipelines: Vec<((PixelFormat, u32), [wgpu::RenderPipeline; 4])>,
}

pub(super) const SHADER: &str =
    concat!(include_str!("../../../shaders/grid.wgsl"), include_str!("../../../shaders/scene.wgsl"));

pub(super) const TARGET_SHADER: &str =
    concat!(include_str!("../../../shaders/grid.wgsl"), include_str!("../../../shaders/target.wgsl"));

/// Triangles counter-clockwise seen from outside stay counter-clockwise in clip space: the
/// projection flips y (image rows run down, clip y up) and the optical frame looks along +z,
/// and the two flips cancel.
pub(super) const FRONT_FACE: wgpu::FrontFace = wgpu::FrontFace::Ccw;

pub(super) fn shader_module(device: &wgpu::Device, label: &str, source: &str) -> wgpu::ShaderModule {
    device.create_shader_module(wgpu::ShaderModuleDescriptor {
        label: Some(label),
        source: wgpu::ShaderSource::Wgsl(source.into()),
    })
}

/// A bind group layout of one uniform buffer at binding 0 (bound at a dynamic offset if
/// `dynamic`), and the pipeline layout using it.
pub(super) fn uniform_layouts(
    device: &wgpu::Device,
    label: &str,
    dynamic: bool,
) -> (wgpu::BindGroupLayout, wgpu::PipelineLayout) {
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

/// A texture's bind group (group 1 of the textured pipelines): its view and the sampler.
pub(super) fn texture_bind_group(
    device: &wgpu::Device,
    layout: &wgpu::BindGroupLayout,
    view: &wgpu::TextureView,
    sampler: &wgpu::Sampler,
    label: &str,
) -> wgpu::BindGroup {
    device.create_bind_group(&wgpu::BindGroupDescriptor {
        label: Some(label),
        layout,
        entries: &[
            wgpu::BindGroupEntry { binding: 0, resource: wgpu::BindingResource::TextureView(view) },
            wgpu::BindGroupEntry { binding: 1, resource: wgpu::BindingResource::Sampler(sampler) },
        ],
    })
}

/// What sets the renderer's pipelines apart; the rest (depth format, front face, write mask)
/// they share.
pub(super) struct PipelineSpec<'a> {
    pub(super) label: &'a str,
    pub(super) layout: &'a wgpu::PipelineLayout,
    pub(super) module: &'a wgpu::ShaderModule,
    pub(super) vertex: &'a str,
    pub(super) buffers: &'a [Option<wgpu::VertexBufferLayout<'a>>],
    pub(super) cull: Option<wgpu::Face>,
    pub(super) depth_write: bool,
    pub(super) depth_compare: wgpu::CompareFunction,
    /// Fragment entry points for gray and for RGBA targets.
    pub(super) fragment: [&'a str; 2],
    pub(super) format: PixelFormat,
    pub(super) samples: u32,
    pub(super) blend: Option<wgpu::BlendState>,
    /// Values of the shaders' pipeline-overridable constants.
    pub(super) constants: &'a [(&'a str, f64)],
}

pub(super) fn render_pipeline(device: &wgpu::Device, spec: &PipelineSpec) -> wgpu::RenderPipeline {
    device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
        label: Some(spec.label),
        layout: Some(spec.layout),
        vertex: wgpu::VertexState {
            module: spec.module,
            entry_point: Some(spec.vertex),
            compilation_options: wgpu::PipelineCompilationOptions { constants: spec.constants, ..Default::default() },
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
                PixelFormat::Gray | PixelFormat::GrayLinear => spec.fragment[0],
                PixelFormat::Rgba => spec.fragment[1],
            }),
            compilation_options: wgpu::PipelineCompilationOptions { constants: spec.constants, ..Default::default() },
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

impl Pipelines {
    pub(super) fn new(device: &wgpu::Device) -> Pipelines {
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
        Pipelines {
            layout,
            shader,
            pipeline_layout,
            pipelines: Vec::new(),
            texture_layout,
            textured_pipeline_layout,
            sampler,
            backdrop_pipelines: Vec::new(),
            overlay_layout,
            overlay_stride,
            overlay_shader,
            overlay_pipeline_layout,
            overlay_pipelines: Vec::new(),
        }
    }

    /// Makes the pipelines a view of this pixel format and sample count draws with, once.
    pub(super) fn prepare(&mut self, device: &wgpu::Device, format: PixelFormat, samples: u32) {
        self.scene_pipeline(device, format, samples);
        self.backdrop_pipeline(device, format, samples);
        self.overlay_pipeline(device, format, samples);
    }

    /// The backdrop: flat triangles in world coordinates, the scene's backmost surface (the
    /// table). Where everything else lies above it, it is drawn first without depth test or
    /// writes (the depth work of a full-frame surface is a large share of a software
    /// rasterizer's time); otherwise after the other geometry, testing and writing depth.
    pub(super) fn backdrop_pipeline(&mut self, device: &wgpu::Device, format: PixelFormat, samples: u32) {
        if self.backdrop_pipelines.iter().any(|(k, _)| *k == (format, samples)) {
            return;
        }
        let pipelines = [(false, false), (true, false), (false, true), (true, true)]
            .map(|(after, textured)| self.backdrop_pipeline_variant(device, format, samples, after, textured));
        self.backdrop_pipelines.push(((format, samples), pipelines));
    }

    /// `after`: drawn after the other geometry, testing and writing depth; else drawn first,
    /// with neither (nothing lies behind it). `textured`: a table with a procedural texture
    /// (`Scene::table_texture`), evaluated per pixel.
    pub(super) fn backdrop_pipeline_variant(
        &self,
        device: &wgpu::Device,
        format: PixelFormat,
        samples: u32,
        after: bool,
        textured: bool,
    ) -> wgpu::RenderPipeline {
        render_pipeline(
            device,
            &PipelineSpec {
                label: "backdrop",
                layout: &self.pipeline_layout,
                module: &self.shader,
                vertex: if textured { "vs_world_textured" } else { "vs_world" },
                buffers: &[Some(wgpu::VertexBufferLayout {
                    array_stride: std::mem::size_of::<WorldVertex>() as u64,
                    step_mode: wgpu::VertexStepMode::Vertex,
                    attributes: &WORLD_ATTRIBUTES,
                })],
                cull: Some(wgpu::Face::Back),
                depth_write: after,
                depth_compare: if after { wgpu::CompareFunction::Less } else { wgpu::CompareFunction::Always },
                fragment: if textured {
                    ["fs_world_textured_gray", "fs_world_textured"]
                } else {
                    ["fs_flat_gray", "fs_flat"]
                },
                format,
                samples,
                blend: None,
                constants: &[],
            },
        )
    }

    pub(super) fn scene_pipeline(&mut self, device: &wgpu::Device, format: PixelFormat, samples: u32) {
        if self.pipelines.iter().any(|(k, _)| *k == (format, samples)) {
            return;
        }
        let buffers = [
            Some(wgpu::VertexBufferLayout {
                array_stride: std::mem::size_of::<Vertex>() as u64,
                step_mode: wgpu::VertexStepMode::Vertex,
                attributes: &MESH_ATTRIBUTES,
            }),
            Some(wgpu::VertexBufferLayout {
                array_stride: std::mem::size_of::<Instance>() as u64,
                step_mode: wgpu::VertexStepMode::Instance,
                attributes: &INSTANCE_ATTRIBUTES,
            }),
        ];
        let textured_buffers = [
            Some(wgpu::VertexBufferLayout {
                array_stride: std::mem::size_of::<Vertex>() as u64,
                step_mode: wgpu::VertexStepMode::Vertex,
                attributes: &TEXTURED_ATTRIBUTES,
            }),
            buffers[1].clone(),
        ];
        let variant = |label, cull, textured: bool| {
            render_pipeline(
                device,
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
                    constants: &[],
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

    pub(super) fn overlay_pipeline(&mut self, device: &wgpu::Device, format: PixelFormat, samples: u32) {
        if self.overlay_pipelines.iter().any(|(k, _)| *k == (format, samples)) {
            return;
        }
        // Interiors: flat colour, interpolated depth, no blending (the fast path); the depth
        // buffer is left to the rims. Rims: the coverage shader, blended, writing its depth so
        // that overlapping rims draw a pixel once.
        let buffers = [Some(wgpu::VertexBufferLayout {
            array_stride: std::mem::size_of::<OverlayVertex>() as u64,
            step_mode: wgpu::VertexStepMode::Vertex,
            attributes: &OVERLAY_ATTRIBUTES,
        })];
        let make = |label, vertex, fragment, blend, depth_write| {
            render_pipeline(
                device,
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
                    constants: &[],
                },
            )
        };
        let interior = make("target interior", "vs_interior", ["fs_interior_gray", "fs_interior"], None, false);
        let over = Some(PREMULTIPLIED_OVER);
        let rim = make("target rim", "vs_overlay", ["fs_overlay_gray", "fs_overlay"], over, true);
        let tag_interior =
            make("tagged target interior", "vs_interior_tag", ["fs_interior_tag_gray", "fs_interior_tag"], None, false);
        let tag_rim = make("tagged target rim", "vs_overlay", ["fs_overlay_tag_gray", "fs_overlay_tag"], over, true);
        self.overlay_pipelines.push(((format, samples), [interior, rim, tag_interior, tag_rim]));
    }
}
