//! Unit meshes: a cube of edge 1, a cylinder of radius 1 and length 1 along z, a sphere of radius 1.

#[repr(C)]
#[derive(Clone, Copy, Debug, bytemuck::Pod, bytemuck::Zeroable)]
pub struct Vertex {
    pub position: [f32; 3],
    pub normal: [f32; 3],
    /// Texture coordinates (textured meshes only; 0 elsewhere).
    pub uv: [f32; 2],
}

/// An RGBA8 image and its mip levels down to 1 × 1, each the 2 × 2 box average of the one
/// above (an odd edge's last texel counted twice), concatenated level by level: (levels, bytes).
pub fn mip_chain(width: u32, height: u32, rgba: &[u8]) -> (u32, Vec<u8>) {
    let mut data = rgba.to_vec();
    let (mut w, mut h) = (width as usize, height as usize);
    let mut level = rgba.to_vec();
    let mut levels = 1;
    while w > 1 || h > 1 {
        let (nw, nh) = ((w / 2).max(1), (h / 2).max(1));
        let mut next = vec![0u8; 4 * nw * nh];
        for y in 0..nh {
            for x in 0..nw {
                for c in 0..4 {
                    let at = |xx: usize, yy: usize| level[4 * (yy.min(h - 1) * w + xx.min(w - 1)) + c] as u32;
                    let sum = at(2 * x, 2 * y) + at(2 * x + 1, 2 * y) + at(2 * x, 2 * y + 1) + at(2 * x + 1, 2 * y + 1);
                    next[4 * (y * nw + x) + c] = ((sum + 2) / 4) as u8;
                }
            }
        }
        data.extend_from_slice(&next);
        (level, w, h) = (next, nw, nh);
        levels += 1;
    }
    (levels, data)
}

pub struct MeshData {
    pub vertices: Vec<Vertex>,
    pub indices: Vec<u32>,
}

pub fn unit_box() -> MeshData {
    let mut vertices = Vec::with_capacity(24);
    let mut indices = Vec::with_capacity(36);
    for axis in 0..3 {
        for sign in [-1.0f32, 1.0] {
            let mut n = [0.0f32; 3];
            n[axis] = sign;
            let (u, v) = ((axis + 1) % 3, (axis + 2) % 3);
            let base = vertices.len() as u32;
            for (a, b) in [(-0.5, -0.5), (0.5, -0.5), (0.5, 0.5), (-0.5, 0.5)] {
                let mut p = [0.0f32; 3];
                p[axis] = 0.5 * sign;
                p[u] = a;
                p[v] = b;
                vertices.push(Vertex { position: p, normal: n, uv: [0.0; 2] });
            }
            // Counter-clockwise seen from outside (back faces are culled).
            if sign > 0.0 {
                indices.extend_from_slice(&[base, base + 1, base + 2, base, base + 2, base + 3]);
            } else {
                indices.extend_from_slice(&[base, base + 2, base + 1, base, base + 3, base + 2]);
            }
        }
    }
    MeshData { vertices, indices }
}

pub fn unit_cylinder(segments: u32) -> MeshData {
    let mut vertices = Vec::new();
    let mut indices = Vec::new();
    let ring = |k: u32| {
        let a = k as f32 / segments as f32 * std::f32::consts::TAU;
        (a.cos(), a.sin())
    };
    for k in 0..segments {
        let (c0, s0) = ring(k);
        let (c1, s1) = ring(k + 1);
        let base = vertices.len() as u32;
        for (c, s, z) in [(c0, s0, -0.5), (c1, s1, -0.5), (c1, s1, 0.5), (c0, s0, 0.5)] {
            vertices.push(Vertex { position: [c, s, z], normal: [c, s, 0.0], uv: [0.0; 2] });
        }
        indices.extend_from_slice(&[base, base + 1, base + 2, base, base + 2, base + 3]);
        for z in [-0.5f32, 0.5] {
            let base = vertices.len() as u32;
            let n = [0.0, 0.0, 2.0 * z];
            vertices.push(Vertex { position: [0.0, 0.0, z], normal: n, uv: [0.0; 2] });
            vertices.push(Vertex { position: [c0, s0, z], normal: n, uv: [0.0; 2] });
            vertices.push(Vertex { position: [c1, s1, z], normal: n, uv: [0.0; 2] });
            if z > 0.0 {
                indices.extend_from_slice(&[base, base + 1, base + 2]);
            } else {
                indices.extend_from_slice(&[base, base + 2, base + 1]);
            }
        }
    }
    MeshData { vertices, indices }
}

