//! CPU side of the analytic-coverage target (shaders/target.wgsl): the cube's visible faces and
//! the mark, projected into a view's framebuffer.

use nalgebra::{Isometry3, Point3, Vector2, Vector3};

use super::scene::{Scene, TARGET_ALBEDO, TARGET_MARK_ALBEDO, TARGET_MARK_CENTRE, TARGET_MARK_HALF};
use crate::camera::Intrinsics;

pub const MAX_TARGETS: usize = 4;

#[repr(C)]
#[derive(Clone, Copy, Debug, Default, bytemuck::Pod, bytemuck::Zeroable)]
pub struct TargetGpu {
    pub pts: [[f32; 4]; 8],
    pub colors: [[f32; 4]; 4],
    pub bbox: [f32; 4],
    pub depth: [f32; 4],
    pub planes: [[f32; 4]; 3],
    pub lines: [[f32; 4]; 16],
}

#[repr(C)]
#[derive(Clone, Copy, Debug, Default, bytemuck::Pod, bytemuck::Zeroable)]
pub struct OverlayGpu {
    pub targets: [TargetGpu; MAX_TARGETS],
    pub size: [f32; 4],
    pub intrinsics: [f32; 4],
    pub clip: [f32; 4],
}

/// Face k of the unit cube, in the order of `TARGET_ALBEDO` (+z, −z, +x, −x, +y, −y):
/// (outward normal, four corners counter-clockwise about the normal).
fn unit_face(k: usize) -> (Vector3<f64>, [Vector3<f64>; 4]) {
    let axis = [2, 2, 0, 0, 1, 1][k];
    let sign = if k % 2 == 0 { 1.0 } else { -1.0 };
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

/// Projects one target cube. None when any vertex lies within 1.5× the near plane or behind it
/// (the renderer then draws the cube as ordinary geometry).
pub fn project_target(
    cam: &Intrinsics,
    camera_from_world: &Isometry3<f64>,
    world_from_cube: &Isometry3<f64>,
    size: f64,
    scene: &Scene,
    near: f64,
    far: f64,
) -> Option<TargetGpu> {
    let camera_from_cube = camera_from_world * world_from_cube;
    let light = scene.light_toward.normalize();
    let mut out = TargetGpu::default();
    let (mut x0, mut y0, mut x1, mut y1) = (f64::MAX, f64::MAX, f64::MIN, f64::MIN);
    let mut zmin = f64::MAX;
    for sx in [-0.5, 0.5] {
        for sy in [-0.5, 0.5] {
            for sz in [-0.5, 0.5] {
                let p = camera_from_cube * Point3::new(sx * size, sy * size, sz * size);
                if p.z < 1.5 * near {
                    return None;
                }
                zmin = zmin.min(p.z);
                let f = framebuffer(cam, &p);
                x0 = x0.min(f.x);
                y0 = y0.min(f.y);
                x1 = x1.max(f.x);
                y1 = y1.max(f.y);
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
        let shade = if k == 0 {
            1.0
        } else {
            let n_world = world_from_cube.rotation * n;
            scene.ambient + (1.0 - scene.ambient) * n_world.dot(&light).max(0.0)
        };
        write_poly(&mut out, slot, &poly, [albedo[0] * shade, albedo[1] * shade, albedo[2] * shade]);
        out.planes[slot] = [n_cam.x as f32, n_cam.y as f32, n_cam.z as f32, n_cam.dot(&centre.coords) as f32];
        slot += 1;
        if k == 0 {
            let (c, h) = (TARGET_MARK_CENTRE, TARGET_MARK_HALF);
            let mark = [(c - h, c - h), (c + h, c - h), (c + h, c + h), (c - h, c + h)]
                .map(|(a, b)| framebuffer(cam, &(camera_from_cube * Point3::new(a * size, b * size, 0.5 * size))));
            write_poly(&mut out, 3, &ccw(mark), TARGET_MARK_ALBEDO);
        }
    }
    // Depth of the nearest vertex with the projection of Intrinsics::clip_from_camera.
    let depth = far / (far - near) - far * near / ((far - near) * zmin);
    out.bbox = [(x0 - 2.0) as f32, (y0 - 2.0) as f32, (x1 + 2.0) as f32, (y1 + 2.0) as f32];
    out.depth = [depth as f32, 0.0, 0.0, 0.0];
    Some(out)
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
            &Scene::default(),
            0.01,
            20.0,
        )
        .unwrap();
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
