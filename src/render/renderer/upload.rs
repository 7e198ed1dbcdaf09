//! The scene on the device: each frame's instances, the target cubes for the overlay, the
//! backdrop (rebuilt when it changes), and meshes and textures uploaded once and shared.

use std::collections::HashMap;
use std::sync::Arc;

use nalgebra::{Isometry3, Matrix4, Point3, Vector3};
use wgpu::util::DeviceExt;

use super::pipelines::{Instance, Pipelines};
use super::queue::Queue;
use super::targets::MeshDraw;
use crate::mesh::{Texture, TriMesh};
use crate::render::device::Gpu;
use crate::render::mesh::{self, MeshData, Vertex, WorldVertex};
use crate::render::overlay::{OverlayVertex, MAX_TARGETS, MAX_VERTICES_PER_TARGET};
use crate::render::scene::{Material, Scene, SceneObject, Shape};

/// Meshes kept on the device before those no scene holds any longer are let go.
pub(super) const MESH_STORE: usize = 512;

/// Device copies of shared data (meshes, textures), each made once and kept while anyone
/// else still holds the data: past `MESH_STORE` entries, those no one else holds are let go.
pub(super) struct DeviceStore<T, G> {
    /// (the data's id, the data, its device copy).
    pub(super) entries: Vec<(u64, Arc<T>, G)>,
    /// Where each lies in `entries`, by the data's id.
    pub(super) index: HashMap<u64, usize>,
}

impl<T, G> Default for DeviceStore<T, G> {
    fn default() -> Self {
        DeviceStore { entries: Vec::new(), index: HashMap::new() }
    }
}