pub fn unit_sphere(rings: u32, segments: u32) -> MeshData {
    let mut vertices = Vec::new();
    let mut indices = Vec::new();
    for r in 0..=rings {
        let phi = r as f32 / rings as f32 * std::f32::consts::PI;
        for s in 0..=segments {
            let th = s as f32 / segments as f32 * std::f32::consts::TAU;
            let p = [phi.sin() * th.cos(), phi.sin() * th.sin(), phi.cos()];
            vertices.push(Vertex { position: p, normal: p, uv: [0.0; 2] });
        }
    }
    let w = segments + 1;
    for r in 0..rings {
        for s in 0..segments {
            let a = r * w + s;
            indices.extend_from_slice(&[a, a + w, a + 1, a + 1, a + w, a + w + 1]);
        }
    }
    MeshData { vertices, indices }
}

/// A vertex of a mesh built in world coordinates: position, outward normal, albedo.
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, bytemuck::Pod, bytemuck::Zeroable)]
pub struct WorldVertex {
    pub position: [f32; 3],
    pub normal: [f32; 3],
    pub albedo: [f32; 3],
}

/// A box as flat triangles of one albedo (a textured table: its pattern is the shader's).
pub fn plain_box(
    world_from_box: &nalgebra::Isometry3<f64>,
    size: &nalgebra::Vector3<f64>,
    albedo: [f32; 3],
) -> Vec<WorldVertex> {
    use nalgebra::{Point3, Vector3};
    let unit = unit_box();
    unit.indices
        .iter()
        .map(|&i| {
            let v = &unit.vertices[i as usize];
            let p = world_from_box
                * Point3::new(
                    v.position[0] as f64 * size.x,
                    v.position[1] as f64 * size.y,
                    v.position[2] as f64 * size.z,
                );
            let n = world_from_box.rotation * Vector3::new(v.normal[0] as f64, v.normal[1] as f64, v.normal[2] as f64);
            WorldVertex {
                position: [p.x as f32, p.y as f32, p.z as f32],
                normal: [n.x as f32, n.y as f32, n.z as f32],
                albedo,
            }
        })
        .collect()
}

/// Edge of a checker square, world metres, and the darker squares' share of the albedo.
pub const CHECKER_CELL: f64 = 0.05;
pub const CHECKER_DARK: f64 = 0.8;

