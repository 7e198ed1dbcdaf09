//! The sensor measured as EMVA 1288 measures a camera, with code of the test's own: the
//! photon-transfer method on a uniform patch of the simulator's images (the cube's white face,
//! lit evenly, filling a square of pixels), two frames per light level from dark to past
//! saturation; the spatial non-uniformities from the mean of many frames; vignetting on a flat
//! field against cos⁴; the detector on 12-bit images.

mod common;

use nalgebra::Vector6;
use stereo_servo::render::Renderer;
use stereo_servo::scenario::Scenario;
use stereo_servo::sim::run::Simulator;

/// The free rig straight above the static cube, at rest.
const BASE: [&str; 10] = [
    "camera.fx=1200",
    "camera.fy=1200",
    "camera.cy=32",
    "camera.baseline_m=0.02",
    "latency_frames=0",
    "duration_s=2",
    "cube.yaw_deg=0",
    "task.start_rotation_deg=[0,0,0]",
    "task.start_offset=[0,0,0]",
    "vision.source=\"pixels\"",
];

/// A sensor's figures, as the scenario keys set them.
#[derive(Clone, Copy, Debug)]
struct Figures {
    gain: f64,
    dark_noise: f64,
    full_well: f64,
    prnu: f64,
    dsnu: f64,
    dark_current: f64,
    black: f64,
    bits: u32,
}

impl Figures {
    fn keys(&self) -> Vec<String> {
        vec![
            "camera.sensor.model=\"emva\"".into(),
            format!("camera.sensor.gain_dn_per_e={}", self.gain),
            format!("camera.sensor.dark_noise_e={}", self.dark_noise),
            format!("camera.sensor.full_well_e={}", self.full_well),
            format!("camera.sensor.prnu={}", self.prnu),
            format!("camera.sensor.dsnu_e={}", self.dsnu),
            format!("camera.sensor.dark_current_e_s={}", self.dark_current),
            format!("camera.sensor.black_level_dn={}", self.black),
            format!("camera.sensor.bits={}", self.bits),
        ]
    }
}

/// `frames` consecutive left images (digital numbers) of the rig at rest under `illuminance_lux`
/// with exposure `exposure_s`: the patch's values, one Vec per frame, and the patch's side.
fn patch_frames(
    figures: &Figures,
    extra: &[String],
    seed: u64,
    illuminance_lux: f64,
    exposure_s: f64,
    frames: usize,
    renderer: &mut Renderer,
) -> Vec<Vec<f64>> {
    let mut overrides: Vec<String> = BASE.iter().map(|s| s.to_string()).collect();
    overrides.extend(figures.keys());
    overrides.extend(extra.iter().cloned());
    overrides.push(format!("scene.illuminance_lux={illuminance_lux}"));
    overrides.push(format!("seed={seed}"));
    overrides.push(format!("camera.exposure_s={exposure_s}"));
    let sc = Scenario::load("free-camera", &overrides).expect("the scenario loads");
    let mut sim = Simulator::new(sc, Some(renderer), false).expect("the run starts");
    let mut out = Vec::new();
    for _ in 0..frames {
        sim.step_commanded(Vector6::zeros(), None, None).expect("a step");
        let px = sim.snapshot().exact.px;
        let frame = sim.frame_now(false).expect("a frame").expect("rendered");
        let deep = frame.deep.as_ref().map(|d| d.left.clone());
        // A square of 44 % of the face's side clear of its edges and of its mark (the dark square
        // a quarter of the diagonal in from corner 0): centred 65 % of the way from corner 0 to
        // corner 2, in the left image.
        let at = |u: f64, v: f64, k: usize| {
            px[0][k] * (1.0 - u) * (1.0 - v) + px[1][k] * u * (1.0 - v) + px[2][k] * u * v + px[3][k] * (1.0 - u) * v
        };
        let (cu, cv) = (at(0.65, 0.65, 0), at(0.65, 0.65, 1));
        let side = (px[0][0] - px[1][0]).hypot(px[0][1] - px[1][1]);
        let half = (side * 0.22) as i64;
        assert!(half >= 40, "the face is {side:.0} px wide");
        let mut values = Vec::new();
        for y in (cv as i64 - half)..(cv as i64 + half) {
            for x in (cu as i64 - half)..(cu as i64 + half) {
                let v = match &deep {
                    Some(d) => d.get_pixel(x as u32, y as u32)[0] as f64,
                    None => frame.left.get_pixel(x as u32, y as u32)[0] as f64,
                };
                values.push(v);
            }
        }
        out.push(values);
    }
    out
}

