//! Depth by ray casting the scene's exact shapes (boxes, cylinders, spheres, and meshes
//! through their bounding volume hierarchy), on the CPU: the ground-truth depth image of a
//! camera and whether a point is hidden from it. Exact where the rasterizer approximates (its
//! cylinders are tessellated), and independent of the GPU.

use nalgebra::{Isometry3, Point2, Point3, Vector3};

use super::scene::{Scene, Shape};
use crate::camera::Intrinsics;

/// A scene prepared for ray casting: each object's inverse pose and bounding sphere.
pub struct RayScene {
    objects: Vec<(Isometry3<f64>, Shape, Point3<f64>, f64)>,
}

impl RayScene {
    pub fn new(scene: &Scene) -> Self {
        let objects = scene
            .objects
            .iter()
            .map(|o| {
                let (centre, radius) = match &o.shape {
                    Shape::Box { size } => (Point3::origin(), 0.5 * size.norm()),
                    Shape::Cylinder { radius, length } => {
                        (Point3::origin(), (radius * radius + 0.25 * length * length).sqrt())
                    }
                    Shape::Sphere { radius } => (Point3::origin(), *radius),
                    Shape::Mesh { mesh, scale, .. } => {
                        let (lo, hi) = mesh.bounds();
                        let centre = Point3::from(nalgebra::center(&lo, &hi).coords.component_mul(scale));
                        (centre, 0.5 * (hi - lo).component_mul(scale).norm())
                    }
                };
                (o.world_from_object.inverse(), o.shape.clone(), o.world_from_object * centre, radius)
            })
            .collect();
        RayScene { objects }
    }

    /// The smallest t > 0 at which `origin + t·dir` meets a surface (world frame), if any.
    pub fn first_hit(&self, origin: &Point3<f64>, dir: &Vector3<f64>) -> Option<f64> {
        self.first_hit_among(origin, dir, 0..self.objects.len())
    }

    /// [`RayScene::first_hit`] over the objects `among` (indices).
    fn first_hit_among(
        &self,
        origin: &Point3<f64>,
        dir: &Vector3<f64>,
        among: impl Iterator<Item = usize>,
    ) -> Option<f64> {
        let dd = dir.norm_squared();
        let mut best = f64::INFINITY;
        for (object_from_world, shape, centre, radius) in among.map(|k| &self.objects[k]) {
            // Bounding sphere first: most rays miss most objects.
            let oc = centre - origin;
            let along = oc.dot(dir) / dd;
            let closest = oc - dir * along;
            if closest.norm_squared() > radius * radius || (along < 0.0 && oc.norm_squared() > radius * radius) {
                continue;
            }
            let o = object_from_world * origin;
            let d = object_from_world * dir;
            if let Some(t) = hit(shape, &o, &d) {
                best = best.min(t);
            }
        }
        best.is_finite().then_some(best)
    }

