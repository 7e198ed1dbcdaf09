//! CPU side of the analytic-coverage target (shaders/target.wgsl): the cube's visible faces and
//! the mark, projected into a view's framebuffer.

use nalgebra::{Isometry3, Point3, Vector2, Vector3};

use super::scene::{Scene, TARGET_ALBEDO, TARGET_MARK_ALBEDO, TARGET_MARK_CENTRE, TARGET_MARK_HALF};
use crate::camera::Intrinsics;
use crate::vision::tags::{Tag, TAG_CELLS};

pub const MAX_TARGETS: usize = 4;

#[repr(C)]
#[derive(Clone, Copy, Debug, Default, bytemuck::Pod, bytemuck::Zeroable)]
pub struct TargetGpu {
    pub pts: [[f32; 4]; 8],
    pub colors: [[f32; 4]; 4],
    pub depth: [f32; 4],
    pub planes: [[f32; 4]; 3],
    pub lines: [[f32; 4]; 16],
    /// A tag on the top face (zeros without): see shaders/target.wgsl.
    pub tag: TagGpu,
}

/// A tag on polygon 0 (the top face), for shaders/target.wgsl's `tag_color`.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, bytemuck::Pod, bytemuck::Zeroable)]
pub struct TagGpu {
    /// Rows of the homography from the view's framebuffer (x, y, 1) to the tag's cell
    /// coordinates (u, v, 1) (`vision::tags`), up to scale.
    pub homography: [[f32; 4]; 3],
    /// The code's bits 0–31 and 32–35 (a tagged target draws with its own pipelines).
    pub bits: [u32; 4],
    /// The black ink's colour (rgb), as the face is lit.
    pub ink: [f32; 4],
}

#[repr(C)]
#[derive(Clone, Copy, Debug, Default, bytemuck::Pod, bytemuck::Zeroable)]
pub struct OverlayGpu {
    pub target: TargetGpu,
    pub size: [f32; 4],
    pub intrinsics: [f32; 4],
    pub clip: [f32; 4],
    pub origin: [f32; 4],
}

/// One vertex of the overlay's geometry: a clip-space position (w = 1) and the target and
/// polygon it belongs to (the polygon picks the flat colour of an interior vertex).
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, bytemuck::Pod, bytemuck::Zeroable)]
pub struct OverlayVertex {
    pub position: [f32; 4],
    pub ids: [u32; 4],
}

/// Vertices one target can need: per polygon six for its interior and 36 for its rim (four
/// edge quads and four corner triangles).
pub const MAX_VERTICES_PER_TARGET: usize = 4 * (6 + 36);

/// A projected polygon: framebuffer corners (positive shoelace area) and the plane it lies on in
/// the optical frame (n·X = w).
#[derive(Clone, Copy, Debug)]
struct Polygon {
    pts: [Vector2<f64>; 4],
    plane: [f64; 4],
}

/// One target cube projected into a view: the uniform block the coverage shader reads, and the
/// polygons (three faces at most, then the mark) its geometry is built from.
#[derive(Clone, Copy, Debug)]
pub struct ProjectedTarget {
    pub gpu: TargetGpu,
    polygons: [Option<Polygon>; 4],
}

/// Pixels whose centre lies at least this far inside every edge of a polygon are wholly covered
/// by it: the box filter of a unit pixel reaches at most ½(|nx| + |ny|) ≤ 1/√2 across an edge.
const WHOLLY_INSIDE: f64 = 0.75;
/// The rim drawn with the coverage shader: from this far outside each edge to this far inside
/// it, beyond the reach of any partly covered pixel (1/√2) by more than the rasterizer's
/// sub-pixel precision. Its inner outline is the interior's own (`WHOLLY_INSIDE`), so the two
/// meet edge to edge; where they would overlap both draw wholly covered pixels alike.
const RIM_OUTSIDE: f64 = 0.75;
const RIM_INSIDE: f64 = 0.75;
/// The rim's outer corners are cut this far from the polygon's corners (across the corner's
/// bisector): a pixel that touches the polygon has its centre within 1/√2 of it, and the
/// product of half-planes, exact along edges, would otherwise spread false coverage along the
/// mitre of an acute corner (a face seen nearly edge-on).
const RIM_CORNER: f64 = 0.75;

