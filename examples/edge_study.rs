//! Where the detector's clean-image error comes from: over N random views (as `vision_study`),
//! each side of the face is scored by the signed distances of its two true corners from the
//! detected side (the line through the two detected corners), and classed by what borders it
//! outside: the table (the side face below it turned away), a side face seen over several pixels,
//! or a side face seen nearly edge-on (under `SLIVER_PX` wide). `edge_study [N]` (default 500).
use nalgebra::{Point3, Vector3};
use rand::SeedableRng;
#[path = "common/views.rs"]
mod views;

use stereo_servo::camera::Intrinsics;
use stereo_servo::render::{self, PixelFormat, RenderConfig, Renderer};
use stereo_servo::sim::world::face_corners;
use stereo_servo::vision::CornerDetector;

const SLIVER_PX: f64 = 3.0;

fn main() -> anyhow::Result<()> {
    let n: usize = std::env::args().nth(1).map(|s| s.parse()).transpose()?.unwrap_or(500);
    let mut r = Renderer::new(render::open(&render::AdapterChoice::from_env())?);
    println!("renderer: {}", r.adapter());
    let cam = Intrinsics::default();
    let v = r.add_view(RenderConfig::new(cam, PixelFormat::Gray, 1))?;
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
    let mut det = CornerDetector::default();
    // Per class: Σ d², count, and the corner errors.
    let names = ["table", "side face", "sliver"];
    let mut sums = [(0.0, 0usize); 3];
    let (mut corner_sq, mut corners) = (0.0, 0usize);
    let mut done = 0;
    while done < n {
        let (cube, eye, pose) = views::oblique_view(&mut rng);
        let project = |p: Point3<f64>| cam.project(&(pose.inverse() * p));
        let top_corners = face_corners(0.05).map(|c| cube * c);
        let Some(truth) = views::corners_in_view(&cam, &pose, &cube) else { continue };
        let truth = truth.map(Some);
        done += 1;
        let img = views::render(&mut r, v, &cube, &pose)?;
        let Ok(q) = det.detect(&img) else { continue };
        for k in 0..4 {
            let e = (q.corners[k] - truth[k].unwrap()).norm();
            corner_sq += e * e;
            corners += 1;
            // Side k: corners k → k+1; the side face below it and its width on the image.
            let (a, b) = (top_corners[k], top_corners[(k + 1) % 4]);
            let mid = nalgebra::center(&a, &b);
            let outward = (mid - cube * Point3::new(0.0, 0.0, 0.025)).normalize();
            let below = mid - Vector3::new(0.0, 0.0, 0.05);
            let visible = (eye - mid).dot(&outward) > 0.0;
            let width = match (project(mid), project(below)) {
                (Some(p), Some(q2)) => {
                    // Distance of the bottom edge's midpoint from the top edge's line on the image.
                    let (pa, pb) = (truth[k].unwrap(), truth[(k + 1) % 4].unwrap());
                    let dir = (pb - pa).normalize();
                    let rel = q2 - p;
                    (rel.x * dir.y - rel.y * dir.x).abs()
                }
                _ => 0.0,
            };
            let class = if !visible {
                0
            } else if width >= SLIVER_PX {
                1
            } else {
                2
            };
            let (da, db) = (q.corners[k], q.corners[(k + 1) % 4]);
            let dir = (db - da).normalize();
            for t in [truth[k].unwrap(), truth[(k + 1) % 4].unwrap()] {
                let rel = t - da;
                let dist = rel.x * dir.y - rel.y * dir.x;
                if std::env::var("EDGE_STUDY_SHOW").is_ok_and(|c| c == class.to_string()) && dist.abs() > 0.05 {
                    println!(
                        "view {done} side {k}: {dist:+.3} px from the detected side, width {width:.1} px, truth {t:?}"
                    );
                    let _ = img.save(format!("/tmp/edge_{done}.png"));
                }
                sums[class].0 += dist * dist;
                sums[class].1 += 1;
            }
        }
    }
    println!("corner RMS {:.4} px over {corners} corners", (corner_sq / corners as f64).sqrt());
    for (name, (sq, c)) in names.iter().zip(sums) {
        println!("side against {name:9}: {c:5} endpoints, RMS distance {:.4} px", (sq / c.max(1) as f64).sqrt());
    }
    Ok(())
}