fn mean(v: &[f64]) -> f64 {
    v.iter().sum::<f64>() / v.len() as f64
}

/// EMVA 1288's temporal statistics from two frames A and B of a uniform patch: the mean, and
/// the variance from their difference (σ²_y = Σ(A − B)² / 2N − (μ_A − μ_B)² / 2).
fn temporal(a: &[f64], b: &[f64]) -> (f64, f64) {
    let n = a.len() as f64;
    let d: f64 = a.iter().zip(b).map(|(x, y)| (x - y).powi(2)).sum::<f64>() / (2.0 * n);
    ((mean(a) + mean(b)) / 2.0, d - (mean(a) - mean(b)).powi(2) / 2.0)
}

/// The spatial variance of the mean of `frames` (L of them) of a patch, less the temporal
/// variance's share σ²_y / L (EMVA 1288's s²_y).
fn spatial(frames: &[Vec<f64>], temporal_var: f64) -> f64 {
    let l = frames.len() as f64;
    let n = frames[0].len();
    let avg: Vec<f64> = (0..n).map(|i| frames.iter().map(|f| f[i]).sum::<f64>() / l).collect();
    let m = mean(&avg);
    avg.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (n as f64 - 1.0) - temporal_var / l
}

/// What EMVA 1288's photon-transfer method finds: K, σ_d (e⁻), the saturation capacity (e⁻),
/// PRNU (relative), DSNU (e⁻); and the curve (μ_y − μ_dark, σ²_y − σ²_dark) per level.
struct Measured {
    gain: f64,
    dark_noise: f64,
    saturation: f64,
    prnu: f64,
    dsnu: f64,
    curve: Vec<(f64, f64)>,
}

fn photon_transfer(figures: &Figures, extra: &[String], renderer: &mut Renderer) -> Measured {
    let exposure = 0.01;
    let dark_lux = 1e-12;
    // Dark: the temporal noise from two frames, the DSNU from the mean of 16.
    // Each level's frames have noise of their own (as a camera's successive frames do): a
    // seed per level (the fixed patterns are then drawn anew too, from the same figures).
    let dark = patch_frames(figures, extra, 1, dark_lux, exposure, 16, renderer);
    let (mu_dark, var_dark) = temporal(&dark[0], &dark[1]);
    // Where the face saturates: electrons per lux from one bright level.
    let probe_lux = 100.0;
    let probe = patch_frames(figures, extra, 2, probe_lux, exposure, 1, renderer);
    let dn_per_lux = (mean(&probe[0]) - mu_dark) / probe_lux;
    let sat_lux = figures.full_well * figures.gain / dn_per_lux;
    // 24 levels up to 94 % of saturation, 40 more from there to 114 % (0.5 % apart).
    let levels: Vec<f64> = (1..=24)
        .map(|k| sat_lux * 0.94 * k as f64 / 24.0)
        .chain((1..=40).map(|k| sat_lux * (0.94 + 0.005 * k as f64)))
        .collect();
    let mut points = Vec::new();
    for (k, &lux) in levels.iter().enumerate() {
        let f = patch_frames(figures, extra, 100 + k as u64, lux, exposure, 2, renderer);
        let (mu, var) = temporal(&f[0], &f[1]);
        points.push((mu - mu_dark, var - var_dark, var));
    }
    // Saturation: the level of the largest variance.
    let top = points.iter().enumerate().max_by(|a, b| a.1 .2.total_cmp(&b.1 .2)).map(|(i, _)| i).unwrap();
    let mu_sat = points[top].0;
    // K: the slope through the origin of σ²_y − σ²_dark against μ_y − μ_dark up to 70 % of
    // saturation (EMVA 1288's fit range).
    let fit: Vec<&(f64, f64, f64)> = points.iter().filter(|p| p.0 <= 0.7 * mu_sat).collect();
    let gain = fit.iter().map(|p| p.0 * p.1).sum::<f64>() / fit.iter().map(|p| p.0 * p.0).sum::<f64>();
    let dark_noise = (var_dark - 1.0 / 12.0).sqrt() / gain;
    // PRNU from 16 frames at about half of saturation, DSNU from the dark ones.
    let half = patch_frames(figures, extra, 3, sat_lux * 0.5, exposure, 16, renderer);
    let (mu_half, var_half) = temporal(&half[0], &half[1]);
    let s2_dark = spatial(&dark, var_dark);
    let s2_half = spatial(&half, var_half);
    Measured {
        gain,
        dark_noise,
        saturation: mu_sat / gain,
        prnu: (s2_half - s2_dark).sqrt() / (mu_half - mu_dark),
        dsnu: s2_dark.sqrt() / gain,
        curve: points.iter().map(|p| (p.0, p.1)).collect(),
    }
}