/// The rim's outer outline: the polygon's edges moved `RIM_OUTSIDE` outward, their acute
/// meetings cut at `RIM_CORNER` from the corner: per corner k the point on edge k − 1's line and
/// the point on edge k's line (the same point where the mitre is short enough).
fn rim_outline(pts: &[Vector2<f64>; 4], mitre: &[Vector2<f64>; 4]) -> [[Vector2<f64>; 2]; 4] {
    let unit = |k: usize| (pts[(k + 1) % 4] - pts[k]).normalize();
    let inward = |e: Vector2<f64>| Vector2::new(-e.y, e.x);
    let mut out = [[Vector2::zeros(); 2]; 4];
    for k in 0..4 {
        let (before, after) = (unit((k + 3) % 4), unit(k));
        let bisector = -(inward(before) + inward(after));
        let far = (mitre[k] - pts[k]).norm();
        if bisector.norm() < 1e-9 || far <= 1.05 * RIM_CORNER {
            out[k] = [mitre[k]; 2];
            continue;
        }
        let u = bisector.normalize();
        // Points P − m·n + s·e on each moved edge line with (x − P)·u = RIM_CORNER.
        let on = |e: Vector2<f64>| {
            let n = inward(e);
            let s = (RIM_CORNER + RIM_OUTSIDE * n.dot(&u)) / e.dot(&u);
            pts[k] - RIM_OUTSIDE * n + s * e
        };
        out[k] = [on(before), on(after)];
    }
    out
}

/// The polygon with each edge moved `offset` pixels inward (negative: outward), corners where
/// neighbouring moved edges meet. None when it degenerates: nearly parallel neighbouring edges,
/// or an edge that turns over (a polygon thinner than twice the offset).
fn offset_polygon(pts: &[Vector2<f64>; 4], offset: f64) -> Option<[Vector2<f64>; 4]> {
    let mut lines = [(Vector2::zeros(), 0.0); 4];
    for k in 0..4 {
        let d = pts[(k + 1) % 4] - pts[k];
        let len = d.norm();
        if !(len > 1e-9) {
            return None;
        }
        let n = Vector2::new(-d.y, d.x) / len;
        // Inside distance n·x + c; the moved edge is n·x + c = offset.
        lines[k] = (n, -n.dot(&pts[k]) - offset);
    }
    let mut out = [Vector2::zeros(); 4];
    for k in 0..4 {
        let (a, ca) = lines[(k + 3) % 4];
        let (b, cb) = lines[k];
        let det = a.x * b.y - a.y * b.x;
        if det.abs() < 1e-6 {
            return None;
        }
        out[k] = Vector2::new((-ca * b.y + cb * a.y) / det, (-cb * a.x + ca * b.x) / det);
    }
    for k in 0..4 {
        let (d0, d1) = (pts[(k + 1) % 4] - pts[k], out[(k + 1) % 4] - out[k]);
        if d0.dot(&d1) <= 0.0 {
            return None;
        }
    }
    Some(out)
}

