//! The off-screen renderer: [`Renderer`] keeps the device and what it made on it, and draws
//! each frame in order: upload the scene (`upload.rs`), prepare each view, record the passes
//! into the surfaces (`targets.rs`) with the pipelines (`pipelines.rs`), submit or batch
//! (`queue.rs`), read back.

mod lit;
mod pipelines;
mod queue;
mod targets;
mod upload;

use std::sync::atomic::Ordering;

use nalgebra::{Isometry3, Point3};

use super::config::{PixelFormat, RenderConfig};
use super::device::Gpu;
use super::error::RenderError;
use super::mesh;
use super::overlay::{project_target, OverlayGpu, OverlayVertex, MAX_TARGETS, MAX_VERTICES_PER_TARGET};
use super::scene::{Scene, Shape};
use crate::camera::PixelRect;
use pipelines::Pipelines;
use queue::Queue;
pub use targets::ViewId;
use targets::{Outputs, Placement, Surface, View, ViewFrame, WINDOW_GRANULE};
use upload::{to_cols, Uploaded};

#[repr(C)]
#[derive(Clone, Copy, Debug, bytemuck::Pod, bytemuck::Zeroable)]
struct ViewUniform {
    clip_from_world: [[f32; 4]; 4],
    light: [f32; 4],
    image: [f32; 4],
    /// The tagged target's code (bits 0–17, 18–35) and fraction, for the boxes drawn where the
    /// overlay cannot draw the target (shaders/scene.wgsl, material 3).
    tag: [f32; 4],
    /// The table's texture (`TableTexture::code`) and its scale, m.
    table: [f32; 4],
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
    /// Shaders, layouts and the pipelines made so far.
    pipes: Pipelines,
    /// The current scene's data on the device: meshes, textures, instances, the backdrop.
    uploaded: Uploaded,
    /// The views and the surfaces they render into and are read back from.
    outputs: Outputs,
    /// Submissions, and the batch being recorded.
    queue: Queue,
    /// The lit pipelines, made the first time a scene with its own lights is drawn, and each
    /// view's lighting and shadow maps (by view), made the first time it draws one.
    lit: Option<lit::LitPipelines>,
    view_lighting: Vec<Option<lit::ViewLighting>>,
}

impl Renderer {
    pub fn new(gpu: Gpu) -> Self {
        let pipes = Pipelines::new(&gpu.device);
        let uploaded = Uploaded::new(&gpu.device);
        let outputs = Outputs {
            views: Vec::new(),
            surfaces: Vec::new(),
            window_surfaces: Vec::new(),
            next_slot: 0,
            member_scratch: Vec::new(),
        };
        let queue = Queue { submissions: 0, on: false, open: None, flushed: 0, instance_base: 0, views: Vec::new() };
        Renderer { gpu, pipes, uploaded, outputs, queue, lit: None, view_lighting: Vec::new() }
    }

    /// The adapter, as "name (backend)".
    pub fn adapter(&self) -> String {
        self.gpu.describe()
    }