fn check(figures: Figures, extra: &[String], name: &str) {
    let Some(mut renderer) = common::gpu::renderer() else { return };
    let m = photon_transfer(&figures, extra, &mut renderer);
    let dark_noise = (figures.dark_noise.powi(2) + figures.dark_current * 0.01).sqrt();
    eprintln!(
        "{name}: K {:.5} (set {}), σ_d {:.3} e⁻ (set {} e⁻, with the dark current's shot noise {dark_noise:.3}), \
         saturation {:.0} e⁻ (full well {}), PRNU {:.5} (set {}), DSNU {:.3} e⁻ (set {})",
        m.gain,
        figures.gain,
        m.dark_noise,
        figures.dark_noise,
        m.saturation,
        figures.full_well,
        m.prnu,
        figures.prnu,
        m.dsnu,
        figures.dsnu
    );
    for (figure, value) in [
        ("gain", m.gain),
        ("dark_noise_e", m.dark_noise),
        ("dark_noise_with_current_e", dark_noise),
        ("saturation_e", m.saturation),
        ("prnu", m.prnu),
        ("dsnu_e", m.dsnu),
    ] {
        common::measured(&format!("sensor.{name}.{figure}"), value);
    }
    // STEREO_SERVO_PTC_OUT=folder: the photon-transfer curve as CSV and as a plot.
    if let Ok(dir) = std::env::var("STEREO_SERVO_PTC_OUT") {
        let dir = std::path::Path::new(&dir);
        std::fs::create_dir_all(dir).unwrap();
        let rows: String = m.curve.iter().map(|(mu, var)| format!("{mu},{var}\n")).collect();
        let csv = "mean_minus_dark_dn,variance_minus_dark_dn2\n".to_string() + &rows;
        std::fs::write(dir.join(format!("ptc-{name}.csv")), csv).unwrap();
        use stereo_servo::record::plots::{xy_plot, XyPoint};
        let curve: Vec<XyPoint> = m.curve.iter().map(|&(mu, var)| XyPoint::new(mu, var)).collect();
        let top = m.curve.iter().map(|p| p.0).fold(0.0, f64::max);
        let fit: Vec<XyPoint> = [0.0, 0.7 * top].iter().map(|&x| XyPoint::new(x, m.gain * x)).collect();
        let series = vec![
            (format!("{name}: σ²_y − σ²_dark"), curve),
            (format!("K = {:.4} DN/e⁻ (fit to 70 % of saturation)", m.gain), fit),
        ];
        let title = format!("Photon transfer ({name}): saturation {:.0} e⁻", m.saturation);
        xy_plot(
            &dir.join(format!("ptc-{name}.png")),
            &title,
            "μ_y − μ_dark (DN)",
            "σ²_y − σ²_dark (DN²)",
            &series,
            None,
        )
        .unwrap();
    }
    assert!((m.gain / figures.gain - 1.0).abs() <= 0.02, "{name}: K {} vs {}", m.gain, figures.gain);
    assert!((m.dark_noise / dark_noise - 1.0).abs() <= 0.05, "{name}: σ_d {} vs {dark_noise}", m.dark_noise);
    assert!(
        (m.saturation / figures.full_well - 1.0).abs() <= 0.02,
        "{name}: saturation {} vs {}",
        m.saturation,
        figures.full_well
    );
    assert!((m.prnu / figures.prnu - 1.0).abs() <= 0.10, "{name}: PRNU {} vs {}", m.prnu, figures.prnu);
    assert!((m.dsnu / figures.dsnu - 1.0).abs() <= 0.10, "{name}: DSNU {} vs {}", m.dsnu, figures.dsnu);
}