/// A box with a checker in world x, y (square (i, j) spans [i, i + 1)·`CHECKER_CELL` in x and
/// [j, j + 1)·`CHECKER_CELL` in y; those with i + j odd are darker), as triangles with one colour
/// each: every face clipped to the squares it crosses. Drawn flat, each pixel takes the colour of
/// the square its centre lies in, without any per-pixel arithmetic.
pub fn checker_box(
    world_from_box: &nalgebra::Isometry3<f64>,
    size: &nalgebra::Vector3<f64>,
    albedo: [f32; 3],
) -> Vec<WorldVertex> {
    use nalgebra::{Point3, Vector3};
    let mut out = Vec::new();
    let unit = unit_box();
    for face in unit.indices.chunks(6) {
        // The face's corners, counter-clockwise from outside: its two triangles share the
        // diagonal f0–f2 (as (f0, f1, f2), (f0, f2, f5)) or f0–f1 (as (f0, f1, f2), (f0, f4, f1)).
        let order = if face[4] == face[2] {
            [face[0], face[1], face[2], face[5]]
        } else {
            [face[0], face[4], face[1], face[2]]
        };
        let corner = |i: u32| {
            let p = unit.vertices[i as usize].position;
            world_from_box * Point3::new(p[0] as f64 * size.x, p[1] as f64 * size.y, p[2] as f64 * size.z)
        };
        let polygon = order.map(corner);
        let n = unit.vertices[face[0] as usize].normal;
        let normal = world_from_box.rotation * Vector3::new(n[0] as f64, n[1] as f64, n[2] as f64);
        let (lo, hi) = polygon.iter().fold((Vector3::repeat(f64::MAX), Vector3::repeat(f64::MIN)), |(lo, hi), p| {
            (lo.inf(&p.coords), hi.sup(&p.coords))
        });
        let cells = |a: f64, b: f64| (a / CHECKER_CELL).floor() as i64..=(b / CHECKER_CELL).floor() as i64;
        for i in cells(lo.x, hi.x) {
            for j in cells(lo.y, hi.y) {
                let (x0, y0) = (i as f64 * CHECKER_CELL, j as f64 * CHECKER_CELL);
                let mut cell = polygon.to_vec();
                // Half-open squares: a face lying on a grid line belongs to one square only.
                cell = clip(&cell, |p| p.x - x0, true);
                cell = clip(&cell, |p| x0 + CHECKER_CELL - p.x, false);
                cell = clip(&cell, |p| p.y - y0, true);
                cell = clip(&cell, |p| y0 + CHECKER_CELL - p.y, false);
                if cell.len() < 3 {
                    continue;
                }
                let shade = if (i + j).rem_euclid(2) == 1 { CHECKER_DARK as f32 } else { 1.0 };
                let vertex = |p: &Point3<f64>| WorldVertex {
                    position: [p.x as f32, p.y as f32, p.z as f32],
                    normal: [normal.x as f32, normal.y as f32, normal.z as f32],
                    albedo: albedo.map(|c| c * shade),
                };
                for k in 1..cell.len() - 1 {
                    out.extend([vertex(&cell[0]), vertex(&cell[k]), vertex(&cell[k + 1])]);
                }
            }
        }
    }
    out
}

/// The box's face whose outward normal points most upward, if it points up more than sideways:
/// (its axis in the box frame, its outward normal and centre in world).
fn upward_face(
    world_from_box: &nalgebra::Isometry3<f64>,
    size: &nalgebra::Vector3<f64>,
) -> Option<(usize, nalgebra::Vector3<f64>, nalgebra::Point3<f64>)> {
    use nalgebra::{Point3, Vector3};
    #[expect(clippy::expect_used, reason = "six candidate faces: max_by always has one")]
    let (axis, sign) = (0..3)
        .flat_map(|a| [(a, 1.0), (a, -1.0)])
        .max_by(|x, y| {
            let z = |(a, s): (usize, f64)| (world_from_box.rotation * (Vector3::ith(a, s))).z;
            z(*x).total_cmp(&z(*y))
        })
        .expect("six faces");
    let normal = world_from_box.rotation * Vector3::ith(axis, sign);
    (normal.z >= 0.5)
        .then(|| (axis, normal, world_from_box * Point3::from(Vector3::ith(axis, sign * size[axis] / 2.0))))
}

/// Whether nothing at `points` can be hidden by the box from a camera at `eye`: the camera and
/// every point on the outer side of (or on) the box's upward face's plane. A box lies wholly
/// below that plane, so no sight line between two points above it meets the box.
pub fn clear_of_box(
    world_from_box: &nalgebra::Isometry3<f64>,
    size: &nalgebra::Vector3<f64>,
    eye: &nalgebra::Point3<f64>,
    points: impl IntoIterator<Item = nalgebra::Point3<f64>>,
) -> bool {
    let Some((_, normal, centre)) = upward_face(world_from_box, size) else { return false };
    (eye - centre).dot(&normal) > 0.0 && points.into_iter().all(|p| (p - centre).dot(&normal) >= -1e-6)
}