impl<T, G> DeviceStore<T, G> {
    /// The entry of `data` (whose id is `id`), made by `make` the first time.
    pub(super) fn entry(&mut self, data: &Arc<T>, id: u64, make: impl FnOnce() -> G) -> usize {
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
    pub(super) fn get(&self, entry: usize) -> (&Arc<T>, &G) {
        let (_, data, copy) = &self.entries[entry];
        (data, copy)
    }
}

pub(super) struct GpuMesh {
    pub(super) vertices: wgpu::Buffer,
    pub(super) indices: wgpu::Buffer,
    pub(super) count: u32,
}

/// The scene as uploaded for the current frame, and the device copies it reuses.
pub(super) struct Uploaded {
    /// Textures uploaded so far, and their bind groups.
    pub(super) textures: DeviceStore<Texture, wgpu::BindGroup>,
    /// The checker objects the backdrop mesh was built from, the mesh's buffer, its capacity
    /// and vertex count: rebuilt only when those objects change (the table never does).
    pub(super) backdrop_objects: Vec<SceneObject>,
    /// The table texture the backdrop was built for.
    pub(super) backdrop_texture: crate::render::scene::TableTexture,
    pub(super) backdrop: wgpu::Buffer,
    pub(super) backdrop_capacity: usize,
    pub(super) backdrop_count: u32,
    pub(super) cover_scratch: Vec<WorldVertex>,
    /// Corners of every non-backdrop object's bounding box (world), for `mesh::clear_of_box`.
    pub(super) bounds: Vec<Point3<f64>>,
    /// Scratch for the overlay's vertices, kept to allocate nothing per frame.
    pub(super) overlay_vertices: Vec<OverlayVertex>,
    pub(super) rim_scratch: Vec<OverlayVertex>,
    /// Target cubes of the current scene: (world_from_cube, edge length).
    pub(super) targets: Vec<(Isometry3<f64>, f64, Option<crate::vision::tags::Tag>)>,
    pub(super) meshes: [GpuMesh; 3],
    /// Triangle meshes uploaded so far.
    pub(super) meshes_on_device: DeviceStore<TriMesh, GpuMesh>,
    /// This frame's mesh draws: (entry of `meshes_on_device`, entry of `textures` if textured,
    /// its instances), and the first instance's place in the buffer (`bounds` holds 8 corners
    /// per instance from there).
    pub(super) mesh_draws: Vec<MeshDraw>,
    pub(super) frame_base: u32,
    /// Scratch for sorting the frame's meshes: (mesh entry, texture entry, object index).
    pub(super) mesh_scratch: Vec<(usize, Option<usize>, usize)>,
    pub(super) instances: wgpu::Buffer,
    pub(super) instance_capacity: usize,
    pub(super) instance_data: Vec<Instance>,
    /// Per mesh kind, the range of instances in `instance_data`; the fourth holds the target
    /// cubes, drawn as boxes only where the analytic overlay cannot draw them (near plane).
    pub(super) ranges: [std::ops::Range<u32>; 4],
}

pub(super) fn upload_mesh(device: &wgpu::Device, m: &MeshData, name: &str) -> GpuMesh {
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

pub(super) fn shape_kind(s: &Shape) -> usize {
    match s {
        Shape::Box { .. } => 0,
        Shape::Cylinder { .. } => 1,
        Shape::Sphere { .. } => 2,
        Shape::Mesh { .. } => usize::MAX,
    }
}

impl Uploaded {
    pub(super) fn new(device: &wgpu::Device) -> Uploaded {
        let upload = |m: MeshData, name: &str| upload_mesh(device, &m, name);
        let meshes = [
            upload(mesh::unit_box(), "box"),
            upload(mesh::unit_cylinder(32), "cylinder"),
            upload(mesh::unit_sphere(12, 24), "sphere"),
        ];
        let instance_capacity = 64;
        let instances = instance_buffer(device, instance_capacity);
        let backdrop = backdrop_buffer(device, 1024);
        Uploaded {
            textures: DeviceStore::default(),
            backdrop_objects: Vec::new(),
            backdrop_texture: crate::render::scene::TableTexture::Checker,
            backdrop,
            backdrop_capacity: 1024,
            backdrop_count: 0,
            cover_scratch: Vec::new(),
            bounds: Vec::new(),
            overlay_vertices: Vec::with_capacity(MAX_TARGETS * MAX_VERTICES_PER_TARGET),
            rim_scratch: Vec::with_capacity(MAX_VERTICES_PER_TARGET),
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
        }
    }
}

pub(super) fn instance_buffer(device: &wgpu::Device, capacity: usize) -> wgpu::Buffer {
    device.create_buffer(&wgpu::BufferDescriptor {
        label: Some("instances"),
        size: (capacity * std::mem::size_of::<Instance>()) as u64,
        usage: wgpu::BufferUsages::VERTEX | wgpu::BufferUsages::COPY_DST,
        mapped_at_creation: false,
    })
}

pub(super) fn backdrop_buffer(device: &wgpu::Device, capacity: usize) -> wgpu::Buffer {
    device.create_buffer(&wgpu::BufferDescriptor {
        label: Some("backdrop vertices"),
        size: (capacity * std::mem::size_of::<WorldVertex>()) as u64,
        usage: wgpu::BufferUsages::VERTEX | wgpu::BufferUsages::COPY_DST,
        mapped_at_creation: false,
    })
}

impl Uploaded {
    /// Uploads this frame's scene: its instances (after a batch's earlier frames'), the target
    /// cubes for the overlay, the backdrop when it changed, meshes and textures the first time.
    pub(super) fn upload_scene(&mut self, gpu: &Gpu, pipes: &Pipelines, queue: &mut Queue, scene: &Scene) {
        self.instance_data.clear();
        self.targets.clear();
        self.bounds.clear();
        let is_box = |o: &SceneObject| matches!(o.shape, Shape::Box { .. });
        let is_target =
            |o: &SceneObject| matches!(o.material, Material::TargetCube | Material::TaggedCube(_)) && is_box(o);
        let is_backdrop = |o: &SceneObject| o.material == Material::Checker && is_box(o);
        // The backdrop (checker boxes: the table), rebuilt when it changes.
        if !scene.objects.iter().filter(|o| is_backdrop(o)).eq(self.backdrop_objects.iter())
            || scene.table_texture != self.backdrop_texture
        {
            self.backdrop_objects = scene.objects.iter().filter(|o| is_backdrop(o)).cloned().collect();
            self.backdrop_texture = scene.table_texture;
            let mut vertices = Vec::new();
            for o in &self.backdrop_objects {
                let Shape::Box { size } = o.shape else { unreachable!("backdrop objects are boxes") };
                let albedo = [o.rgba[0], o.rgba[1], o.rgba[2]];
                vertices.extend(match scene.table_texture {
                    crate::render::scene::TableTexture::Checker => {
                        mesh::checker_box(&o.world_from_object, &size, albedo)
                    }
                    _ => mesh::plain_box(&o.world_from_object, &size, albedo),
                });
            }
            // A batch's earlier frames keep the buffer they were recorded with: the writes of a
            // batch all land before any of its frames renders.
            if vertices.len() > self.backdrop_capacity || queue.open.is_some() {
                self.backdrop_capacity = self.backdrop_capacity.max(vertices.len().next_power_of_two());
                self.backdrop = backdrop_buffer(&gpu.device, self.backdrop_capacity);
            }
            gpu.queue.write_buffer(&self.backdrop, 0, bytemuck::cast_slice(&vertices));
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
                    let tag = match o.material {
                        Material::TaggedCube(tag) => Some(tag),
                        _ => None,
                    };
                    self.targets.push((o.world_from_object, scale.x, tag));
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
                let entry = self.mesh_entry(&gpu.device, mesh);
                let texture =
                    texture.as_ref().filter(|_| !mesh.uvs().is_empty()).map(|t| self.texture_entry(gpu, pipes, t));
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
        if queue.instance_base + n > self.instance_capacity {
            self.instance_capacity = self.instance_capacity.max((2 * n).next_power_of_two());
            self.instances = instance_buffer(&gpu.device, self.instance_capacity);
            queue.instance_base = 0;
        }
        let base = queue.instance_base as u32;
        self.frame_base = base;
        for r in self.ranges.iter_mut().chain(self.mesh_draws.iter_mut().map(|(_, _, r)| r)) {
            *r = r.start + base..r.end + base;
        }
        let offset = (queue.instance_base * std::mem::size_of::<Instance>()) as u64;
        gpu.queue.write_buffer(&self.instances, offset, bytemuck::cast_slice(&self.instance_data));
        if queue.on {
            queue.instance_base += n;
        }
    }

    /// One object's instance (its model matrix scaled by `scale`), and the corners of its
    /// bounding box `(lower, upper)` in its scaled frame for `mesh::clear_of_box`.
    pub(super) fn push_instance(
        &mut self,
        o: &SceneObject,
        scale: Vector3<f64>,
        (lo, hi): (Vector3<f64>, Vector3<f64>),
    ) {
        for i in 0..8 {
            let c = |bit: usize, a: usize| if i & bit == 0 { lo[a] } else { hi[a] };
            self.bounds.push(o.world_from_object * Point3::new(c(1, 0), c(2, 1), c(4, 2)));
        }
        let model = o.world_from_object.to_homogeneous() * Matrix4::new_nonuniform_scaling(&scale);
        let (material, color) = match o.material {
            Material::Plain => (0.0, o.rgba),
            Material::TargetCube => (1.0, o.rgba),
            Material::Checker => (2.0, o.rgba),
            // (Its tag is the view's: `ViewUniform::tag`.)
            Material::TaggedCube(_) => (3.0, o.rgba),
        };
        self.instance_data.push(Instance {
            model: to_cols(&model),
            scale_material: [scale.x as f32, scale.y as f32, scale.z as f32, material],
            color,
        });
    }

    /// Where `mesh` lies in `meshes_on_device`, uploading it the first time.
    pub(super) fn mesh_entry(&mut self, device: &wgpu::Device, mesh: &Arc<TriMesh>) -> usize {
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
    pub(super) fn texture_entry(&mut self, gpu: &Gpu, pipes: &Pipelines, texture: &Arc<Texture>) -> usize {
        let (device, queue) = (&gpu.device, &gpu.queue);
        let (layout, sampler) = (&pipes.texture_layout, &pipes.sampler);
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
            super::pipelines::texture_bind_group(device, layout, &view, sampler, "mesh texture")
        })
    }
}

impl Uploaded {
    /// This frame's mesh draws that can show through `clip` (a view's clip-from-world) into
    /// `out`: meshes wholly outside the view's frustum (all eight corners of the bounding box
    /// beyond one of its planes) draw nothing, and left out they cost no vertex work.
    pub(super) fn visible_meshes(&self, clip: &Matrix4<f64>, out: &mut Vec<MeshDraw>) {
        out.clear();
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
                match out.last_mut() {
                    Some((e, t, range)) if (*e, *t) == (*entry, *texture) && range.end == k => range.end = k + 1,
                    _ => out.push((*entry, *texture, k..k + 1)),
                }
            }
        }
    }
}

pub(super) fn to_cols(m: &Matrix4<f64>) -> [[f32; 4]; 4] {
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