impl ProjectedTarget {
    /// Appends this target's geometry: `interior`, the triangles of wholly covered pixels, one
    /// flat colour per polygon (the mark after its face, so that it is drawn over it); `rim`, the
    /// triangles covering every pixel that any edge crosses, for the coverage shader. Together
    /// they cover each pixel the target touches, so the image equals one rectangle drawn with the
    /// coverage shader, at a fraction of its cost.
    pub fn push_geometry(
        &self,
        index: u32,
        cam: &Intrinsics,
        near: f64,
        far: f64,
        interior: &mut Vec<OverlayVertex>,
        rim: &mut Vec<OverlayVertex>,
    ) {
        let (w, h) = (cam.width as f64, cam.height as f64);
        let vertex = |x: &Vector2<f64>, z: f64, polygon: u32| OverlayVertex {
            position: [(2.0 * x.x / w - 1.0) as f32, (1.0 - 2.0 * x.y / h) as f32, z as f32, 1.0],
            ids: [index, polygon, 0, 0],
        };
        // Depth of a framebuffer point on a plane, with the projection of clip_from_camera
        // (affine in the framebuffer for a plane, so interpolating it is exact).
        let depth = |x: &Vector2<f64>, plane: &[f64; 4]| {
            let ray = Vector3::new((x.x - 0.5 - cam.cx) / cam.fx, (x.y - 0.5 - cam.cy) / cam.fy, 1.0);
            let z = plane[3] / Vector3::new(plane[0], plane[1], plane[2]).dot(&ray);
            (far / (far - near) - far * near / ((far - near) * z)).clamp(0.0, 1.0)
        };
        // The rim's depth is the coverage shader's own (frag_depth); the vertices carry the
        // nearest vertex's, as the rectangle did.
        let rim_depth = self.gpu.depth[0] as f64;
        let quad = |out: &mut Vec<OverlayVertex>, q: [Vector2<f64>; 4], z: [f64; 4], polygon: u32| {
            for i in [0, 1, 2, 0, 2, 3] {
                out.push(vertex(&q[i], z[i], polygon));
            }
        };
        for (slot, polygon) in self.polygons.iter().enumerate() {
            let Some(p) = polygon else { continue };
            let inner = offset_polygon(&p.pts, RIM_INSIDE);
            let outer = offset_polygon(&p.pts, -RIM_OUTSIDE);
            match (inner, outer, offset_polygon(&p.pts, WHOLLY_INSIDE)) {
                (Some(inner), Some(mitre), Some(wholly)) => {
                    quad(interior, wholly, wholly.map(|x| depth(&x, &p.plane)), slot as u32);
                    let outer = rim_outline(&p.pts, &mitre);
                    for k in 0..4 {
                        let j = (k + 1) % 4;
                        quad(rim, [outer[k][1], outer[j][0], inner[j], inner[k]], [rim_depth; 4], 0);
                        for x in [outer[k][0], outer[k][1], inner[k]] {
                            rim.push(vertex(&x, rim_depth, 0));
                        }
                    }
                }
                (_, Some(mitre), _) => {
                    // Too thin for an interior: the whole outline, a fan about its centre.
                    let outer = rim_outline(&p.pts, &mitre);
                    let centre = p.pts.iter().sum::<Vector2<f64>>() / 4.0;
                    let ring: Vec<Vector2<f64>> = outer.iter().flatten().copied().collect();
                    for i in 0..8 {
                        for x in [centre, ring[i], ring[(i + 1) % 8]] {
                            rim.push(vertex(&x, rim_depth, 0));
                        }
                    }
                }
                _ => {
                    // A degenerate outline: its bounding box, two pixels wider all round.
                    let (lo, hi) =
                        p.pts.iter().fold((Vector2::repeat(f64::MAX), Vector2::repeat(f64::MIN)), |(lo, hi), x| {
                            (lo.inf(x), hi.sup(x))
                        });
                    let (lo, hi) = (lo - Vector2::repeat(2.0), hi + Vector2::repeat(2.0));
                    let q = [lo, Vector2::new(hi.x, lo.y), hi, Vector2::new(lo.x, hi.y)];
                    quad(rim, q, [rim_depth; 4], 0);
                }
            }
        }
    }
}

/// Face k of the unit cube, in the order of `TARGET_ALBEDO` (+z, −z, +x, −x, +y, −y):
/// (outward normal, four corners counter-clockwise about the normal).
fn unit_face(k: usize) -> (Vector3<f64>, [Vector3<f64>; 4]) {
    let axis = [2, 2, 0, 0, 1, 1][k];
    let sign = if k.is_multiple_of(2) { 1.0 } else { -1.0 };
    let mut n = Vector3::zeros();
    n[axis] = sign;
    let (u, v) = ((axis + 1) % 3, (axis + 2) % 3);
    let mut corners = [Vector3::zeros(); 4];
    for (i, (a, b)) in [(-0.5, -0.5), (0.5, -0.5), (0.5, 0.5), (-0.5, 0.5)].into_iter().enumerate() {
        let mut c = n * 0.5;
        c[u] = a;
        c[v] = b * sign;
        corners[i] = c;
    }
    (n, corners)
}