/// When the checker box's upward face fills a whole view, the view can be cleared to the light
/// squares' colour and only the dark squares in sight drawn (the rasterizer then fills half the
/// frame, from a few dozen triangles). Appends those squares to `dark` and returns the face's
/// outward normal (to light the clear colour with); None, appending nothing, when the face does
/// not fill the view: the camera below it, an image corner's ray missing it, or hitting it
/// outside the near–far range.
///
/// `world_from_camera` is the optical frame; the view is the camera's whole image.
pub fn checker_top_cover(
    world_from_box: &nalgebra::Isometry3<f64>,
    size: &nalgebra::Vector3<f64>,
    albedo: [f32; 3],
    view: &super::config::RenderConfig,
    world_from_camera: &nalgebra::Isometry3<f64>,
    dark: &mut Vec<WorldVertex>,
) -> Option<nalgebra::Vector3<f64>> {
    let (cam, near, far) = (&view.camera, view.near, view.far);
    use nalgebra::{Point3, Vector3};
    let (axis, normal, centre) = upward_face(world_from_box, size)?;
    let eye = world_from_camera.translation.vector;
    if (eye - centre.coords).dot(&normal) <= 0.0 {
        return None;
    }
    // The four image corners' rays on the face's plane, inside the face and the depth range.
    let (w, h) = (cam.width as f64, cam.height as f64);
    let (mut lo, mut hi) = (Vector3::repeat(f64::MAX), Vector3::repeat(f64::MIN));
    for (x, y) in [(0.0, 0.0), (w, 0.0), (w, h), (0.0, h)] {
        // Framebuffer corner → optical ray with z = 1 (pixel centres sit at +0.5).
        let ray =
            world_from_camera.rotation * Vector3::new((x - 0.5 - cam.cx) / cam.fx, (y - 0.5 - cam.cy) / cam.fy, 1.0);
        let along = ray.dot(&normal);
        if along >= 0.0 {
            return None;
        }
        let depth = (centre.coords - eye).dot(&normal) / along;
        if !(depth > near && depth < far) {
            return None;
        }
        let hit = eye + ray * depth;
        let local = world_from_box.inverse_transform_point(&Point3::from(hit));
        if (0..3).any(|a| a != axis && local[a].abs() > size[a] / 2.0) {
            return None;
        }
        lo = lo.inf(&hit);
        hi = hi.sup(&hit);
    }
    let on_plane = |x: f64, y: f64| {
        let z = centre.z - (normal.x * (x - centre.x) + normal.y * (y - centre.y)) / normal.z;
        WorldVertex {
            position: [x as f32, y as f32, z as f32],
            normal: [normal.x as f32, normal.y as f32, normal.z as f32],
            albedo: albedo.map(|c| c * CHECKER_DARK as f32),
        }
    };
    let cells = |a: f64, b: f64| (a / CHECKER_CELL).floor() as i64..=(b / CHECKER_CELL).floor() as i64;
    for i in cells(lo.x, hi.x) {
        for j in cells(lo.y, hi.y) {
            if (i + j).rem_euclid(2) == 0 {
                continue;
            }
            let (x0, y0) = (i as f64 * CHECKER_CELL, j as f64 * CHECKER_CELL);
            let (x1, y1) = (x0 + CHECKER_CELL, y0 + CHECKER_CELL);
            // Counter-clockwise seen from above (the face's outer side).
            let q = [on_plane(x0, y0), on_plane(x1, y0), on_plane(x1, y1), on_plane(x0, y1)];
            dark.extend([q[0], q[1], q[2], q[0], q[2], q[3]]);
        }
    }
    Some(normal)
}