#[test]
fn the_photon_transfer_method_finds_the_machine_vision_presets_figures() {
    // The preset's figures (assets/presets/machine-vision.toml), read from the preset itself.
    let sc = Scenario::load("free-camera", &["camera.preset=\"machine-vision\"".into()]).unwrap();
    let s = &sc.camera.sensor;
    let figures = Figures {
        gain: s.gain_dn_per_e,
        dark_noise: s.dark_noise_e,
        full_well: s.full_well_e,
        prnu: s.prnu,
        dsnu: s.dsnu_e,
        dark_current: s.dark_current_e_s,
        black: s.black_level_dn,
        bits: s.bits,
    };
    check(figures, &["camera.preset=\"machine-vision\"".into()], "machine-vision");
}

#[test]
fn the_photon_transfer_method_finds_other_figures() {
    let figures = Figures {
        gain: 0.3,
        dark_noise: 9.0,
        full_well: 11_000.0,
        prnu: 0.02,
        dsnu: 5.0,
        dark_current: 40.0,
        black: 60.0,
        bits: 12,
    };
    check(figures, &[], "other");
}

/// The left image's digital numbers with the free rig turned to look away from the table, at
/// the scene's background alone: a flat field. Only shot noise (no read noise, no patterns).
fn flat_field(vignetting: &str, renderer: &mut Renderer) -> stereo_servo::vision::Gray16Image {
    let mut overrides: Vec<String> = BASE.iter().map(|s| s.to_string()).collect();
    let clean = Figures {
        gain: 0.1,
        dark_noise: 0.0,
        full_well: 40_000.0,
        prnu: 0.0,
        dsnu: 0.0,
        dark_current: 0.0,
        black: 0.0,
        bits: 12,
    };
    overrides.extend(clean.keys());
    overrides.extend([
        "camera.fx=600".into(),
        "camera.fy=600".into(),
        "camera.cy=240".into(),
        "camera.exposure_s=0.01".into(),
        "scene.illuminance_lux=6000".into(),
        "duration_s=5".into(),
        format!("camera.vignetting={vignetting}"),
    ]);
    let sc = Scenario::load("free-camera", &overrides).expect("the scenario loads");
    let mut sim = Simulator::new(sc, Some(renderer), false).expect("the run starts");
    // Half a turn about the cameras' x axis: they look up, away from the table.
    let steps = 100;
    let rate = std::f64::consts::PI / (steps as f64 * 0.02);
    for _ in 0..steps {
        sim.step_commanded(Vector6::new(0.0, 0.0, 0.0, rate, 0.0, 0.0), None, None).expect("a step");
    }
    for _ in 0..3 {
        sim.step_commanded(Vector6::zeros(), None, None).expect("a step");
    }
    let frame = sim.frame_now(false).expect("a frame").expect("rendered");
    frame.deep.as_ref().expect("12-bit frames").left.clone()
}