    pub fn gpu(&self) -> &Gpu {
        &self.gpu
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
        for surface in 0..self.outputs.surfaces.len() {
            let ids: Vec<usize> =
                (0..self.outputs.views.len()).filter(|&k| self.outputs.views[k].surface == surface).collect();
            if ids.len() == count as usize
                && ids.iter().all(|&k| self.outputs.views[k].released && self.outputs.views[k].config == config)
            {
                for &k in &ids {
                    self.outputs.views[k].released = false;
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
        self.pipes.prepare(&self.gpu.device, config.format, config.samples);
        let surface = Surface::new(
            &self.gpu.device,
            config.format,
            config.samples,
            config.camera.width * count,
            config.camera.height,
        );
        self.outputs.surfaces.push(surface);
        let surface = self.outputs.surfaces.len() - 1;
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
                layout: &self.pipes.layout,
                entries: &[wgpu::BindGroupEntry { binding: 0, resource: uniform.as_entire_binding() }],
            });
            let overlay_uniform = device.create_buffer(&wgpu::BufferDescriptor {
                label: Some("overlay"),
                size: self.pipes.overlay_stride * MAX_TARGETS as u64,
                usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
                mapped_at_creation: false,
            });
            let overlay_bind_group = device.create_bind_group(&wgpu::BindGroupDescriptor {
                label: Some("overlay"),
                layout: &self.pipes.overlay_layout,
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
            let cover = upload::backdrop_buffer(device, cover_capacity);
            let row = (config.camera.width * config.format.bytes_per_pixel() as u32) as usize;
            self.outputs.views.push(View {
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
            ids.push(ViewId(self.outputs.views.len() - 1));
        }
        Ok(ids)
    }

    /// Writes one view's uniforms and geometry for this frame and decides how it draws
    /// (`View::frame`).
    fn prepare_view(&mut self, id: ViewId, world_from_camera: &Isometry3<f64>, scene: &Scene) {
        let view = &self.outputs.views[id.0];
        let c = view.config;
        let clip = c.camera.clip_from_camera(c.near, c.far) * world_from_camera.inverse().to_homogeneous();
        let light = scene.light_toward.normalize();
        let uniform = ViewUniform {
            clip_from_world: to_cols(&clip),
            light: [light.x as f32, light.y as f32, light.z as f32, scene.ambient as f32],
            image: [c.camera.width as f32, c.camera.height as f32, view.origin_x as f32, 0.0],
            tag: self
                .uploaded
                .targets
                .iter()
                .find_map(|t| t.2)
                .map_or([0.0; 4], |t| [(t.code & 0x3ffff) as f32, (t.code >> 18) as f32, t.fraction as f32, 1.0]),
            table: [scene.table_texture.code(), scene.texture_scale_m as f32, 0.0, 0.0],
        };
        self.gpu.queue.write_buffer(&view.uniform, 0, bytemuck::bytes_of(&uniform));
        // The target cubes with analytic coverage, unless one is too close to the near plane
        // (then all of them are drawn as ordinary boxes in this view).
        let camera_from_world = world_from_camera.inverse();
        let mut overlay = [OverlayGpu::default(); MAX_TARGETS];
        let mut frame = std::mem::take(&mut self.outputs.views[id.0].frame);
        frame.overlay_ok = c.analytic_target && self.uploaded.targets.len() <= MAX_TARGETS;
        frame.draws.clear();
        self.uploaded.visible_meshes(&clip, &mut frame.meshes);
        let (vertices, rim) = (&mut self.uploaded.overlay_vertices, &mut self.uploaded.rim_scratch);
        vertices.clear();
        for (i, (world_from_cube, size, tag)) in self.uploaded.targets.iter().enumerate().take(MAX_TARGETS) {
            match project_target(
                &c.camera,
                &camera_from_world,
                world_from_cube,
                *size,
                tag.as_ref(),
                scene,
                c.near,
                c.far,
            ) {
                Some(t) => {
                    overlay[i].target = t.gpu;
                    rim.clear();
                    let start = vertices.len() as u32;
                    t.push_geometry(i as u32, &c.camera, c.near, c.far, vertices, rim);
                    let middle = vertices.len() as u32;
                    vertices.extend_from_slice(rim);
                    frame.draws.push((
                        t.gpu.depth[0],
                        i as u32,
                        start..middle,
                        middle..vertices.len() as u32,
                        tag.is_some(),
                    ));
                }
                None => frame.overlay_ok = false,
            }
        }
        // Far to near: a target's rim blends over the targets behind it, drawn before.
        frame.draws.sort_by(|a, b| b.0.total_cmp(&a.0));
        let view = &self.outputs.views[id.0];
        if frame.overlay_ok && !self.uploaded.targets.is_empty() {
            for (i, slot) in overlay.iter_mut().enumerate().take(self.uploaded.targets.len()) {
                slot.size = [c.camera.width as f32, c.camera.height as f32, view.origin_x as f32, 0.0];
                slot.intrinsics = [c.camera.fx as f32, c.camera.fy as f32, c.camera.cx as f32, c.camera.cy as f32];
                slot.clip = [c.near as f32, c.far as f32, 0.0, 0.0];
                let (x, y) = view.placement.offset;
                slot.origin = [x as f32, y as f32, 0.0, 0.0];
                self.gpu.queue.write_buffer(
                    &view.overlay_uniform,
                    i as u64 * self.pipes.overlay_stride,
                    bytemuck::bytes_of(slot),
                );
            }
            self.gpu.queue.write_buffer(&view.overlay_vertices, 0, bytemuck::cast_slice(vertices));
        }
        // Whether nothing else can lie behind the table in this view (every object's bounding
        // box above its top, the camera too): then the table is drawn first, with no depth test
        // or writes, and the rest over it; otherwise after the rest, writing depth.
        let eye = Point3::from(world_from_camera.translation.vector);
        frame.clear_of_table = match self.uploaded.backdrop_objects.as_slice() {
            [] => true,
            [table] => {
                let Shape::Box { size } = table.shape else { unreachable!("backdrop objects are boxes") };
                mesh::clear_of_box(&table.world_from_object, &size, &eye, self.uploaded.bounds.iter().copied())
            }
            _ => false,
        };
        // The table filling the view: clear to its light squares, draw the dark ones in sight
        // (not under the scene's own lights: the table's light varies).
        frame.clear = scene.background;
        frame.cover = None;
        frame.lit = !scene.lights.is_empty();
        frame.textured_table = scene.table_texture != crate::render::scene::TableTexture::Checker;
        if frame.lit {
            self.light_view(id, world_from_camera, scene);
        }
        if let (true, false, false, [table]) =
            (frame.clear_of_table, frame.lit, frame.textured_table, self.uploaded.backdrop_objects.as_slice())
        {
            let Shape::Box { size } = table.shape else { unreachable!("backdrop objects are boxes") };
            let albedo = [table.rgba[0], table.rgba[1], table.rgba[2]];
            self.uploaded.cover_scratch.clear();
            if let Some(n) = mesh::checker_top_cover(
                &table.world_from_object,
                &size,
                albedo,
                &c,
                world_from_camera,
                &mut self.uploaded.cover_scratch,
            ) {
                // Lit as shaders/scene.wgsl's vs_world lights the squares.
                let light = scene.ambient + (1.0 - scene.ambient) * n.dot(&scene.light_toward.normalize()).max(0.0);
                let rgb = albedo.map(|a| a as f64 * light);
                frame.clear = match c.format {
                    PixelFormat::Gray | PixelFormat::GrayLinear => {
                        [0.299 * rgb[0] + 0.587 * rgb[1] + 0.114 * rgb[2]; 3]
                    }
                    PixelFormat::Rgba => rgb,
                };
                let view = &mut self.outputs.views[id.0];
                if self.uploaded.cover_scratch.len() > view.cover_capacity {
                    view.cover_capacity = self.uploaded.cover_scratch.len().next_power_of_two();
                    view.cover = upload::backdrop_buffer(&self.gpu.device, view.cover_capacity);
                }
                self.gpu.queue.write_buffer(&view.cover, 0, bytemuck::cast_slice(&self.uploaded.cover_scratch));
                frame.cover = Some(self.uploaded.cover_scratch.len() as u32);
            }
        }
        self.outputs.views[id.0].frame = frame;
    }

    /// Makes (the first time) and writes the lighting of a view of a scene with its own lights.
    fn light_view(&mut self, id: ViewId, world_from_camera: &Isometry3<f64>, scene: &Scene) {
        let device = &self.gpu.device;
        let pipes = &self.pipes;
        let lit = self.lit.get_or_insert_with(|| {
            lit::LitPipelines::new(
                device,
                &self.gpu.queue,
                &pipes.layout,
                &pipes.overlay_layout,
                &pipes.texture_layout,
                &pipes.sampler,
            )
        });
        let view = &self.outputs.views[id.0];
        lit.prepare(device, (view.config.format, view.config.samples, lit::light_key(scene)));
        let size = scene.shadow_map_px.clamp(64, device.limits().max_texture_dimension_2d);
        if self.view_lighting.len() <= id.0 {
            self.view_lighting.resize_with(id.0 + 1, || None);
        }
        let slot = &mut self.view_lighting[id.0];
        if slot.as_ref().is_none_or(|l| l.size() != size) {
            *slot = Some(lit::ViewLighting::new(device, lit, size));
        }
        #[expect(clippy::expect_used, reason = "made just above")]
        let lighting = slot.as_mut().expect("made");
        lighting.write(&self.gpu.queue, lit, scene, &self.uploaded, &view.config.camera, world_from_camera);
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
            let c = &self.outputs.views[id.0].config.camera;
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
            let view = &mut self.outputs.views[id.0];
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
                .filter_map(|((id, _), w)| w.filter(|_| self.outputs.views[id.0].surface == home).map(|w| (*id, w)))
                .collect();
            let slot = |w: u32| w.div_ceil(WINDOW_GRANULE) * WINDOW_GRANULE;
            let width: u32 = members.iter().map(|(_, w)| slot(w.width)).sum();
            let height = members.iter().map(|(_, w)| slot(w.height)).max().unwrap_or(0);
            if width > max || height > max {
                continue;
            }
            let c = self.outputs.views[members[0].0 .0].config;
            let surface = self.outputs.window_surface(
                &self.gpu.device,
                self.queue.submissions,
                c.format,
                c.samples,
                width,
                height,
            );
            let mut x = 0;
            for (id, rect) in members {
                self.outputs.views[id.0].placement =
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
        if self.queue.on && views.iter().any(|(id, _)| self.queue.views.contains(id)) {
            self.flush();
        }
        self.uploaded.upload_scene(&self.gpu, &self.pipes, &mut self.queue, scene);
        self.queue.submissions += 1;
        let slot = self.outputs.next_slot;
        self.outputs.next_slot = 1 - slot;
        self.place(views, windows);
        for (id, world_from_camera) in views {
            self.prepare_view(*id, world_from_camera, scene);
        }
        self.agree_on_clear(scene, views);
        // The surfaces drawn into, in the order their views come.
        let mut surfaces: Vec<usize> = Vec::with_capacity(views.len());
        for (id, _) in views {
            let s = self.outputs.views[id.0].placement.surface;
            if !surfaces.contains(&s) {
                surfaces.push(s);
            }
        }
        // Batching: the batch's command buffer so far, and the read-back buffers it fills.
        let (mut encoder, mut maps) = match self.queue.open.take() {
            Some(batch) => batch,
            None => (self.gpu.device.create_command_encoder(&Default::default()), Vec::new()),
        };
        for &surface_index in &surfaces {
            self.record_surface(&mut encoder, surface_index, slot, views);
        }
        for &s in &surfaces {
            let surface = &mut self.outputs.surfaces[s];
            surface.pending += 1;
            surface.readback[slot].ready.store(false, Ordering::Release);
        }
        let submission = Submission {
            serial: self.queue.submissions,
            slot,
            views: views.iter().map(|(v, _)| (*v, self.outputs.views[v.0].placement)).collect(),
            surfaces,
        };
        if self.queue.on {
            // Kept for the flush: one queue submission for every frame of the batch.
            maps.extend(submission.surfaces.iter().map(|&s| (s, slot)));
            self.queue.open = Some((encoder, maps));
            self.queue.views.extend(views.iter().map(|(id, _)| *id));
        } else {
            self.gpu.queue.submit(Some(encoder.finish()));
            for &s in &submission.surfaces {
                self.outputs.map_readback(s, slot);
            }
            self.queue.flushed = self.queue.submissions;
        }
        submission
    }

    /// Views that share a surface when drawn whole clear to one colour: where they want
    /// different ones (one eye sees past the table's edge), they all draw the table in full on
    /// the background. Decided by that surface whether or not they draw windows, so that a
    /// window's pixels are the whole image's.
    fn agree_on_clear(&mut self, scene: &Scene, views: &[(ViewId, Isometry3<f64>)]) {
        let mut homes: Vec<usize> = Vec::with_capacity(views.len());
        for (id, _) in views {
            let s = self.outputs.views[id.0].surface;
            if !homes.contains(&s) {
                homes.push(s);
            }
        }
        for home in homes {
            let mut members = std::mem::take(&mut self.outputs.member_scratch);
            members.clear();
            members.extend(views.iter().map(|(id, _)| *id).filter(|id| self.outputs.views[id.0].surface == home));
            let first = self.outputs.views[members[0].0].frame.clear;
            if members.iter().any(|id| self.outputs.views[id.0].frame.clear != first) {
                for id in &members {
                    let frame = &mut self.outputs.views[id.0].frame;
                    frame.cover = None;
                    frame.clear = scene.background;
                }
            }
            self.outputs.member_scratch = members;
        }
    }

    /// Records the pass of the views of `views` placed in surface `surface_index`, and the copy
    /// of its pixels into read-back buffer `slot`.
    fn record_surface(
        &mut self,
        encoder: &mut wgpu::CommandEncoder,
        surface_index: usize,
        slot: usize,
        views: &[(ViewId, Isometry3<f64>)],
    ) {
        let mut members = std::mem::take(&mut self.outputs.member_scratch);
        members.clear();
        members.extend(
            views.iter().map(|(id, _)| *id).filter(|id| self.outputs.views[id.0].placement.surface == surface_index),
        );
        let [r, g, b] = self.outputs.views[members[0].0].frame.clear;
        // The shadow maps of the views lit by the scene's lights, before the pass that reads them.
        for id in &members {
            let view = &self.outputs.views[id.0];
            if let (true, Some(Some(lighting)), Some(lit)) = (view.frame.lit, self.view_lighting.get(id.0), &self.lit) {
                lit::record_shadows(encoder, lit, lighting, &self.uploaded);
            }
        }
        let surface = &self.outputs.surfaces[surface_index];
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
                    depth_ops: Some(wgpu::Operations { load: wgpu::LoadOp::Clear(1.0), store: wgpu::StoreOp::Discard }),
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
        self.outputs.member_scratch = members;
    }

    /// Batching: while on, [`Renderer::submit`] records its frame without handing it to the
    /// GPU, and [`Renderer::flush`] (or the first [`Renderer::collect`]) submits everything
    /// recorded in one submission: a program stepping many simulations in lock-step renders
    /// all their frames with one submission and one wait. Turning it off flushes.
    pub fn set_batching(&mut self, on: bool) {
        if !on {
            self.flush();
        }
        self.queue.on = on;
    }

    /// Submits the frames recorded while batching (nothing when there are none).
    pub fn flush(&mut self) {
        if let Some((encoder, maps)) = self.queue.open.take() {
            self.gpu.queue.submit(Some(encoder.finish()));
            for (s, slot) in maps {
                self.outputs.map_readback(s, slot);
            }
        }
        self.queue.flushed = self.queue.submissions;
        self.queue.instance_base = 0;
        self.queue.views.clear();
    }

    /// Records one view's draws into its surface's pass, within its viewport.
    fn draw_view(&self, pass: &mut wgpu::RenderPass<'_>, id: ViewId) {
        let view = &self.outputs.views[id.0];
        let frame = &view.frame;
        let key = (view.config.format, view.config.samples);
        // A scene with its own lights draws with the lit pipelines, its lighting and shadow maps
        // bound as group 2 and a texture always bound as group 1 (blank for untextured draws);
        // otherwise with the single light's.
        let lit = match (frame.lit, self.view_lighting.get(id.0), &self.lit) {
            (true, Some(Some(lighting)), Some(pipes)) => Some((pipes, lighting)),
            _ => None,
        };
        let (backdrop, pipelines, overlay): ([&wgpu::RenderPipeline; 2], &[wgpu::RenderPipeline; 4], _) = match lit {
            Some((pipes, lighting)) => {
                let set = pipes.set((key.0, key.1, lighting.key));
                ([&set.backdrop[0], &set.backdrop[1]], &set.scene, &set.overlay)
            }
            None => {
                let backdrop = made(&self.pipes.backdrop_pipelines, key);
                let textured = 2 * usize::from(frame.textured_table);
                let chosen = [&backdrop[textured], &backdrop[1 + textured]];
                (chosen, made(&self.pipes.pipelines, key), made(&self.pipes.overlay_pipelines, key))
            }
        };
        let [backdrop_first, backdrop_after] = backdrop;
        let (w, h) = (view.config.camera.width, view.config.camera.height);
        let Placement { offset: (x, y), rect, .. } = view.placement;
        // The whole camera's viewport, placed so that the window lands in the surface; the
        // scissor keeps the draws to the window.
        pass.set_viewport(x as f32, y as f32, w as f32, h as f32, 0.0, 1.0);
        pass.set_scissor_rect((x + rect.x as i32) as u32, (y + rect.y as i32) as u32, rect.width, rect.height);
        pass.set_bind_group(0, &view.bind_group, &[]);
        if let Some((pipes, lighting)) = lit {
            pass.set_bind_group(1, &pipes.blank_texture, &[]);
            pass.set_bind_group(2, &lighting.bind_group, &[]);
        }
        // (Never a cover under the scene's own lights: prepare_view draws the table whole.)
        let (buffer, count) = match frame.cover {
            Some(count) => (&view.cover, count),
            None => (&self.uploaded.backdrop, self.uploaded.backdrop_count),
        };
        if frame.clear_of_table && count > 0 {
            pass.set_pipeline(backdrop_first);
            pass.set_vertex_buffer(0, buffer.slice(..));
            pass.draw(0..count, 0..1);
        }
        let culled = &pipelines[0];
        pass.set_pipeline(culled);
        pass.set_vertex_buffer(1, self.uploaded.instances.slice(..));
        for k in 0..4 {
            if self.uploaded.ranges[k].is_empty() || (k == 3 && frame.overlay_ok) {
                continue;
            }
            let mesh = &self.uploaded.meshes[if k == 3 { 0 } else { k }];
            pass.set_vertex_buffer(0, mesh.vertices.slice(..));
            pass.set_index_buffer(mesh.indices.slice(..), wgpu::IndexFormat::Uint32);
            pass.draw_indexed(0..mesh.count, 0, self.uploaded.ranges[k].clone());
        }
        // (culled, textured) of the pipeline set last.
        let mut set = (true, false);
        for (entry, texture, instances) in &frame.meshes {
            let (source, mesh) = self.uploaded.meshes_on_device.get(*entry);
            let wanted = (source.is_closed(), texture.is_some());
            if wanted != set {
                set = wanted;
                pass.set_pipeline(&pipelines[usize::from(!set.0) + 2 * usize::from(set.1)]);
            }
            match (texture, lit) {
                (Some(t), _) => pass.set_bind_group(1, self.uploaded.textures.get(*t).1, &[]),
                (None, Some((pipes, _))) => pass.set_bind_group(1, &pipes.blank_texture, &[]),
                (None, None) => {}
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
        if frame.overlay_ok && !self.uploaded.targets.is_empty() {
            if let Some((pipes, _)) = lit {
                pass.set_bind_group(1, &pipes.blank_texture, &[]);
            }
            pass.set_vertex_buffer(0, view.overlay_vertices.slice(..));
            for (_, slot, interior, rim, tagged) in &frame.draws {
                let offset = (*slot as u64 * self.pipes.overlay_stride) as u32;
                let [interior_pipeline, rim_pipeline] = [0, 1].map(|k| &overlay[k + 2 * usize::from(*tagged)]);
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
        if submission.serial > self.queue.flushed {
            self.flush();
        }
        self.gpu.device.poll(wgpu::PollType::wait_indefinitely()).map_err(|e| RenderError::Readback(e.to_string()))?;
        for &s in &submission.surfaces {
            let surface = &mut self.outputs.surfaces[s];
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
                    let view = &mut self.outputs.views[id.0];
                    let channels = view.config.format.bytes_per_pixel();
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

    /// Gives a view back: its id must not be used again; a later `add_view` with the same
    /// settings reuses its textures and buffers.
    pub fn release_view(&mut self, view: ViewId) {
        if let Some(v) = self.outputs.views.get_mut(view.0) {
            v.released = true;
        }
    }

    /// Views allocated (in use or given back for reuse).
    pub fn allocated_views(&self) -> usize {
        self.outputs.views.len()
    }

    pub fn view_config(&self, view: ViewId) -> &RenderConfig {
        &self.outputs.views[view.0].config
    }

    /// The pixels of a view's last collected frame, rows top to bottom, without padding: the
    /// whole image, or the window it rendered ([`Renderer::pixels_window`]).
    pub fn pixels(&self, view: ViewId) -> &[u8] {
        &self.outputs.views[view.0].pixels
    }

    /// The part of the view's image that [`Renderer::pixels`] holds.
    pub fn pixels_window(&self, view: ViewId) -> PixelRect {
        self.outputs.views[view.0].pixels_rect
    }

    /// The last collected frame of a gray view as an image (the window alone, when it rendered
    /// one).
    #[expect(clippy::expect_used, reason = "the pixels read back are width × height gray bytes")]
    pub fn gray_image(&self, view: ViewId) -> image::GrayImage {
        let v = &self.outputs.views[view.0];
        assert_eq!(v.config.format, PixelFormat::Gray, "gray_image of an RGBA view");
        image::GrayImage::from_raw(v.pixels_rect.width, v.pixels_rect.height, v.pixels.clone()).expect("sized")
    }

    /// The last collected frame of a linear gray view ([`PixelFormat::GrayLinear`]) decoded,
    /// on the scale of 8-bit gray (a white face lit fully is 255), rows top to bottom (the window
    /// alone, when it rendered one).
    pub fn linear_levels(&self, view: ViewId) -> Vec<f32> {
        let v = &self.outputs.views[view.0];
        assert_eq!(v.config.format, PixelFormat::GrayLinear, "linear_levels of a view that is not linear gray");
        v.pixels.chunks_exact(2).map(|b| half::f16::from_le_bytes([b[0], b[1]]).to_f32() * 255.0).collect()
    }

    /// The last collected frame of an RGBA view as an image (the window alone, when it
    /// rendered one).
    #[expect(clippy::expect_used, reason = "the pixels read back are width × height RGBA bytes")]
    pub fn rgba_image(&self, view: ViewId) -> image::RgbaImage {
        let v = &self.outputs.views[view.0];
        assert_eq!(v.config.format, PixelFormat::Rgba, "rgba_image of a gray view");
        image::RgbaImage::from_raw(v.pixels_rect.width, v.pixels_rect.height, v.pixels.clone()).expect("sized")
    }

    /// Renders and reads back in one call.
    pub fn render(&mut self, scene: &Scene, views: &[(ViewId, Isometry3<f64>)]) -> Result<(), RenderError> {
        let s = self.submit(scene, views);
        self.collect(s)
    }
}

/// The pipelines made for a view's (pixel format, samples).
fn made(
    list: &[((PixelFormat, u32), [wgpu::RenderPipeline; 4])],
    key: (PixelFormat, u32),
) -> &[wgpu::RenderPipeline; 4] {
    #[expect(clippy::expect_used, reason = "add_views makes the pipelines of every view it registers")]
    &list.iter().find(|(k, _)| *k == key).expect("made with the view").1
}