    /// The depth image of `camera` at `world_from_camera` (optical frame): the Z of the first
    /// surface through each pixel's centre, metres, row-major; 0 where the ray meets nothing
    /// (or the lens model cannot be inverted).
    pub fn depth_image(&self, camera: &Intrinsics, world_from_camera: &Isometry3<f64>) -> Vec<f32> {
        let origin = Point3::from(world_from_camera.translation.vector);
        let width = camera.width as usize;
        let mut out = vec![0f32; width * camera.height as usize];
        // Each object's bounding sphere as a disc of normalized image coordinates (x/z, y/z): a
        // ray outside the disc cannot meet the object. An object the camera is inside of, or
        // that reaches behind the camera, is tried by every ray.
        let camera_from_world = world_from_camera.inverse();
        // (An object wholly behind the camera, which no forward ray meets, gets an empty disc.)
        let discs: Vec<Option<(f64, f64, f64)>> = self
            .objects
            .iter()
            .map(|(_, _, centre, radius)| {
                let c = camera_from_world * centre;
                let d = c.coords.norm();
                if c.z < -radius * 1.01 {
                    return Some((0.0, 0.0, -1.0));
                }
                if c.z <= *radius * 1.01 || d <= *radius * 1.01 {
                    return None;
                }
                // The sphere's silhouette cone has half-angle asin(r/d) around the centre's ray;
                // bound it in normalized coordinates by the disc through the cone's widest reach.
                let half = (radius / d).asin();
                let axis = (c.x.hypot(c.y) / c.z).atan();
                if axis + half >= std::f64::consts::FRAC_PI_2 - 1e-3 {
                    // The silhouette reaches the image plane's horizon: no bounded disc.
                    return None;
                }
                let far = (axis + half).tan();
                let rho = far - (axis - half).max(0.0).tan().min(far);
                let (cx, cy) = (c.x / c.z, c.y / c.z);
                Some((cx, cy, rho.max(far - cx.hypot(cy))))
            })
            .collect();
        let row = |j: usize, line: &mut [f32]| {
            let rays: Vec<Option<nalgebra::Vector2<f64>>> =
                (0..line.len()).map(|i| camera.normalized_from_pixel(Point2::new(i as f64, j as f64))).collect();
            let (lo, hi) =
                rays.iter().flatten().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), n| (a.min(n.y), b.max(n.y)));
            // The objects this row can meet.
            let near: Vec<usize> = (0..self.objects.len())
                .filter(|&k| match discs[k] {
                    None => true,
                    Some((_, cy, rho)) => rho >= 0.0 && cy + rho >= lo && cy - rho <= hi,
                })
                .collect();
            for (z, n) in line.iter_mut().zip(&rays) {
                let Some(n) = n else { continue };
                let among = near.iter().copied().filter(|&k| match discs[k] {
                    None => true,
                    Some((cx, cy, rho)) => (n.x - cx).powi(2) + (n.y - cy).powi(2) <= rho * rho,
                });
                // A ray of unit Z in the camera frame: its parameter t is the depth.
                let dir = world_from_camera.rotation * Vector3::new(n.x, n.y, 1.0);
                if let Some(t) = self.first_hit_among(&origin, &dir, among) {
                    *z = t as f32;
                }
            }
        };
        // Rows in bands, one per core: each pixel is computed alone, so the image is the same
        // however it is split.
        let threads = std::thread::available_parallelism().map_or(1, |n| n.get()).min(8);
        let band = (camera.height as usize).div_ceil(threads).max(1);
        std::thread::scope(|scope| {
            for (b, chunk) in out.chunks_mut(band * width).enumerate() {
                let row = &row;
                scope.spawn(move || {
                    for (r, line) in chunk.chunks_mut(width).enumerate() {
                        row(b * band + r, line);
                    }
                });
            }
        });
        out
    }

    /// Whether `point` (world) is hidden from a camera at `eye` (world) by any surface in front
    /// of it (its own object included: a corner seen from behind its cube is hidden).
    pub fn hidden(&self, eye: &Point3<f64>, point: &Point3<f64>) -> bool {
        let dir = point - eye;
        match self.first_hit(eye, &dir) {
            // t = 1 at the point; a surface through the point itself does not hide it.
            Some(t) => t < 1.0 - 1e-6,
            None => false,
        }
    }
}

/// Ray–shape intersection in the object frame (shapes centred, cylinders along z).
fn hit(shape: &Shape, o: &Point3<f64>, d: &Vector3<f64>) -> Option<f64> {
    match *shape {
        Shape::Box { size } => {
            let h = size * 0.5;
            let (mut t0, mut t1) = (f64::NEG_INFINITY, f64::INFINITY);
            for a in 0..3 {
                if d[a].abs() < 1e-15 {
                    if o[a].abs() > h[a] {
                        return None;
                    }
                    continue;
                }
                let (ta, tb) = ((-h[a] - o[a]) / d[a], (h[a] - o[a]) / d[a]);
                t0 = t0.max(ta.min(tb));
                t1 = t1.min(ta.max(tb));
            }
            entry(t0, t1)
        }
        Shape::Mesh { ref mesh, scale, .. } => {
            // Scaling the ray with the mesh keeps its parameter t.
            mesh.ray_hit(&Point3::from(o.coords.component_div(&scale)), &d.component_div(&scale))
        }
        Shape::Sphere { radius } => {
            let ov = o.coords;
            let (a, b, c) = (d.norm_squared(), ov.dot(d), ov.norm_squared() - radius * radius);
            let disc = b * b - a * c;
            (disc >= 0.0).then(|| ((-b - disc.sqrt()) / a, (-b + disc.sqrt()) / a)).and_then(|(t0, t1)| entry(t0, t1))
        }
        Shape::Cylinder { radius, length } => {
            let h = 0.5 * length;
            // The infinite cylinder's span, then the slab |z| ≤ h.
            let (a, b, c) = (d.x * d.x + d.y * d.y, o.x * d.x + o.y * d.y, o.x * o.x + o.y * o.y - radius * radius);
            let (mut t0, mut t1) = if a < 1e-15 {
                if c > 0.0 {
                    return None;
                }
                (f64::NEG_INFINITY, f64::INFINITY)
            } else {
                let disc = b * b - a * c;
                if disc < 0.0 {
                    return None;
                }
                ((-b - disc.sqrt()) / a, (-b + disc.sqrt()) / a)
            };
            if d.z.abs() < 1e-15 {
                if o.z.abs() > h {
                    return None;
                }
            } else {
                let (ta, tb) = ((-h - o.z) / d.z, (h - o.z) / d.z);
                t0 = t0.max(ta.min(tb));
                t1 = t1.min(ta.max(tb));
            }
            entry(t0, t1)
        }
    }
}

