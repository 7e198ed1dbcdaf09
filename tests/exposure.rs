//! The camera in time, measured from its images with code of the test's own (intensity
//! profiles across an edge, nothing of the renderer's): a moving edge is spread by the distance
//! it moves over the exposure, a rolling shutter shears a moving edge by the distance it moves
//! over the readout, enough sub-frames match a 64-sub-frame reference, and the truth refers to
//! the middle of each row's exposure.

mod common;

use image::GrayImage;
use nalgebra::Vector6;
use stereo_servo::render::Renderer;
use stereo_servo::scenario::Scenario;
use stereo_servo::sim::run::{Simulator, Snapshot};

/// The free rig straight above the static cube, turned by 8° about its optical axis (so that
/// the face's right edge crosses the pixel grid at every phase), commands acting at once.
const BASE: [&str; 5] = [
    "latency_frames=0",
    "duration_s=2",
    "cube.yaw_deg=0",
    "task.start_rotation_deg=[0,0,8]",
    "task.start_offset=[0,0,0]",
];

/// The rig moving sideways at `speed` m/s along its x for `steps` steps: the snapshot and the
/// left image of the next frame.
fn moved(extra: &[&str], speed: f64, steps: usize, renderer: &mut Renderer) -> (Snapshot, GrayImage) {
    let overrides: Vec<String> = BASE.iter().chain(extra).map(|s| s.to_string()).collect();
    let sc = Scenario::load("free-camera", &overrides).expect("the scenario loads");
    let mut sim = Simulator::new(sc, Some(renderer), false).expect("the run starts");
    let twist = Vector6::new(speed, 0.0, 0.0, 0.0, 0.0, 0.0);
    for _ in 0..steps {
        sim.step_commanded(twist, None, None).expect("a step");
    }
    let snap = sim.snapshot();
    let image = sim.frame_now(false).expect("a frame").expect("rendered").left.clone();
    (snap, image)
}

/// The face's right edge (corners 1 and 2) in the left image: its u on each row (the line
/// through the corners' exact pixels), and the rows to profile (clear of the corners and of
/// the table's checker lines: see [`clear`]).
fn right_edge(snap: &Snapshot) -> (impl Fn(f64) -> f64, Vec<u32>) {
    let px = snap.exact.px;
    let (a, b) = ((px[1][0], px[1][1]), (px[2][0], px[2][1]));
    let (v1, v2) = (a.1.min(b.1), a.1.max(b.1));
    let rows = ((v1 + 8.0) as u32..(v2 - 8.0) as u32).collect();
    (move |row: f64| a.0 + (b.0 - a.0) * (row - a.1) / (b.1 - a.1), rows)
}

/// Whether a row's profile near `u` (±`half` px) holds the one edge: flat at both ends (the
/// table's checker lines cross some rows near the face).
fn clear(img: &GrayImage, row: u32, u: f64, half: u32) -> bool {
    let (x0, x1) = ((u.round() as u32).saturating_sub(half), u.round() as u32 + half);
    let v = |x: u32| img.get_pixel(x, row)[0] as i32;
    (x0..x0 + 3).all(|x| (v(x + 1) - v(x)).abs() <= 1) && (x1 - 3..x1).all(|x| (v(x + 1) - v(x)).abs() <= 1)
}

/// A row's profile across an edge near `u` (±`half` px): the edge's position (the centroid
/// of the profile's differences) and its spread's variance (their second moment), px and px².
fn edge(img: &GrayImage, row: u32, u: f64, half: u32) -> (f64, f64) {
    let (x0, x1) = ((u.round() as u32).saturating_sub(half), u.round() as u32 + half);
    let values: Vec<f64> = (x0..=x1).map(|x| img.get_pixel(x, row)[0] as f64).collect();
    // Differences at x + ½, as a distribution (the edge is one step: they share a sign).
    let d: Vec<(f64, f64)> =
        values.windows(2).enumerate().map(|(k, w)| (x0 as f64 + k as f64 + 0.5, (w[1] - w[0]).abs())).collect();
    let mass: f64 = d.iter().map(|(_, w)| w).sum();
    let mean = d.iter().map(|(x, w)| x * w).sum::<f64>() / mass;
    let var = d.iter().map(|(x, w)| (x - mean).powi(2) * w).sum::<f64>() / mass;
    (mean, var)
}

/// The image speed of the right edge along u from the exact projections of two consecutive
/// steps of an instantaneous camera, px/s.
fn edge_speed(speed: f64, renderer: &mut Renderer) -> f64 {
    let (a, _) = moved(&[], speed, 10, renderer);
    let (b, _) = moved(&[], speed, 11, renderer);
    (right_edge(&b).0(300.0) - right_edge(&a).0(300.0)) / 0.02
}