/// Sutherland–Hodgman: the part of a convex polygon where `inside(p)` ≥ 0 (> 0 when not
/// `closed`), with the crossing points on the boundary.
fn clip(
    polygon: &[nalgebra::Point3<f64>],
    inside: impl Fn(&nalgebra::Point3<f64>) -> f64,
    closed: bool,
) -> Vec<nalgebra::Point3<f64>> {
    let keep = |d: f64| if closed { d >= 0.0 } else { d > 0.0 };
    let mut out = Vec::with_capacity(polygon.len() + 2);
    for k in 0..polygon.len() {
        let (a, b) = (polygon[k], polygon[(k + 1) % polygon.len()]);
        let (da, db) = (inside(&a), inside(&b));
        if keep(da) {
            out.push(a);
        }
        if keep(da) != keep(db) && da != db {
            let t = da / (da - db);
            if t > 0.0 && t < 1.0 {
                out.push(a + (b - a) * t);
            }
        }
    }
    out
}

#[cfg(test)]
mod mip_tests {
    #[test]
    fn each_mip_level_averages_the_one_above_down_to_one_texel() {
        // 4 × 2: left half 0, right half 200 (alpha 255).
        let rgba: Vec<u8> = (0..8)
            .flat_map(|i| {
                let v = if i % 4 < 2 { 0 } else { 200 };
                [v, v, v, 255]
            })
            .collect();
        let (levels, data) = super::mip_chain(4, 2, &rgba);
        assert_eq!(levels, 3);
        assert_eq!(data.len(), 4 * (8 + 2 + 1));
        assert_eq!(&data[32..40], &[0, 0, 0, 255, 200, 200, 200, 255]);
        assert_eq!(&data[40..44], &[100, 100, 100, 255]);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Isometry3, Point2, Vector3};

    /// Looking down at the table, its top fills the view: the dark squares handed back contain
    /// every image point whose sight line meets a dark square, and no light one; looking past
    /// its edge, or from below, there is no cover.
    #[test]
    fn the_table_top_covers_a_downward_view_with_its_dark_squares() {
        use crate::camera::Intrinsics;
        use nalgebra::{Point3, Rotation3, Translation3, UnitQuaternion};
        let table = Isometry3::translation(0.45, 0.0, -0.02);
        let size = Vector3::new(1.4, 1.2, 0.04);
        let cam = Intrinsics::default();
        let down = |x: f64, y: f64, z: f64, tilt: f64| {
            Isometry3::from_parts(
                Translation3::new(x, y, z),
                UnitQuaternion::from_rotation_matrix(&Rotation3::from_euler_angles(
                    std::f64::consts::PI + tilt,
                    0.0,
                    0.4,
                )),
            )
        };
        let mut dark = Vec::new();
        let pose = down(0.5, 0.05, 0.3, 0.2);
        let config = |far: f64| crate::render::RenderConfig {
            far,
            ..crate::render::RenderConfig::new(cam, crate::render::PixelFormat::Gray, 1)
        };
        let n = checker_top_cover(&table, &size, [0.5; 3], &config(20.0), &pose, &mut dark).expect("covers");
        assert!((n - Vector3::z()).norm() < 1e-12);
        assert!(!dark.is_empty() && dark.len() < 600, "{} vertices", dark.len());
        let inside = |t: &[WorldVertex], p: (f64, f64)| {
            let s = |a: &WorldVertex, b: &WorldVertex| {
                (b.position[0] as f64 - a.position[0] as f64) * (p.1 - a.position[1] as f64)
                    - (b.position[1] as f64 - a.position[1] as f64) * (p.0 - a.position[0] as f64)
            };
            s(&t[0], &t[1]) >= 0.0 && s(&t[1], &t[2]) >= 0.0 && s(&t[2], &t[0]) >= 0.0
        };
        let mut checked = 0;
        for py in (0..cam.height).step_by(7) {
            for px in (0..cam.width).step_by(7) {
                let ray =
                    pose.rotation * Vector3::new((px as f64 - cam.cx) / cam.fx, (py as f64 - cam.cy) / cam.fy, 1.0);
                let hit = pose.translation.vector + ray * (-pose.translation.z / ray.z);
                let (fx, fy) = (hit.x / CHECKER_CELL, hit.y / CHECKER_CELL);
                if (fx - fx.round()).abs() < 1e-3 || (fy - fy.round()).abs() < 1e-3 {
                    continue; // on a grid line
                }
                let odd = (fx.floor() as i64 + fy.floor() as i64).rem_euclid(2) == 1;
                let covered = dark.chunks(3).any(|t| inside(t, (hit.x, hit.y)));
                assert_eq!(covered, odd, "pixel ({px}, {py}) sees ({:.4}, {:.4})", hit.x, hit.y);
                checked += 1;
            }
        }
        assert!(checked > 5000);
        let mut none = Vec::new();
        // Past the table's edge (x = 1.15), from below it, and with the far plane too near.
        for (pose, far) in [(down(1.1, 0.0, 0.3, 0.0), 20.0), (down(0.5, 0.0, -0.1, 0.0), 20.0), (pose, 0.2)] {
            assert!(checker_top_cover(&table, &size, [0.5; 3], &config(far), &pose, &mut none).is_none());
        }
        assert!(none.is_empty());
        // A cube resting on the top is clear of the table; one sunk into it is not.
        let eye = Point3::new(0.5, 0.0, 0.3);
        let cube = |z: f64| {
            (0..8).map(move |i| {
                Point3::new(
                    0.5 + if i & 1 == 0 { -0.025 } else { 0.025 },
                    if i & 2 == 0 { -0.025 } else { 0.025 },
                    z + if i & 4 == 0 { -0.025 } else { 0.025 },
                )
            })
        };
        assert!(clear_of_box(&table, &size, &eye, cube(0.025)));
        assert!(!clear_of_box(&table, &size, &eye, cube(0.02)));
        assert!(!clear_of_box(&table, &size, &Point3::new(0.5, 0.0, -0.3), cube(0.025)));
    }