/// Framebuffer position (y down, pixel centres at +0.5) of a point in the optical frame.
fn framebuffer(cam: &Intrinsics, p: &Point3<f64>) -> Vector2<f64> {
    Vector2::new(cam.fx * p.x / p.z + cam.cx + 0.5, cam.fy * p.y / p.z + cam.cy + 0.5)
}

fn ccw(mut poly: [Vector2<f64>; 4]) -> [Vector2<f64>; 4] {
    let area: f64 = (0..4).map(|i| poly[i].x * poly[(i + 1) % 4].y - poly[(i + 1) % 4].x * poly[i].y).sum();
    if area < 0.0 {
        poly.reverse();
    }
    poly
}

/// Projects one target cube, with a tag on its top face instead of the mark when `tag` is
/// given. None when any vertex lies within 1.5× the near plane or behind it (the renderer then
/// draws the cube as ordinary geometry).
#[expect(clippy::too_many_arguments, reason = "the view's camera and clip planes, the cube and its scene")]
pub fn project_target(
    cam: &Intrinsics,
    camera_from_world: &Isometry3<f64>,
    world_from_cube: &Isometry3<f64>,
    size: f64,
    tag: Option<&Tag>,
    scene: &Scene,
    near: f64,
    far: f64,
) -> Option<ProjectedTarget> {
    let camera_from_cube = camera_from_world * world_from_cube;
    let light = scene.light_toward.normalize();
    let mut out = TargetGpu::default();
    let mut polygons = [None; 4];
    let mut zmin = f64::MAX;
    for sx in [-0.5, 0.5] {
        for sy in [-0.5, 0.5] {
            for sz in [-0.5, 0.5] {
                let p = camera_from_cube * Point3::new(sx * size, sy * size, sz * size);
                if p.z < 1.5 * near {
                    return None;
                }
                zmin = zmin.min(p.z);
            }
        }
    }
    // Visible faces, the top (+z, k = 0) first: it must sit in slot 0, with the mark in slot 3.
    let mut slot = 0;
    for k in 0..6 {
        let (n, corners) = unit_face(k);
        let n_cam = camera_from_cube.rotation * n;
        let centre = camera_from_cube * Point3::from(n * 0.5 * size);
        if n_cam.dot(&centre.coords) >= 0.0 {
            continue; // faces away from the camera
        }
        if slot > 2 {
            break; // a convex cube shows at most three faces
        }
        let poly = ccw(corners.map(|c| framebuffer(cam, &(camera_from_cube * Point3::from(c * size)))));
        let albedo = TARGET_ALBEDO[k];
        // (With the scene's own lights the shader lights each polygon per pixel: albedos here.)
        let shade = if k == 0 || !scene.lights.is_empty() {
            1.0
        } else {
            let n_world = world_from_cube.rotation * n;
            scene.ambient + (1.0 - scene.ambient) * n_world.dot(&light).max(0.0)
        };
        write_poly(&mut out, slot, &poly, [albedo[0] * shade, albedo[1] * shade, albedo[2] * shade]);
        let plane = [n_cam.x, n_cam.y, n_cam.z, n_cam.dot(&centre.coords)];
        out.planes[slot] = plane.map(|v| v as f32);
        polygons[slot] = Some(Polygon { pts: poly, plane });
        slot += 1;
        if let (0, Some(tag)) = (k, tag) {
            out.tag = tag_gpu(cam, &camera_from_cube, size, tag);
        } else if k == 0 {
            let (c, h) = (TARGET_MARK_CENTRE, TARGET_MARK_HALF);
            let mark = [(c - h, c - h), (c + h, c - h), (c + h, c + h), (c - h, c + h)]
                .map(|(a, b)| framebuffer(cam, &(camera_from_cube * Point3::new(a * size, b * size, 0.5 * size))));
            let mark = ccw(mark);
            write_poly(&mut out, 3, &mark, TARGET_MARK_ALBEDO);
            polygons[3] = Some(Polygon { pts: mark, plane });
        }
    }
    // Depth of the nearest vertex with the projection of Intrinsics::clip_from_camera.
    let depth = far / (far - near) - far * near / ((far - near) * zmin);
    out.depth = [depth as f32, 0.0, 0.0, 0.0];
    Some(ProjectedTarget { gpu: out, polygons })
}