#[test]
fn vignetting_darkens_a_flat_field_as_its_formula_says() {
    let Some(mut renderer) = common::gpu::renderer() else { return };
    let flat = flat_field("\"none\"", &mut renderer);
    let (w, h) = flat.dimensions();
    let values: Vec<f64> = flat.pixels().map(|p| p[0] as f64).collect();
    let m = mean(&values);
    let sd = (values.iter().map(|v| (v - m).powi(2)).sum::<f64>() / values.len() as f64).sqrt();
    // A flat field: shot noise alone (σ = √(K·μ) DN).
    assert!(m > 1000.0 && sd < 1.2 * (0.1 * m).sqrt(), "mean {m} DN, σ {sd} DN: not a flat field");
    let (fx, cx, cy) = (600.0, 319.5, 239.5);
    for (name, key, formula) in [
        ("cos4", "\"cos4\"", Box::new(|r2: f64| 1.0 / (1.0 + r2).powi(2)) as Box<dyn Fn(f64) -> f64>),
        (
            "polynomial",
            "{ polynomial = [-0.35, 0.08, -0.01] }",
            Box::new(|r2: f64| 1.0 - 0.35 * r2 + 0.08 * r2 * r2 - 0.01 * r2 * r2 * r2),
        ),
    ] {
        let dark = flat_field(key, &mut renderer);
        // 16 × 16 blocks: their mean against the formula's mean over the block, each relative
        // to the flat field's (its shot noise averages to 0.03 %).
        let mut worst: f64 = 0.0;
        for by in 0..h / 16 {
            for bx in 0..w / 16 {
                let (mut a, mut b, mut f) = (0.0, 0.0, 0.0);
                for y in by * 16..by * 16 + 16 {
                    for x in bx * 16..bx * 16 + 16 {
                        a += dark.get_pixel(x, y)[0] as f64;
                        b += flat.get_pixel(x, y)[0] as f64;
                        let r2 = ((x as f64 - cx) / fx).powi(2) + ((y as f64 - cy) / fx).powi(2);
                        f += formula(r2);
                    }
                }
                worst = worst.max((a / b / (f / 256.0) - 1.0).abs());
            }
        }
        eprintln!("{name}: the largest block's error against the formula {:.3} %", 100.0 * worst);
        common::measured(&format!("sensor.vignetting_{name}_percent"), 100.0 * worst);
        assert!(worst <= 0.005, "{name}: {worst}");
    }
}

/// The detector on a 12-bit sensor's images: every corner found, within a few hundredths of a
/// pixel of the truth, the sub-pixel stage reading the digital numbers.
#[test]
fn the_detector_works_on_12_bit_images() {
    let Some(mut renderer) = common::gpu::renderer() else { return };
    let overrides = ["camera.preset=\"machine-vision\"".to_string(), "duration_s=1.5".into()];
    let sc = Scenario::load("grasp-static", &overrides).expect("the scenario loads");
    let mut sim = Simulator::new(sc, Some(&mut renderer), false).expect("the run starts");
    let frame = sim.frame_now(false).expect("a frame").expect("rendered");
    let deep = frame.deep.as_ref().expect("the frames carry 12-bit digital numbers");
    assert_eq!(deep.bits, 12);
    assert!(deep.left.pixels().any(|p| p[0] > 255), "the digital numbers go past 8 bits");
    let (mut sq, mut n, mut missing) = (0.0, 0, 0);
    while let Some(record) = sim.step(None).expect("a step") {
        for (m, t) in record.measured.iter().zip(&record.truth) {
            if m[0].is_nan() {
                missing += 1;
                continue;
            }
            for k in 0..4 {
                sq += (m[k] - t[k]).powi(2);
                n += 1;
            }
        }
    }
    let rms = (sq / n as f64).sqrt();
    eprintln!("12 bit: {n} coordinates, RMS {rms:.4} px from the truth, {missing} corners missed");
    common::measured("sensor.detector_12_bit_rms_px", rms);
    assert!(missing == 0 && n > 200, "{missing} corners missed");
    assert!(rms < 0.05, "RMS {rms} px");
}

/// The left image (8-bit) and the snapshot of the rig straight above the cube, 1200 px focal
/// length (the table's checker lines then cross the image), with `extra` keys.
fn above(extra: &[&str], renderer: &mut Renderer) -> (stereo_servo::sim::run::Snapshot, image::GrayImage) {
    let mut overrides: Vec<String> = BASE.iter().map(|s| s.to_string()).collect();
    overrides.extend(extra.iter().map(|s| s.to_string()));
    let sc = Scenario::load("free-camera", &overrides).expect("the scenario loads");
    let mut sim = Simulator::new(sc, Some(renderer), false).expect("the run starts");
    sim.step_commanded(Vector6::zeros(), None, None).expect("a step");
    let snap = sim.snapshot();
    let image = sim.frame_now(false).expect("a frame").expect("rendered").left.clone();
    (snap, image)
}

