//! The scene lit by its own lights (`Scene::lights`): the lit pipelines (shaders/lit.wgsl,
//! shaders/target_lit.wgsl, shaders/lighting.wgsl), made the first time a view draws such a
//! scene; per view its lighting uniform and its shadow maps (one layer of a depth array per
//! shadowed light, fitted to what the view sees), and the depth passes that fill them. A scene
//! without lights never touches any of it.

use nalgebra::{Isometry3, Point3};

use super::pipelines::{
    render_pipeline, shader_module, PipelineSpec, DEPTH_FORMAT, FRONT_FACE, INSTANCE_ATTRIBUTES, MESH_ATTRIBUTES,
    OVERLAY_ATTRIBUTES, PREMULTIPLIED_OVER, TEXTURED_ATTRIBUTES, WORLD_ATTRIBUTES,
};
use super::upload::{to_cols, Uploaded};
use crate::camera::Intrinsics;
use crate::render::config::PixelFormat;
use crate::render::light::{shadow_projection, view_footprint, LightKind, MAX_LIGHTS, MAX_SHADOWED};
use crate::render::mesh::{Vertex, WorldVertex};
use crate::render::overlay::OverlayVertex;
use crate::render::scene::Scene;

#[repr(C)]
#[derive(Clone, Copy, Debug, Default, bytemuck::Pod, bytemuck::Zeroable)]
struct LightGpu {
    position: [f32; 4],
    radiance: [f32; 4],
    axis: [f32; 4],
    params: [f32; 4],
    shadow_from_world: [[f32; 4]; 4],
}

/// shaders/lighting.wgsl's `Lighting`.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, bytemuck::Pod, bytemuck::Zeroable)]
struct LightingGpu {
    ambient: [f32; 4],
    eye: [f32; 4],
    finishes: [[f32; 4]; 4],
    world_from_camera: [[f32; 4]; 4],
    lights: [LightGpu; MAX_LIGHTS],
}

pub(super) const LIT_SHADER: &str = concat!(
    include_str!("../../../shaders/grid.wgsl"),
    include_str!("../../../shaders/scene.wgsl"),
    include_str!("../../../shaders/lighting.wgsl"),
    include_str!("../../../shaders/lit.wgsl")
);

pub(super) const TARGET_LIT_SHADER: &str = concat!(
    include_str!("../../../shaders/grid.wgsl"),
    include_str!("../../../shaders/target.wgsl"),
    include_str!("../../../shaders/lighting.wgsl"),
    include_str!("../../../shaders/target_lit.wgsl")
);

const SHADOW_SHADER: &str = include_str!("../../../shaders/shadow.wgsl");

/// The pipelines of one (pixel format, samples): the shapes (culled, two-sided, then textured
/// alike), the backdrop (first, after), the targets (interior, rim, then tagged alike).
pub(super) struct LitSet {
    pub(super) scene: [wgpu::RenderPipeline; 4],
    pub(super) backdrop: [wgpu::RenderPipeline; 2],
    pub(super) overlay: [wgpu::RenderPipeline; 4],
}

/// What every lit view shares: layouts, shaders, the shadow pass's pipeline, and the lit
/// pipelines by (format, samples).
pub(super) struct LitPipelines {
    pub(super) lighting_layout: wgpu::BindGroupLayout,
    scene_layout: wgpu::PipelineLayout,
    overlay_layout: wgpu::PipelineLayout,
    pub(super) shadow_view_layout: wgpu::BindGroupLayout,
    pub(super) shadow_pipeline: wgpu::RenderPipeline,
    pub(super) shadow_stride: u64,
    scene_module: wgpu::ShaderModule,
    target_module: wgpu::ShaderModule,
    pub(super) comparison: wgpu::Sampler,
    /// A 1 × 1 white texture's bind group: group 1 of the untextured draws.
    pub(super) blank_texture: wgpu::BindGroup,
    pub(super) sets: Vec<(LitKey, LitSet)>,
}