/// The first t > 0 of the span [t0, t1], if the span is not empty.
fn entry(t0: f64, t1: f64) -> Option<f64> {
    if t0 > t1 || t1 <= 0.0 {
        None
    } else if t0 > 0.0 {
        Some(t0)
    } else {
        Some(t1)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::render::{Material, SceneObject};

    fn scene(shape: Shape, at: Vector3<f64>) -> RayScene {
        let mut s = Scene::default();
        s.objects.push(SceneObject {
            world_from_object: Isometry3::translation(at.x, at.y, at.z),
            shape,
            rgba: [1.0; 4],
            material: Material::Plain,
        });
        RayScene::new(&s)
    }

    #[test]
    fn rays_meet_each_shape_where_its_formula_says() {
        let o = Point3::origin();
        let z = Vector3::z();
        let b = scene(Shape::Box { size: Vector3::new(0.2, 0.2, 0.1) }, Vector3::new(0.0, 0.0, 1.0));
        assert!((b.first_hit(&o, &z).unwrap() - 0.95).abs() < 1e-12);
        let s = scene(Shape::Sphere { radius: 0.1 }, Vector3::new(0.0, 0.0, 1.0));
        assert!((s.first_hit(&o, &z).unwrap() - 0.9).abs() < 1e-12);
        // A ray off the axis at x = 0.06: the sphere's surface at z = 1 − √(0.01 − 0.0036).
        let off = Point3::new(0.06, 0.0, 0.0);
        assert!((s.first_hit(&off, &z).unwrap() - (1.0 - (0.01f64 - 0.0036).sqrt())).abs() < 1e-12);
        // Along its axis a cylinder is met at its cap; across it, at its side.
        let c = scene(Shape::Cylinder { radius: 0.05, length: 0.4 }, Vector3::new(0.0, 0.0, 1.0));
        assert!((c.first_hit(&o, &z).unwrap() - 0.8).abs() < 1e-12);
        let side = Point3::new(-1.0, 0.0, 1.0);
        assert!((c.first_hit(&side, &Vector3::x()).unwrap() - 0.95).abs() < 1e-12);
        assert!(c.first_hit(&Point3::new(0.2, 0.0, 0.0), &z).is_none());
        // From inside, the exit; behind the origin, nothing.
        assert!((b.first_hit(&Point3::new(0.0, 0.0, 1.0), &z).unwrap() - 0.05).abs() < 1e-12);
        assert!(b.first_hit(&o, &-z).is_none());
    }

    #[test]
    fn culling_changes_no_pixel() {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        let mut s = Scene::default();
        for k in 0..40 {
            let at =
                Vector3::new(rng.random_range(-0.6..0.6), rng.random_range(-0.5..0.5), rng.random_range(-0.3..1.5));
            let rot = nalgebra::UnitQuaternion::from_euler_angles(rng.random(), rng.random(), rng.random());
            let size = rng.random_range(0.02..0.3);
            let shape = match k % 3 {
                0 => Shape::Box { size: Vector3::new(size, 0.5 * size, 1.5 * size) },
                1 => Shape::Sphere { radius: 0.5 * size },
                _ => Shape::Cylinder { radius: 0.3 * size, length: 2.0 * size },
            };
            s.objects.push(SceneObject {
                world_from_object: Isometry3::from_parts(at.into(), rot),
                shape,
                rgba: [1.0; 4],
                material: Material::Plain,
            });
        }
        let rays = RayScene::new(&s);
        let mut cam =
            Intrinsics { width: 80, height: 60, fx: 40.0, fy: 40.0, cx: 39.5, cy: 29.5, ..Default::default() };
        cam.distortion.k1 = -0.05;
        let pose = Isometry3::identity();
        let depth = rays.depth_image(&cam, &pose);
        let mut hits = 0;
        for j in 0..cam.height {
            for i in 0..cam.width {
                let n = cam.normalized_from_pixel(Point2::new(i as f64, j as f64)).unwrap();
                let want = rays.first_hit(&Point3::origin(), &Vector3::new(n.x, n.y, 1.0)).map_or(0.0, |t| t as f32);
                assert_eq!(depth[(j * cam.width + i) as usize], want, "pixel ({i}, {j})");
                hits += (want > 0.0) as usize;
            }
        }
        assert!(hits > 1000, "{hits} pixels see something");
    }

    #[test]
    fn a_depth_image_of_a_plane_is_its_distance_and_a_point_behind_a_box_is_hidden() {
        let wall = scene(Shape::Box { size: Vector3::new(10.0, 10.0, 0.01) }, Vector3::new(0.0, 0.0, 2.005));
        let cam = Intrinsics { width: 32, height: 24, fx: 30.0, fy: 30.0, cx: 15.5, cy: 11.5, ..Default::default() };
        let depth = wall.depth_image(&cam, &Isometry3::identity());
        assert!(depth.iter().all(|&z| (z - 2.0).abs() < 1e-6), "Z, not the range along the ray");
        let eye = Point3::origin();
        assert!(wall.hidden(&eye, &Point3::new(0.1, 0.0, 3.0)));
        assert!(!wall.hidden(&eye, &Point3::new(0.1, 0.0, 1.5)));
        assert!(!wall.hidden(&eye, &Point3::new(0.1, 0.0, 2.0)), "a point on the surface is seen");
    }
}