/// The variance (px²) of a row's line spread (the absolute differences along the row) over
/// `x0..=x1`, and whether both ends of the window are flat in `img`.
fn spread(img: &image::GrayImage, row: u32, x0: u32, x1: u32) -> (f64, bool) {
    let v: Vec<f64> = (x0..=x1).map(|x| img.get_pixel(x, row)[0] as f64).collect();
    let d: Vec<(f64, f64)> = v.windows(2).enumerate().map(|(k, w)| (k as f64 + 0.5, (w[1] - w[0]).abs())).collect();
    let mass: f64 = d.iter().map(|p| p.1).sum();
    let mean = d.iter().map(|p| p.0 * p.1).sum::<f64>() / mass;
    let var = d.iter().map(|p| (p.0 - mean).powi(2) * p.1).sum::<f64>() / mass;
    let flat = |a: &[f64]| a.windows(2).all(|w| (w[1] - w[0]).abs() <= 1.0);
    (var, flat(&v[..3]) && flat(&v[v.len() - 3..]))
}

#[test]
fn defocus_blurs_an_edge_by_the_thin_lens_circle_of_confusion() {
    let Some(mut renderer) = common::gpu::renderer() else { return };
    let (snap, sharp) = above(&[], &mut renderer);
    // The table's depth along the optical axis, from the camera's pose: the rig looks straight
    // down, so every table pixel has the same (checked).
    let camera = snap.world_from_cameras[0];
    let table_z = snap.world_from_cube.translation.z - 0.025;
    let axis = camera.rotation * nalgebra::Vector3::z();
    assert!(axis.z < -0.9999, "the camera looks straight down: {axis:?}");
    let depth = (camera.translation.z - table_z) / -axis.z;
    common::measured("sensor.defocus_table_depth_m", depth);
    for (focus, f_number) in [(1.0, 1.4), (0.15, 2.0), (0.6, 1.4)] {
        // The thin lens (f = fx · pitch, aperture f/N): c = A · f/(s − f) · |z − s|/z.
        let (pitch, fx) = (5.86e-6, 1200.0);
        let f = fx * pitch;
        let coc_m = f / f_number * f / (focus - f) * (depth - focus).abs() / depth;
        let radius = 0.5 * coc_m / pitch;
        let keys = [format!("camera.focus_distance_m={focus}"), format!("camera.f_number={f_number}")];
        let keys: Vec<&str> = keys.iter().map(|s| s.as_str()).collect();
        let (_, blurred) = above(&keys, &mut renderer);
        // The table's vertical checker edges on rows clear of the cube and of the horizontal
        // lines: the line spread's variance grows by R²/4 for a disc of radius R.
        let half = (radius + 8.0).ceil() as u32;
        let (mut added, mut n) = (0.0, 0);
        for row in 60..120u32 {
            for x in half..sharp.width() - half - 1 {
                let step = (sharp.get_pixel(x + 1, row)[0] as i32 - sharp.get_pixel(x, row)[0] as i32).abs();
                let left_flat = (x - 3..x).all(|k| sharp.get_pixel(k, row)[0] == sharp.get_pixel(x - 3, row)[0]);
                if step < 10 || !left_flat {
                    continue;
                }
                let (vs, ok_s) = spread(&sharp, row, x - half, x + half);
                let (vb, ok_b) = spread(&blurred, row, x - half, x + half);
                if ok_s && ok_b {
                    added += vb - vs;
                    n += 1;
                }
            }
        }
        assert!(n >= 60, "{n} edge profiles");
        let measured = 2.0 * (added / n as f64).sqrt();
        eprintln!(
            "focus {focus} m, f/{f_number}, table at {depth:.4} m: blur radius {measured:.3} px, thin lens {radius:.3} px \
             ({n} profiles)"
        );
        assert!((measured - radius).abs() <= 0.3, "radius {measured} px against {radius} px");
        common::measured(&format!("sensor.defocus_{focus}m_f{f_number}_px"), measured);
        common::measured(&format!("sensor.thin_lens_{focus}m_f{f_number}_px"), radius);
    }
}