/// The tag's homography from the framebuffer to its cells: the inverse of the map from cell
/// coordinates (u, v) through the cube's frame (`Tag::cell_coords`) and the pinhole.
fn tag_gpu(cam: &Intrinsics, camera_from_cube: &Isometry3<f64>, size: f64, tag: &Tag) -> TagGpu {
    let n = TAG_CELLS as f64;
    let step = size * tag.fraction / n;
    let r = camera_from_cube.rotation;
    let along_u = r * nalgebra::Vector3::new(0.0, step, 0.0);
    let along_v = r * nalgebra::Vector3::new(step, 0.0, 0.0);
    let origin = camera_from_cube * Point3::new(-0.5 * size * tag.fraction, -0.5 * size * tag.fraction, 0.5 * size);
    let k = nalgebra::Matrix3::new(cam.fx, 0.0, cam.cx + 0.5, 0.0, cam.fy, cam.cy + 0.5, 0.0, 0.0, 1.0);
    let g = k * nalgebra::Matrix3::from_columns(&[along_u, along_v, origin.coords]);
    // h · g = I: a pixel (x, y, 1) = g · (u, v, 1) / Z maps to (u, v, 1) / Z, well scaled in f32.
    let h = g.try_inverse().unwrap_or_else(nalgebra::Matrix3::zeros);
    let row = |i: usize| [h[(i, 0)] as f32, h[(i, 1)] as f32, h[(i, 2)] as f32, 0.0];
    let ink = TARGET_MARK_ALBEDO;
    TagGpu {
        homography: [row(0), row(1), row(2)],
        bits: [tag.code as u32, (tag.code >> 32) as u32, 0, 0],
        ink: [ink[0] as f32, ink[1] as f32, ink[2] as f32, 0.0],
    }
}

fn write_poly(t: &mut TargetGpu, index: usize, poly: &[Vector2<f64>; 4], rgb: [f64; 3]) {
    for k in 0..2 {
        let (a, b) = (poly[2 * k], poly[2 * k + 1]);
        t.pts[index * 2 + k] = [a.x as f32, a.y as f32, b.x as f32, b.y as f32];
    }
    t.colors[index] = [rgb[0] as f32, rgb[1] as f32, rgb[2] as f32, 1.0];
    // Inside lies where cross(d, x − a) ≥ 0 for y-down, positive-area polygons: n = (−d.y, d.x)/|d|.
    for k in 0..4 {
        let (a, b) = (poly[k], poly[(k + 1) % 4]);
        let d = b - a;
        let n = Vector2::new(-d.y, d.x) / d.norm().max(1e-12);
        t.lines[4 * index + k] = [n.x as f32, n.y as f32, -n.dot(&a) as f32, 0.0];
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Translation3, UnitQuaternion};

    #[test]
    fn head_on_view_shows_only_the_top_face_with_the_mark_near_corner_0() {
        let cam = Intrinsics::default();
        // Camera 0.3 m above the cube, looking down (optical z = world −z).
        let world_from_camera = Isometry3::from_parts(
            Translation3::new(0.0, 0.0, 0.3),
            UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI),
        );
        let t = project_target(
            &cam,
            &world_from_camera.inverse(),
            &Isometry3::identity(),
            0.05,
            None,
            &Scene::default(),
            0.01,
            20.0,
        )
        .unwrap()
        .gpu;
        assert_eq!(t.colors[0][3], 1.0);
        assert_eq!(t.colors[1][3], 0.0, "no side face is visible head-on");
        assert!((t.colors[0][0] - 0.97).abs() < 1e-6);
        // Corner 0 (−s/2, −s/2, s/2) projects to u = 319.5 − 600·0.025/0.275, v = 239.5 + 600·0.025/0.275.
        let (u0, v0) = (319.5 - 600.0 * 0.025 / 0.275 + 0.5, 239.5 + 600.0 * 0.025 / 0.275 + 0.5);
        let pts: Vec<(f32, f32)> =
            (0..8).flat_map(|k| [(t.pts[k][0], t.pts[k][1]), (t.pts[k][2], t.pts[k][3])]).collect();
        assert!(
            pts[..4].iter().any(|p| ((p.0 as f64 - u0).abs() < 1e-3) && ((p.1 as f64 - v0).abs() < 1e-3)),
            "{pts:?}"
        );
        let mark_centre = pts[12..16].iter().fold((0.0, 0.0), |a, p| (a.0 + p.0 / 4.0, a.1 + p.1 / 4.0));
        assert!(mark_centre.0 < 320.0 && mark_centre.1 > 240.0, "mark near corner 0: {mark_centre:?}");
    }
}