#[test]
fn an_exposure_spreads_a_moving_edge_by_the_distance_it_moves() {
    let Some(mut renderer) = common::gpu::renderer() else { return };
    let speed = 0.2;
    let v = edge_speed(speed, &mut renderer);
    assert!(v.abs() > 300.0, "the edge moves at {v} px/s");
    common::measured("exposure.edge_speed_px_s", v.abs());
    let (_, sharp) = moved(&[], speed, 10, &mut renderer);
    let mut off_centre: f64 = 0.0;
    for exposure in [0.005, 0.01, 0.02] {
        let (snap, blurred) = moved(&[&format!("camera.exposure_s={exposure}")], speed, 10, &mut renderer);
        let (u, rows) = right_edge(&snap);
        let spread = v.abs() * exposure;
        let half = (spread / 2.0).ceil() as u32 + 8;
        // Variances add under convolution: the blur's box of length L adds L²/12 to the
        // instantaneous edge's (the same edge, v·e/2 further on; over the rows the edge crosses
        // the pixel grid at every phase, so the sampling's share is the same in both).
        let (mut added, mut centre) = (0.0, 0.0);
        let rows: Vec<u32> = rows
            .into_iter()
            .filter(|&r| {
                clear(&blurred, r, u(r as f64), half) && clear(&sharp, r, u(r as f64) + v * exposure / 2.0, half)
            })
            .collect();
        assert!(rows.len() >= 40, "{} rows to profile", rows.len());
        for &row in &rows {
            let at = u(row as f64);
            let (m, var_b) = edge(&blurred, row, at, half);
            let (_, var_i) = edge(&sharp, row, at + v * exposure / 2.0, half);
            added += var_b - var_i;
            centre += m - at;
        }
        let (added, centre) = (added / rows.len() as f64, centre / rows.len() as f64);
        let measured = (12.0 * added).sqrt();
        assert!((measured - spread).abs() <= 0.2, "exposure {exposure}: spread {measured:.3} px, v·e = {spread:.3} px");
        // The blurred edge is centred where the truth puts it: the middle of the exposure.
        assert!(centre.abs() < 0.15, "exposure {exposure}: the edge lies {centre:.3} px off the mid-exposure truth");
        eprintln!("exposure {exposure}: spread {measured:.3} px (v·e {spread:.3}), {centre:.3} px off the truth");
        let ms = (exposure * 1000.0).round();
        common::measured(&format!("exposure.spread_{ms}ms_px"), measured);
        common::measured(&format!("exposure.ve_{ms}ms_px"), spread);
        off_centre = off_centre.max(centre.abs());
    }
    common::measured("exposure.edge_off_mid_exposure_px", off_centre);
}

#[test]
fn enough_sub_frames_match_a_64_sub_frame_reference() {
    let Some(mut renderer) = common::gpu::renderer() else { return };
    let e = "camera.exposure_s=0.02";
    let (_, auto) = moved(&[e], 0.2, 10, &mut renderer);
    let (_, reference) = moved(&[e, "camera.subframe_step_px=0.0001"], 0.2, 10, &mut renderer);
    let sq: f64 = auto.pixels().zip(reference.pixels()).map(|(a, b)| (a[0] as f64 - b[0] as f64).powi(2)).sum();
    let rms = (sq / auto.len() as f64).sqrt();
    assert!(rms <= 1.0, "RMS {rms} gray levels from the 64-sub-frame reference");
    assert!(auto != reference, "the reference has more sub-frames");
    eprintln!("RMS against 64 sub-frames: {rms:.3} gray levels");
    common::measured("exposure.rms_against_64_subframes", rms);
}

#[test]
fn a_rolling_shutter_shears_a_moving_edge_by_its_motion_over_the_readout() {
    let Some(mut renderer) = common::gpu::renderer() else { return };
    let speed = 0.2;
    let v = edge_speed(speed, &mut renderer);
    let readout = 0.02;
    let (_, sharp) = moved(&[], speed, 10, &mut renderer);
    let (snap, rolled) =
        moved(&["camera.shutter=\"rolling\"", &format!("camera.readout_s={readout}")], speed, 10, &mut renderer);
    let (u, rows) = right_edge(&snap);
    // The edge's slope along the rows (px of u per row), fitted by least squares, less the
    // instantaneous image's own (the edge's perspective): the shear.
    let rows: Vec<u32> =
        rows.into_iter().filter(|&r| clear(&rolled, r, u(r as f64), 12) && clear(&sharp, r, u(r as f64), 12)).collect();
    assert!(rows.len() >= 40, "{} rows to profile", rows.len());
    let slope = |img: &GrayImage, u: &dyn Fn(f64) -> f64| {
        let pts: Vec<(f64, f64)> = rows.iter().map(|&r| (r as f64, edge(img, r, u(r as f64), 12).0)).collect();
        let n = pts.len() as f64;
        let (mx, my) = (pts.iter().map(|p| p.0).sum::<f64>() / n, pts.iter().map(|p| p.1).sum::<f64>() / n);
        pts.iter().map(|p| (p.0 - mx) * (p.1 - my)).sum::<f64>() / pts.iter().map(|p| (p.0 - mx).powi(2)).sum::<f64>()
    };
    let height = sharp.height() as f64;
    let shear = (slope(&rolled, &u) - slope(&sharp, &u)) * height;
    let want = v * readout;
    assert!((shear - want).abs() <= 0.3, "sheared {shear:.3} px over the image height, v·readout = {want:.3} px");
    eprintln!("rolling shutter: sheared {shear:.3} px over the height (v·readout {want:.3})");
    common::measured("exposure.shear_px", shear.abs());
    common::measured("exposure.v_readout_px", want.abs());
}

