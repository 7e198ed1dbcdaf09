mod common;

use common::views;
use nalgebra::{Isometry3, Point2, Point3, Vector2};
use stereo_servo::camera::Intrinsics;
use stereo_servo::render::{Material, PixelFormat, RenderConfig, Scene, SceneObject, Shape};

/// Signed distance (pixels) of p from the convex polygon's boundary: negative inside.
fn signed_distance(p: Vector2<f64>, poly: &[Vector2<f64>]) -> f64 {
    let n = poly.len();
    let area: f64 = (0..n)
        .map(|i| poly[i].x * poly[(i + 1) % n].y - poly[(i + 1) % n].x * poly[i].y)
        .sum();
    let mut worst = f64::MIN;
    for i in 0..n {
        let (a, b) = (poly[i], poly[(i + 1) % n]);
        let d = (b - a).normalize();
        // outward normal for the polygon's orientation
        let out = if area > 0.0 {
            Vector2::new(d.y, -d.x)
        } else {
            Vector2::new(-d.y, d.x)
        };
        worst = worst.max((p - a).dot(&out));
    }
    worst
}

fn convex_hull(mut pts: Vec<Vector2<f64>>) -> Vec<Vector2<f64>> {
    pts.sort_by(|a, b| a.x.total_cmp(&b.x).then(a.y.total_cmp(&b.y)));
    let cross = |o: Vector2<f64>, a: Vector2<f64>, b: Vector2<f64>| (a - o).x * (b - o).y - (a - o).y * (b - o).x;
    let mut hull: Vec<Vector2<f64>> = Vec::new();
    for pass in 0..2 {
        let start = hull.len();
        let iter: Box<dyn Iterator<Item = &Vector2<f64>>> = if pass == 0 {
            Box::new(pts.iter())
        } else {
            Box::new(pts.iter().rev())
        };
        for &p in iter {
            while hull.len() >= start + 2 && cross(hull[hull.len() - 2], hull[hull.len() - 1], p) <= 0.0 {
                hull.pop();
            }
            hull.push(p);
        }
        hull.pop();
    }
    hull
}

/// With one sample per pixel, a pixel is lit exactly when its centre is inside the projected
/// silhouette. Every pixel whose centre is more than `tol` from the analytic silhouette edge must
/// agree with it: that bounds the rendered edges' offset from the analytic projection by `tol`.
#[test]
fn silhouette_edges_land_on_the_analytic_projection() {
    let Some(mut r) = common::gpu::renderer() else { return };
    let cam = Intrinsics {
        fx: 612.3,
        fy: 598.7,
        cx: 322.4,
        cy: 236.8,
        ..Intrinsics::default()
    };
    let view = r.add_view(RenderConfig::new(cam, PixelFormat::Gray, 1)).unwrap();
    let mut rng = common::rng(40);
    let tol = 0.01;
    let mut checked = 0usize;
    let mut closest_agreeing: f64 = f64::MAX;
    for k in 0..60 {
        let (cube, pose) = views::random_view(&mut rng, &cam, 0.2, 0.8);
        // The cube alone, white, on black: its silhouette is the hull of its projected vertices.
        let mut scene = Scene {
            background: [0.0; 3],
            ambient: 1.0,
            ..Scene::default()
        };
        scene.objects.push(SceneObject {
            world_from_object: cube,
            shape: Shape::Box {
                size: nalgebra::Vector3::repeat(views::SIZE),
            },
            rgba: [1.0; 4],
            material: Material::Plain,
        });
        r.render(&scene, &[(view, pose)]).unwrap();
        let px = r.pixels(view);
        let h = views::SIZE / 2.0;
        let mut corners = Vec::new();
        for sx in [-h, h] {
            for sy in [-h, h] {
                for sz in [-h, h] {
                    let p = cam.project(&(pose.inverse() * cube * Point3::new(sx, sy, sz))).unwrap();
                    corners.push(p.coords);
                }
            }
        }
        let hull = convex_hull(corners);
        let (x0, x1) = (
            hull.iter().map(|p| p.x).fold(f64::MAX, f64::min) - 3.0,
            hull.iter().map(|p| p.x).fold(f64::MIN, f64::max) + 3.0,
        );
        let (y0, y1) = (
            hull.iter().map(|p| p.y).fold(f64::MAX, f64::min) - 3.0,
            hull.iter().map(|p| p.y).fold(f64::MIN, f64::max) + 3.0,
        );
        for y in (y0.floor() as i32).max(0)..=(y1.ceil() as i32).min(cam.height as i32 - 1) {
            for x in (x0.floor() as i32).max(0)..=(x1.ceil() as i32).min(cam.width as i32 - 1) {
                let d = signed_distance(Vector2::new(x as f64, y as f64), &hull);
                let lit = px[(y as u32 * cam.width + x as u32) as usize] > 127;
                if d.abs() > tol {
                    assert_eq!(
                        lit,
                        d < 0.0,
                        "view {k}: pixel ({x}, {y}) at {d:.4} px from the edge is {}",
                        if lit { "lit" } else { "dark" }
                    );
                    checked += 1;
                } else {
                    closest_agreeing = closest_agreeing.min(d.abs());
                }
            }
        }
    }
    assert!(checked > 10_000, "checked {checked} pixels");
    let _ = (Point2::<f64>::origin(), Isometry3::<f64>::identity(), closest_agreeing);
}