/// What a lit pipeline is made for: the view's pixel format and samples, and its lights'
/// number, kinds (2 bits each: 0 directional, 1 point, 2 spot) and shadows (a bit each), the
/// shaders' constants.
pub(super) type LitKey = (PixelFormat, u32, [u32; 3]);

/// The key of `scene`'s lights (`LitKey`'s last part).
pub(super) fn light_key(scene: &Scene) -> [u32; 3] {
    let (mut kinds, mut shadows) = (0, 0);
    for (i, l) in scene.lights.iter().take(MAX_LIGHTS).enumerate() {
        let kind = match l.kind {
            LightKind::Directional { .. } => 0,
            LightKind::Point { .. } => 1,
            LightKind::Spot { .. } => 2,
        };
        kinds |= kind << (2 * i);
        shadows |= u32::from(l.shadows) << i;
    }
    [scene.lights.len().min(MAX_LIGHTS) as u32, kinds, shadows]
}

impl LitPipelines {
    pub(super) fn new(
        device: &wgpu::Device,
        queue: &wgpu::Queue,
        view_layout: &wgpu::BindGroupLayout,
        overlay_view_layout: &wgpu::BindGroupLayout,
        texture_layout: &wgpu::BindGroupLayout,
        sampler: &wgpu::Sampler,
    ) -> LitPipelines {
        let lighting_layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("lighting"),
            entries: &[
                wgpu::BindGroupLayoutEntry {
                    binding: 0,
                    visibility: wgpu::ShaderStages::FRAGMENT,
                    ty: wgpu::BindingType::Buffer {
                        ty: wgpu::BufferBindingType::Uniform,
                        has_dynamic_offset: false,
                        min_binding_size: None,
                    },
                    count: None,
                },
                wgpu::BindGroupLayoutEntry {
                    binding: 1,
                    visibility: wgpu::ShaderStages::FRAGMENT,
                    ty: wgpu::BindingType::Texture {
                        sample_type: wgpu::TextureSampleType::Depth,
                        view_dimension: wgpu::TextureViewDimension::D2Array,
                        multisampled: false,
                    },
                    count: None,
                },
                wgpu::BindGroupLayoutEntry {
                    binding: 2,
                    visibility: wgpu::ShaderStages::FRAGMENT,
                    ty: wgpu::BindingType::Sampler(wgpu::SamplerBindingType::Comparison),
                    count: None,
                },
            ],
        });
        let layout = |label, first: &wgpu::BindGroupLayout| {
            device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
                label: Some(label),
                bind_group_layouts: &[Some(first), Some(texture_layout), Some(&lighting_layout)],
                immediate_size: 0,
            })
        };
        let scene_layout = layout("lit scene", view_layout);
        let overlay_layout = layout("lit target", overlay_view_layout);
        let (shadow_view_layout, shadow_layout) = super::pipelines::uniform_layouts(device, "shadow view", true);
        let shadow_module = shader_module(device, "shadow.wgsl", SHADOW_SHADER);
        // Every caster from both sides (an open mesh, a face seen from behind), pushed back by
        // two depth steps and two per unit of slope against acne.
        let shadow_pipeline = device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
            label: Some("shadow"),
            layout: Some(&shadow_layout),
            vertex: wgpu::VertexState {
                module: &shadow_module,
                entry_point: Some("vs_shadow"),
                compilation_options: Default::default(),
                buffers: &[
                    Some(wgpu::VertexBufferLayout {
                        array_stride: std::mem::size_of::<Vertex>() as u64,
                        step_mode: wgpu::VertexStepMode::Vertex,
                        attributes: &MESH_ATTRIBUTES[..1],
                    }),
                    Some(wgpu::VertexBufferLayout {
                        array_stride: std::mem::size_of::<super::pipelines::Instance>() as u64,
                        step_mode: wgpu::VertexStepMode::Instance,
                        attributes: &INSTANCE_ATTRIBUTES[..4],
                    }),
                ],
            },
            primitive: wgpu::PrimitiveState { cull_mode: None, front_face: FRONT_FACE, ..Default::default() },
            depth_stencil: Some(wgpu::DepthStencilState {
                format: DEPTH_FORMAT,
                depth_write_enabled: Some(true),
                depth_compare: Some(wgpu::CompareFunction::Less),
                stencil: Default::default(),
                bias: wgpu::DepthBiasState { constant: 2, slope_scale: 2.0, clamp: 0.0 },
            }),
            multisample: Default::default(),
            fragment: None,
            multiview_mask: None,
            cache: None,
        });
        let comparison = device.create_sampler(&wgpu::SamplerDescriptor {
            label: Some("shadow"),
            address_mode_u: wgpu::AddressMode::ClampToEdge,
            address_mode_v: wgpu::AddressMode::ClampToEdge,
            mag_filter: wgpu::FilterMode::Linear,
            min_filter: wgpu::FilterMode::Linear,
            compare: Some(wgpu::CompareFunction::LessEqual),
            ..Default::default()
        });
        use wgpu::util::DeviceExt;
        let white = device.create_texture_with_data(
            queue,
            &wgpu::TextureDescriptor {
                label: Some("blank texture"),
                size: wgpu::Extent3d { width: 1, height: 1, depth_or_array_layers: 1 },
                mip_level_count: 1,
                sample_count: 1,
                dimension: wgpu::TextureDimension::D2,
                format: wgpu::TextureFormat::Rgba8Unorm,
                usage: wgpu::TextureUsages::TEXTURE_BINDING,
                view_formats: &[],
            },
            wgpu::util::TextureDataOrder::LayerMajor,
            &[255; 4],
        );
        let white_view = white.create_view(&Default::default());
        let blank_texture =
            super::pipelines::texture_bind_group(device, texture_layout, &white_view, sampler, "blank texture");
        let align = device.limits().min_uniform_buffer_offset_alignment as u64;
        LitPipelines {
            lighting_layout,
            scene_layout,
            overlay_layout,
            shadow_view_layout,
            shadow_pipeline,
            shadow_stride: 64u64.div_ceil(align) * align,
            scene_module: shader_module(device, "lit.wgsl", LIT_SHADER),
            target_module: shader_module(device, "target_lit.wgsl", TARGET_LIT_SHADER),
            comparison,
            blank_texture,
            sets: Vec::new(),
        }
    }

    /// Makes the lit pipelines of views of this format and sample count, for these lights, once.
    pub(super) fn prepare(&mut self, device: &wgpu::Device, key: LitKey) {
        if self.sets.iter().any(|(k, _)| *k == key) {
            return;
        }
        let (format, samples, [count, kinds, shadows]) = key;
        let constants =
            [("light_count", count as f64), ("light_kinds", kinds as f64), ("light_shadows", shadows as f64)];
        let instances = wgpu::VertexBufferLayout {
            array_stride: std::mem::size_of::<super::pipelines::Instance>() as u64,
            step_mode: wgpu::VertexStepMode::Instance,
            attributes: &INSTANCE_ATTRIBUTES,
        };
        let mesh = |attributes| wgpu::VertexBufferLayout {
            array_stride: std::mem::size_of::<Vertex>() as u64,
            step_mode: wgpu::VertexStepMode::Vertex,
            attributes,
        };
        let plain_buffers = [Some(mesh(&MESH_ATTRIBUTES)), Some(instances.clone())];
        let textured_buffers = [Some(mesh(&TEXTURED_ATTRIBUTES)), Some(instances)];
        let scene = |label, cull, textured: bool| {
            render_pipeline(
                device,
                &PipelineSpec {
                    label,
                    layout: &self.scene_layout,
                    module: &self.scene_module,
                    vertex: if textured { "vs_lit_textured" } else { "vs_lit" },
                    buffers: if textured { &textured_buffers } else { &plain_buffers },
                    cull,
                    depth_write: true,
                    depth_compare: wgpu::CompareFunction::Less,
                    fragment: if textured {
                        ["fs_lit_textured_gray", "fs_lit_textured"]
                    } else {
                        ["fs_lit_gray", "fs_lit"]
                    },
                    format,
                    samples,
                    blend: None,
                    constants: &constants,
                },
            )
        };
        let back = Some(wgpu::Face::Back);
        let scene = [
            scene("lit scene", back, false),
            scene("lit scene, two-sided", None, false),
            scene("lit textured", back, true),
            scene("lit textured, two-sided", None, true),
        ];
        let world_buffers = [Some(wgpu::VertexBufferLayout {
            array_stride: std::mem::size_of::<WorldVertex>() as u64,
            step_mode: wgpu::VertexStepMode::Vertex,
            attributes: &WORLD_ATTRIBUTES,
        })];
        let backdrop = [false, true].map(|after| {
            render_pipeline(
                device,
                &PipelineSpec {
                    label: "lit backdrop",
                    layout: &self.scene_layout,
                    module: &self.scene_module,
                    vertex: "vs_lit_world",
                    buffers: &world_buffers,
                    cull: back,
                    depth_write: after,
                    depth_compare: if after { wgpu::CompareFunction::Less } else { wgpu::CompareFunction::Always },
                    fragment: ["fs_lit_world_gray", "fs_lit_world"],
                    format,
                    samples,
                    blend: None,
                    constants: &constants,
                },
            )
        });
        let overlay_buffers = [Some(wgpu::VertexBufferLayout {
            array_stride: std::mem::size_of::<OverlayVertex>() as u64,
            step_mode: wgpu::VertexStepMode::Vertex,
            attributes: &OVERLAY_ATTRIBUTES,
        })];
        let over = Some(PREMULTIPLIED_OVER);
        let overlay = |label, vertex, fragment, blend, depth_write| {
            render_pipeline(
                device,
                &PipelineSpec {
                    label,
                    layout: &self.overlay_layout,
                    module: &self.target_module,
                    vertex,
                    buffers: &overlay_buffers,
                    cull: None,
                    depth_write,
                    depth_compare: wgpu::CompareFunction::Less,
                    fragment,
                    format,
                    samples,
                    blend,
                    constants: &constants,
                },
            )
        };
        let overlay = [
            overlay("lit target interior", "vs_interior_tag", ["fs_interior_lit_gray", "fs_interior_lit"], None, false),
            overlay("lit target rim", "vs_overlay", ["fs_overlay_lit_gray", "fs_overlay_lit"], over, true),
            overlay(
                "lit tagged target interior",
                "vs_interior_tag",
                ["fs_interior_lit_tag_gray", "fs_interior_lit_tag"],
                None,
                false,
            ),
            overlay(
                "lit tagged target rim",
                "vs_overlay",
                ["fs_overlay_lit_tag_gray", "fs_overlay_lit_tag"],
                over,
                true,
            ),
        ];
        self.sets.push((key, LitSet { scene, backdrop, overlay }));
    }

    pub(super) fn set(&self, key: LitKey) -> &LitSet {
        #[expect(clippy::expect_used, reason = "light_view makes the lit set of every view it lights")]
        &self.sets.iter().find(|(k, _)| *k == key).expect("prepared").1
    }
}

