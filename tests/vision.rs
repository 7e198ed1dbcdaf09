mod common;

use common::views;
use nalgebra::Point2;
use stereo_servo::camera::{Intrinsics, StereoRig};
use stereo_servo::render::{sensor::PixelNoise, PixelFormat, RenderConfig};
use stereo_servo::vision::{stereo, CornerDetector, DetectionFailure, MatchFailure};

/// RMS corner error and detection count over `n` random views at noise σ.
fn accuracy(n: usize, sigma: f64, seed: u64) -> Option<(f64, usize, usize)> {
    let mut r = common::gpu::renderer()?;
    let cam = Intrinsics::default();
    let view = r.add_view(RenderConfig::new(cam, PixelFormat::Gray, 4)).unwrap();
    let mut rng = common::rng(seed);
    let mut noise = PixelNoise::new(sigma, seed).unwrap();
    let mut det = CornerDetector::default();
    let (mut sq, mut count, mut found) = (0.0, 0, 0);
    for k in 0..n {
        let (cube, pose) = views::random_view(&mut rng, &cam, 0.2, 0.8);
        r.render(&views::scene(&cube), &[(view, pose)]).unwrap();
        let mut img = r.gray_image(view);
        noise.apply(&mut img);
        let truth = views::truth(&cam, &pose, &cube);
        match det.detect(&img) {
            Ok(q) => {
                found += 1;
                let worst = q
                    .corners
                    .iter()
                    .zip(&truth)
                    .map(|(a, b)| (a - b).norm())
                    .fold(0.0, f64::max);
                if worst > 0.3 {
                    eprintln!("view {k}: worst {worst:.3} px {:?} vs {:?}", q.corners, truth);
                    let _ = img.save(format!("out/bad_{seed}_{k}.png"));
                }
                for (a, b) in q.corners.iter().zip(&truth) {
                    sq += (a - b).norm_squared();
                    count += 1;
                }
            }
            Err(e) => {
                eprintln!("view {k}: {e}");
                let _ = img.save(format!("out/fail_{seed}_{k}.png"));
            }
        }
    }
    Some(((sq / count.max(1) as f64).sqrt(), found, n))
}

#[test]
fn corners_are_accurate_on_clean_rendered_images() {
    let Some((rms, found, n)) = accuracy(80, 0.0, 30) else {
        return;
    };
    eprintln!("clean: RMS {rms:.4} px, {found}/{n} detected");
    assert_eq!(found, n);
    assert!(rms <= 0.05, "RMS {rms:.4} px");
}

#[test]
fn corners_are_accurate_under_noise() {
    let Some((rms, found, n)) = accuracy(60, 10.0, 31) else {
        return;
    };
    eprintln!("σ = 10: RMS {rms:.4} px, {found}/{n} detected");
    assert_eq!(found, n);
    assert!(rms <= 0.15, "RMS {rms:.4} px");
}

#[test]
fn detection_survives_heavy_noise() {
    let Some((rms, found, n)) = accuracy(60, 20.0, 32) else {
        return;
    };
    eprintln!("σ = 20: RMS {rms:.4} px, {found}/{n} detected");
    assert!(found as f64 >= 0.99 * n as f64, "{found}/{n}");
}
