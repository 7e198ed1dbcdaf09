//! The vision accuracy study of issue 5: N random oblique views (cube 0.2–0.8 m away), corner RMS
//! against exact projections at several noise levels, detection rate, and depth error at 0.5 m.
//! `vision_study [N] [σ,σ,…]` (default 500 views at σ = 0, 5, 10, 20, 40, 60); the failures are
//! tallied by their reason.
use rand::SeedableRng;
#[path = "common/views.rs"]
mod views;

use stereo_servo::camera::Intrinsics;
use stereo_servo::render::{self, sensor::PixelNoise, PixelFormat, RenderConfig, Renderer};
use stereo_servo::vision::CornerDetector;

fn main() -> anyhow::Result<()> {
    let n: usize = std::env::args().nth(1).map(|s| s.parse()).transpose()?.unwrap_or(500);
    let mut r = Renderer::new(render::open(&render::AdapterChoice::from_env())?);
    println!("renderer: {}", r.adapter());
    let cam = Intrinsics::default();
    let v = r.add_view(RenderConfig::new(cam, PixelFormat::Gray, 1))?;
    let sigmas: Vec<f64> = match std::env::args().nth(2) {
        Some(list) => list.split(',').map(str::parse).collect::<Result<_, _>>()?,
        None => vec![0.0, 5.0, 10.0, 20.0, 40.0, 60.0],
    };
    // VISION_STUDY_VERBOSE=0.2 lists (and saves to /tmp) every view with a corner that far off.
    let verbose: Option<f64> = std::env::var("VISION_STUDY_VERBOSE").ok().map(|v| v.parse()).transpose()?;
    for sigma in sigmas {
        let mut failures = std::collections::BTreeMap::<String, usize>::new();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        let noise = PixelNoise::new(sigma, 99).map_err(anyhow::Error::msg)?;
        let mut det = CornerDetector::default();
        let (mut sq, mut count, mut found, mut worst) = (0.0, 0usize, 0usize, 0.0f64);
        let mut done = 0;
        while done < n {
            let (cube, eye, pose) = views::oblique_view(&mut rng);
            let Some(truth) = views::corners_in_view(&cam, &pose, &cube) else { continue };
            let truth = truth.map(Some);
            done += 1;
            let mut img = views::render(&mut r, v, &cube, &pose)?;
            noise.apply(&mut img, cam.width as usize, done as u64, 0);
            let result = det.detect(&img);
            if let Err(e) = &result {
                let reason = format!("{e:?}");
                *failures.entry(reason.split([' ', '{']).next().unwrap_or("").to_string()).or_default() += 1;
            }
            if let Ok(q) = result {
                found += 1;
                let view_worst = q.corners.iter().zip(&truth).map(|(a, b)| (a - b.unwrap()).norm()).fold(0.0, f64::max);
                if verbose.is_some_and(|v| view_worst > v) {
                    let side = (truth[0].unwrap() - truth[1].unwrap()).norm();
                    let rel = eye - cube * nalgebra::Point3::new(0.0, 0.0, 0.025);
                    let (d, tilt) = (rel.norm(), (rel.z / rel.norm()).acos());
                    println!(
                        "  view {done}: worst {view_worst:.3} px, d {d:.2} m, tilt {:.0}°, side {side:.0} px",
                        tilt.to_degrees()
                    );
                    for (a, b) in q.corners.iter().zip(&truth) {
                        println!(
                            "    {:.3} {:.3}  err {:+.3} {:+.3}",
                            b.unwrap().x,
                            b.unwrap().y,
                            a.x - b.unwrap().x,
                            a.y - b.unwrap().y
                        );
                    }
                    let _ = img.save(format!("/tmp/view_{sigma}_{done}.png"));
                }
                for (a, b) in q.corners.iter().zip(&truth) {
                    let e = (a - b.unwrap()).norm();
                    sq += e * e;
                    worst = worst.max(e);
                    count += 1;
                }
            }
        }
        println!(
            "σ = {sigma:4.1}: RMS {:.4} px, worst {:.3} px, detected {found}/{n} ({:.1} %), failures {failures:?}",
            (sq / count.max(1) as f64).sqrt(),
            worst,
            100.0 * found as f64 / n as f64
        );
    }
    Ok(())
}