#[cfg(test)]
mod geometry_tests {
    //! The overlay's triangles, checked against exact pixel-square geometry: every pixel is drawn
    //! by the coverage shader (the rim) unless it lies wholly inside one polygon, and an interior
    //! triangle only ever draws the polygon that wholly covers the pixel.
    use super::*;
    use nalgebra::{Translation3, UnitQuaternion};
    use rand::{Rng, SeedableRng};

    #[derive(Debug, Clone, Copy, PartialEq)]
    enum Label {
        Nothing,
        Flat(u32),
        Rim,
    }

    fn inside_convex(poly: &[Vector2<f64>; 4], x: Vector2<f64>) -> bool {
        (0..4).all(|k| {
            let (a, b) = (poly[k], poly[(k + 1) % 4]);
            (b - a).perp(&(x - a)) >= 0.0
        })
    }

    /// Whether the unit pixel square centred at `c` overlaps the convex polygon (separating axes)
    /// and whether it lies wholly inside it.
    fn touch(poly: &[Vector2<f64>; 4], c: Vector2<f64>) -> (bool, bool) {
        let square = [(-0.5, -0.5), (0.5, -0.5), (0.5, 0.5), (-0.5, 0.5)].map(|(a, b)| c + Vector2::new(a, b));
        let wholly = square.iter().all(|&q| inside_convex(poly, q));
        let mut axes: Vec<Vector2<f64>> = vec![Vector2::x(), Vector2::y()];
        axes.extend((0..4).map(|k| {
            let d = poly[(k + 1) % 4] - poly[k];
            Vector2::new(-d.y, d.x)
        }));
        let separated = axes.iter().any(|axis| {
            let span = |pts: &[Vector2<f64>]| {
                pts.iter().map(|p| p.dot(axis)).fold((f64::MAX, f64::MIN), |(lo, hi), v| (lo.min(v), hi.max(v)))
            };
            let (a, b) = (span(poly), span(&square));
            a.1 < b.0 - 1e-9 || b.1 < a.0 - 1e-9
        });
        (!separated, wholly)
    }

    fn in_triangle(t: &[Vector2<f64>], x: Vector2<f64>) -> bool {
        let s = |a: Vector2<f64>, b: Vector2<f64>| (b - a).perp(&(x - a));
        let (d0, d1, d2) = (s(t[0], t[1]), s(t[1], t[2]), s(t[2], t[0]));
        (d0 >= 0.0 && d1 >= 0.0 && d2 >= 0.0) || (d0 <= 0.0 && d1 <= 0.0 && d2 <= 0.0)
    }