    /// The squares tile each face exactly (areas sum to the face's), and each triangle's colour is
    /// the parity of the square its centroid lies in — the colour the per-pixel checker gave.
    #[test]
    fn checker_squares_tile_the_box_with_the_right_parity() {
        let size = Vector3::new(1.4, 1.2, 0.04);
        for pose in [
            Isometry3::translation(0.45, 0.0, -0.02),
            Isometry3::new(Vector3::new(0.013, -0.27, 0.1), Vector3::new(0.1, -0.2, 0.7)),
        ] {
            let albedo = [0.52, 0.47, 0.42];
            let mesh = checker_box(&pose, &size, albedo);
            assert_eq!(mesh.len() % 3, 0);
            let mut area = 0.0;
            for t in mesh.chunks(3) {
                let p: Vec<Vector3<f64>> = t
                    .iter()
                    .map(|v| Vector3::new(v.position[0] as f64, v.position[1] as f64, v.position[2] as f64))
                    .collect();
                let n = Vector3::new(t[0].normal[0] as f64, t[0].normal[1] as f64, t[0].normal[2] as f64);
                let cross = (p[1] - p[0]).cross(&(p[2] - p[0]));
                assert!(cross.dot(&n) >= -1e-9, "counter-clockwise from outside");
                area += cross.norm() / 2.0;
                let c = (p[0] + p[1] + p[2]) / 3.0;
                // (A face lying on a grid line belongs to the square above it; its vertices, in
                // f32, may round below the line.)
                let on_line = |v: f64| ((v / CHECKER_CELL).round() - v / CHECKER_CELL).abs() < 1e-5;
                if on_line(c.x) || on_line(c.y) {
                    continue;
                }
                let cell = Point2::new((c.x / CHECKER_CELL).floor() as i64, (c.y / CHECKER_CELL).floor() as i64);
                let dark = (cell.x + cell.y).rem_euclid(2) == 1;
                let want = if dark { CHECKER_DARK as f32 * albedo[0] } else { albedo[0] };
                assert!((t[0].albedo[0] - want).abs() < 1e-6, "{c:?}");
                assert!(t.iter().all(|v| v.albedo == t[0].albedo && v.normal == t[0].normal));
            }
            let faces = 2.0 * (size.x * size.y + size.y * size.z + size.z * size.x);
            assert!((area - faces).abs() < 1e-6 * faces, "{area} vs {faces}");
        }
    }
}