/// The exposure must fit in the frame period, and a bad timing key says what is wrong.
#[test]
fn a_timing_that_does_not_fit_is_an_error() {
    for (set, words) in [
        ("camera.exposure_s=0.03", "camera.exposure_s = 0.03"),
        ("camera.exposure_s=-1", "must be ≥ 0"),
        ("camera.readout_s=0.05", "camera.readout_s = 0.05"),
        ("camera.max_subframes=0", "camera.max_subframes"),
        ("camera.shutter=\"sideways\"", "sideways"),
    ] {
        let shutter = "camera.shutter=\"rolling\"".to_string();
        let e = Scenario::load("grasp-moving", &[shutter, set.to_string()]).unwrap_err().to_string();
        assert!(e.contains(words), "{set}: {e}");
    }
    let e = Scenario::load("grasp-moving", &["camera.exposure_s=0.03".to_string()]).unwrap_err().to_string();
    assert!(e.contains("longer than the frame period"), "{e}");
}

/// A dataset of a rolling, exposed camera says when each frame was exposed and which time each
/// corner refers to: the middle of its row's exposure, by the documented rule; log.csv's exact
/// columns are the same corners.
#[test]
fn a_dataset_says_which_time_its_truth_refers_to() {
    if common::gpu::renderer().is_none() {
        return;
    }
    let dir = std::env::temp_dir().join(format!("stereo-servo-exposure-dataset-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let (e, readout) = (0.01, 0.02);
    let o = std::process::Command::new(env!("CARGO_BIN_EXE_stereo-servo"))
        .args(["run", "grasp-moving", "--frames", "--out", dir.to_str().unwrap()])
        .args(["--set", "duration_s=0.3", "--set", "camera.shutter=\"rolling\""])
        .args(["--set", &format!("camera.exposure_s={e}"), "--set", &format!("camera.readout_s={readout}")])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let read = |name: &str| -> Vec<std::collections::BTreeMap<String, String>> {
        let text = std::fs::read_to_string(dir.join(name)).unwrap();
        let mut lines = text.lines();
        let header: Vec<String> = lines.next().unwrap().split(',').map(String::from).collect();
        lines.map(|l| header.iter().cloned().zip(l.split(',').map(String::from)).collect()).collect()
    };
    let f = |row: &std::collections::BTreeMap<String, String>, k: &str| -> f64 { row[k].parse().unwrap() };
    let (frames, corners, log) = (read("frames.csv"), read("corners.csv"), read("log.csv"));
    let height = 480.0;
    for fr in &frames {
        let t = f(fr, "t");
        assert!((f(fr, "exposure_end_s") - t).abs() < 1e-12);
        assert!((f(fr, "exposure_start_s") - (t - e - readout * (height - 1.0) / height)).abs() < 1e-12);
        assert_eq!(f(fr, "readout_s"), readout);
    }
    let mut checked = 0;
    for c in &corners {
        let k: usize = c["frame"].parse().unwrap();
        let v = f(c, "v");
        if c["visibility"] != "visible" {
            continue;
        }
        let t = f(&frames[k], "t");
        let row_start = f(&frames[k], "exposure_start_s") + v * readout / height;
        assert!((f(c, "t_s") - (row_start + e / 2.0)).abs() < 1e-6, "{c:?}");
        // log.csv's exact columns: the same corner.
        let i: usize = c["corner"].parse().unwrap();
        let side = if c["camera"] == "left" { "l" } else { "r" };
        assert_eq!(f(&log[k], "t"), t);
        assert!((f(&log[k], &format!("u{side}{i}_true")) - f(c, "u")).abs() < 1e-9);
        checked += 1;
    }
    assert!(checked >= 8 * frames.len() - 8, "{checked} corners checked");
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap();
    assert_eq!(summary["exposure"]["shutter"], "rolling");
    assert_eq!(summary["exposure"]["capture_time"], "used");
    assert!(summary["exposure"]["subframes_mean"].as_f64().unwrap() > 1.0);
    let _ = std::fs::remove_dir_all(&dir);
}