    #[test]
    fn rim_and_interior_cover_each_pixel_as_the_coverage_shader_would() {
        let cam = Intrinsics::default();
        let (w, h) = (cam.width as f64, cam.height as f64);
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        let mut rim_pixels = 0;
        let mut flat_pixels = 0;
        for trial in 0..60 {
            // A cube 0.12–0.8 m in front of the camera, anywhere in view, turned anyhow; every
            // fifth one nearly edge-on to a face (slivers and acute corners).
            let z = rng.random_range(0.12..0.8);
            let centre = Vector3::new(rng.random_range(-0.25..0.25) * z, rng.random_range(-0.2..0.2) * z, z);
            let rotation = if trial % 5 == 0 {
                UnitQuaternion::from_euler_angles(std::f64::consts::FRAC_PI_2 + rng.random_range(-0.03..0.03), 0.0, 0.0)
                    * UnitQuaternion::from_euler_angles(0.0, 0.0, rng.random_range(0.0..6.3))
            } else {
                UnitQuaternion::from_euler_angles(
                    rng.random_range(-3.0..3.0),
                    rng.random_range(-1.5..1.5),
                    rng.random_range(-3.0..3.0),
                )
            };
            let camera_from_cube = Isometry3::from_parts(Translation3::from(centre), rotation);
            let Some(t) = project_target(
                &cam,
                &Isometry3::identity(),
                &camera_from_cube,
                0.05,
                None,
                &Scene::default(),
                0.01,
                20.0,
            ) else {
                continue;
            };
            let (mut interior, mut rim) = (Vec::new(), Vec::new());
            t.push_geometry(0, &cam, 0.01, 20.0, &mut interior, &mut rim);
            assert!(interior.len() + rim.len() <= MAX_VERTICES_PER_TARGET);
            let fb = |v: &OverlayVertex| {
                Vector2::new((v.position[0] as f64 + 1.0) * w / 2.0, (1.0 - v.position[1] as f64) * h / 2.0)
            };
            let polygons: Vec<(u32, [Vector2<f64>; 4])> =
                t.polygons.iter().enumerate().filter_map(|(i, p)| p.map(|p| (i as u32, p.pts))).collect();
            let (lo, hi) = polygons
                .iter()
                .flat_map(|(_, p)| p.iter())
                .fold((Vector2::repeat(f64::MAX), Vector2::repeat(f64::MIN)), |(lo, hi), x| (lo.inf(x), hi.sup(x)));
            for py in (lo.y.floor() as i32 - 3).max(0)..(hi.y.ceil() as i32 + 3).min(cam.height as i32) {
                for px in (lo.x.floor() as i32 - 3).max(0)..(hi.x.ceil() as i32 + 3).min(cam.width as i32) {
                    let c = Vector2::new(px as f64 + 0.5, py as f64 + 0.5);
                    // What the draw order gives: interiors in order (the mark after its face),
                    // then any rim over them.
                    let mut drawn = Label::Nothing;
                    for tri in interior.chunks(3) {
                        if in_triangle(&tri.iter().map(fb).collect::<Vec<_>>(), c) {
                            drawn = Label::Flat(tri[0].ids[1]);
                        }
                    }
                    if rim.chunks(3).any(|tri| in_triangle(&tri.iter().map(fb).collect::<Vec<_>>(), c)) {
                        drawn = Label::Rim;
                    }
                    // What the pixel needs: a flat colour only where one polygon wholly covers
                    // it and no other edge crosses it.
                    let touches: Vec<(u32, bool)> = polygons
                        .iter()
                        .filter_map(|(i, p)| {
                            let (any, wholly) = touch(p, c);
                            any.then_some((*i, wholly))
                        })
                        .collect();
                    let needed = match touches.as_slice() {
                        [] => Label::Nothing,
                        [(i, true)] => Label::Flat(*i),
                        [(0, true), (3, true)] => Label::Flat(3),
                        _ => Label::Rim,
                    };
                    match (needed, drawn) {
                        (Label::Nothing, Label::Nothing | Label::Rim) => {}
                        (Label::Flat(a), Label::Flat(b)) if a == b => flat_pixels += 1,
                        (Label::Flat(_), Label::Rim) => {}
                        (Label::Rim, Label::Rim) => rim_pixels += 1,
                        _ => panic!("trial {trial}: pixel ({px}, {py}) needs {needed:?}, drawn {drawn:?}: {touches:?}"),
                    }
                }
            }
        }
        assert!(rim_pixels > 10_000 && flat_pixels > 10 * rim_pixels, "rim {rim_pixels}, flat {flat_pixels}");
    }
}