/// One view's lighting: its uniform, its shadow maps (a layer per shadowed light) and what
/// binds them, and the shadow passes' clip-from-world slots.
pub(super) struct ViewLighting {
    uniform: wgpu::Buffer,
    pub(super) bind_group: wgpu::BindGroup,
    size: u32,
    pub(super) layers: Vec<wgpu::TextureView>,
    shadow_uniform: wgpu::Buffer,
    pub(super) shadow_bind_group: wgpu::BindGroup,
    /// Layers to fill this frame (shadowed lights with a map).
    pub(super) used: usize,
    /// The pipelines this frame's lights need.
    pub(super) key: [u32; 3],
}

impl ViewLighting {
    pub(super) fn new(device: &wgpu::Device, lit: &LitPipelines, size: u32) -> ViewLighting {
        let uniform = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("lighting"),
            size: std::mem::size_of::<LightingGpu>() as u64,
            usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let maps = device.create_texture(&wgpu::TextureDescriptor {
            label: Some("shadow maps"),
            size: wgpu::Extent3d { width: size, height: size, depth_or_array_layers: MAX_SHADOWED as u32 },
            mip_level_count: 1,
            sample_count: 1,
            dimension: wgpu::TextureDimension::D2,
            format: DEPTH_FORMAT,
            usage: wgpu::TextureUsages::RENDER_ATTACHMENT | wgpu::TextureUsages::TEXTURE_BINDING,
            view_formats: &[],
        });
        let array = maps.create_view(&wgpu::TextureViewDescriptor {
            dimension: Some(wgpu::TextureViewDimension::D2Array),
            ..Default::default()
        });
        let layers = (0..MAX_SHADOWED as u32)
            .map(|k| {
                maps.create_view(&wgpu::TextureViewDescriptor {
                    dimension: Some(wgpu::TextureViewDimension::D2),
                    base_array_layer: k,
                    array_layer_count: Some(1),
                    ..Default::default()
                })
            })
            .collect();
        let bind_group = device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("lighting"),
            layout: &lit.lighting_layout,
            entries: &[
                wgpu::BindGroupEntry { binding: 0, resource: uniform.as_entire_binding() },
                wgpu::BindGroupEntry { binding: 1, resource: wgpu::BindingResource::TextureView(&array) },
                wgpu::BindGroupEntry { binding: 2, resource: wgpu::BindingResource::Sampler(&lit.comparison) },
            ],
        });
        let shadow_uniform = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("shadow views"),
            size: lit.shadow_stride * MAX_SHADOWED as u64,
            usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let shadow_bind_group = device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("shadow views"),
            layout: &lit.shadow_view_layout,
            entries: &[wgpu::BindGroupEntry {
                binding: 0,
                resource: wgpu::BindingResource::Buffer(wgpu::BufferBinding {
                    buffer: &shadow_uniform,
                    offset: 0,
                    size: std::num::NonZeroU64::new(64),
                }),
            }],
        });
        ViewLighting { uniform, bind_group, size, layers, shadow_uniform, shadow_bind_group, used: 0, key: [0; 3] }
    }

    pub(super) fn size(&self) -> u32 {
        self.size
    }

    /// Writes this frame's lighting of a view from `world_from_camera`: the lights, the
    /// ambient light, the finishes, and each shadowed light's map fitted to the view.
    pub(super) fn write(
        &mut self,
        queue: &wgpu::Queue,
        lit: &LitPipelines,
        scene: &Scene,
        uploaded: &Uploaded,
        camera: &Intrinsics,
        world_from_camera: &Isometry3<f64>,
    ) {
        let eye = Point3::from(world_from_camera.translation.vector);
        // Receivers: what the view sees from the table's top up to the highest object; casters:
        // every object.
        let z_top = uploaded.bounds.iter().map(|p| p.z).fold(0.0f64, f64::max).min(eye.z - 0.01).max(0.0);
        let receivers = view_footprint(camera, world_from_camera, z_top, 3.0);
        let mut out = LightingGpu {
            ambient: [scene.ambient as f32; 4],
            eye: [eye.x as f32, eye.y as f32, eye.z as f32, 1.0],
            world_from_camera: to_cols(&world_from_camera.to_homogeneous()),
            ..Default::default()
        };
        let f = &scene.finishes;
        for (k, finish) in [f.plain, f.target, f.table, f.target].iter().enumerate() {
            out.finishes[k] = [finish.specular as f32, finish.shininess as f32, 0.0, 0.0];
        }
        self.used = 0;
        self.key = light_key(scene);
        for (k, light) in scene.lights.iter().take(MAX_LIGHTS).enumerate() {
            let rgb = light.color.map(|c| (c * light.intensity) as f32);
            let g = &mut out.lights[k];
            g.radiance = [rgb[0], rgb[1], rgb[2], -1.0];
            match light.kind {
                LightKind::Directional { toward } => {
                    let t = toward.normalize();
                    g.position = [t.x as f32, t.y as f32, t.z as f32, 0.0];
                }
                LightKind::Point { position } => {
                    g.position = [position.x as f32, position.y as f32, position.z as f32, 1.0];
                }
                LightKind::Spot { position, axis, inner_deg, outer_deg } => {
                    let a = axis.normalize();
                    g.position = [position.x as f32, position.y as f32, position.z as f32, 2.0];
                    g.axis = [a.x as f32, a.y as f32, a.z as f32, outer_deg.to_radians().cos() as f32];
                    g.params[0] = inner_deg.to_radians().cos() as f32;
                }
            }
            if light.shadows && self.used < MAX_SHADOWED {
                if let Some((m, texel)) = shadow_projection(&light.kind, &receivers, &uploaded.bounds, self.size) {
                    g.radiance[3] = self.used as f32;
                    g.params[1] = texel as f32;
                    g.params[2] = if matches!(light.kind, LightKind::Directional { .. }) { 0.0 } else { 1.0 };
                    g.shadow_from_world = to_cols(&m);
                    queue.write_buffer(
                        &self.shadow_uniform,
                        self.used as u64 * lit.shadow_stride,
                        bytemuck::bytes_of(&to_cols(&m)),
                    );
                    self.used += 1;
                }
            }
        }
        queue.write_buffer(&self.uniform, 0, bytemuck::bytes_of(&out));
    }
}