#[test]
fn jpeg_compression_leaves_its_8_by_8_blocks_in_the_image_the_vision_sees() {
    let Some(mut renderer) = common::gpu::renderer() else { return };
    let noise = "camera.noise_sigma=3";
    let (_, raw) = above(&[noise], &mut renderer);
    let (_, jpeg) = above(&[noise, "camera.jpeg_quality=10"], &mut renderer);
    // Blockiness: the mean step across the columns where 8 × 8 blocks meet, against the mean
    // step between columns inside the blocks.
    let blockiness = |img: &image::GrayImage| {
        let (mut edge, mut inner, mut ne, mut ni) = (0.0, 0.0, 0, 0);
        for y in 0..img.height() {
            for x in 0..img.width() - 1 {
                let d = (img.get_pixel(x + 1, y)[0] as f64 - img.get_pixel(x, y)[0] as f64).abs();
                if x % 8 == 7 {
                    edge += d;
                    ne += 1;
                } else {
                    inner += d;
                    ni += 1;
                }
            }
        }
        (edge / ne as f64) / (inner / ni as f64)
    };
    let (b_raw, b_jpeg) = (blockiness(&raw), blockiness(&jpeg));
    let mean_diff =
        raw.pixels().zip(jpeg.pixels()).map(|(a, b)| (a[0] as f64 - b[0] as f64).abs()).sum::<f64>() / raw.len() as f64;
    eprintln!("blockiness {b_raw:.3} raw, {b_jpeg:.3} at quality 10; mean difference {mean_diff:.2} gray levels");
    common::measured("sensor.blockiness_raw", b_raw);
    common::measured("sensor.blockiness_jpeg_10", b_jpeg);
    assert!((b_raw - 1.0).abs() < 0.05 && b_jpeg > 1.3, "blockiness {b_raw} → {b_jpeg}");
    assert!(mean_diff > 0.5 && mean_diff < 8.0, "{mean_diff}");
}

#[test]
fn presets_are_defaults_a_scenario_overrides_and_bad_sensor_keys_are_errors() {
    let mv = Scenario::load("grasp-moving", &["camera.preset=\"machine-vision\"".into()]).unwrap();
    assert_eq!(mv.camera.sensor.bits, 12);
    assert_eq!(mv.camera.exposure_s, 0.004);
    let mine =
        Scenario::load("grasp-moving", &["camera.preset=\"machine-vision\"".into(), "camera.exposure_s=0.002".into()])
            .unwrap();
    assert_eq!((mine.camera.exposure_s, mine.camera.sensor.bits), (0.002, 12));
    let rc = Scenario::load("grasp-moving", &["camera.preset=\"rolling-cmos\"".into()]).unwrap();
    assert_eq!((rc.camera.sensor.bits, rc.camera.jpeg_quality), (8, Some(85)));
    assert_eq!(rc.camera.shutter, stereo_servo::camera::Shutter::Rolling);
    let ideal = Scenario::load("grasp-moving", &["camera.preset=\"ideal\"".into()]).unwrap();
    assert_eq!(ideal.camera.sensor, Scenario::load("grasp-moving", &[]).unwrap().camera.sensor);
    for (keys, says) in [
        (vec!["camera.preset=\"cinema\""], "camera.preset"),
        (vec!["camera.sensor.model=\"emva\""], "camera.exposure_s"),
        (vec!["camera.preset=\"machine-vision\"", "camera.sensor.bits=11"], "camera.sensor.bits"),
        (vec!["camera.preset=\"machine-vision\"", "camera.noise_sigma=2"], "camera.noise_sigma"),
        (vec!["camera.preset=\"machine-vision\"", "camera.jpeg_quality=80"], "camera.jpeg_quality"),
        (vec!["camera.auto_exposure={ target_dn = 100, max_exposure_s = 0.01 }"], "camera.auto_exposure"),
        (vec!["camera.vignetting={ polynomial = [-9.0, 0.0, 0.0] }"], "camera.vignetting"),
        (vec!["camera.focus_distance_m=0.001"], "camera.focus_distance_m"),
    ] {
        let keys: Vec<String> = keys.iter().map(|s| s.to_string()).collect();
        let e = Scenario::load("grasp-moving", &keys).expect_err("an error").to_string();
        assert!(e.contains(says), "{keys:?}: {e}");
    }
}