/// Records the depth passes of a view's shadow maps: every instanced shape (the target cubes as
/// boxes) and every mesh, from each shadowed light.
pub(super) fn record_shadows(
    encoder: &mut wgpu::CommandEncoder,
    lit: &LitPipelines,
    lighting: &ViewLighting,
    uploaded: &Uploaded,
) {
    for layer in 0..lighting.used {
        let mut pass = encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
            label: Some("shadow"),
            color_attachments: &[],
            depth_stencil_attachment: Some(wgpu::RenderPassDepthStencilAttachment {
                view: &lighting.layers[layer],
                depth_ops: Some(wgpu::Operations { load: wgpu::LoadOp::Clear(1.0), store: wgpu::StoreOp::Store }),
                stencil_ops: None,
            }),
            timestamp_writes: None,
            occlusion_query_set: None,
            multiview_mask: None,
        });
        pass.set_pipeline(&lit.shadow_pipeline);
        pass.set_bind_group(0, &lighting.shadow_bind_group, &[(layer as u64 * lit.shadow_stride) as u32]);
        pass.set_vertex_buffer(1, uploaded.instances.slice(..));
        for k in 0..4 {
            if uploaded.ranges[k].is_empty() {
                continue;
            }
            let mesh = &uploaded.meshes[if k == 3 { 0 } else { k }];
            pass.set_vertex_buffer(0, mesh.vertices.slice(..));
            pass.set_index_buffer(mesh.indices.slice(..), wgpu::IndexFormat::Uint32);
            pass.draw_indexed(0..mesh.count, 0, uploaded.ranges[k].clone());
        }
        for (entry, _, instances) in &uploaded.mesh_draws {
            let (_, mesh) = uploaded.meshes_on_device.get(*entry);
            pass.set_vertex_buffer(0, mesh.vertices.slice(..));
            pass.set_index_buffer(mesh.indices.slice(..), wgpu::IndexFormat::Uint32);
            pass.draw_indexed(0..mesh.count, 0, instances.clone());
        }
    }
}
