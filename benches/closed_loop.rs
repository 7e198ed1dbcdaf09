//! One closed-loop step on track-circle: both views rendered, vision, control, joints; no frame
//! writing. Rendering only the areas of interest (the default) against whole frames in the
//! same run; the world-track predictor (the default) against the paper's RLS; and the same step
//! on ideal features (no rendering) for the control-only cost; and the camera in time: an
//! instantaneous camera against an 8 ms exposure, global and rolling; and the sensor: the ideal
//! camera, a 4 ms global exposure of 8-bit gray levels (noise-free, and with σ = 1 gray level of
//! noise, about the EMVA sensor's on the face), and the machine-vision preset's 12-bit EMVA
//! sensor with the same exposure (the sensor's cost is its difference from those).
//!
//! Lavapipe's rasterizer threads are set as the CLI sets them (`LP_NUM_THREADS`: the cores
//! beyond two per simulation; none on a two-core machine), unless set already.
use criterion::{criterion_group, criterion_main, Criterion};
use stereo_servo::render::{self, Renderer};
use stereo_servo::scenario::Scenario;
use stereo_servo::sim::run::Simulator;

fn bench(c: &mut Criterion) {
    render::share_cores_with_lavapipe(1);
    let mut renderer = Renderer::new(render::open(&render::AdapterChoice::from_env()).expect("an adapter"));
    eprintln!("renderer: {}", renderer.adapter());
    for (predictor, areas) in [("world", true), ("world", false), ("rls", true)] {
        let set = ["duration_s=30000.0".to_string(), format!("controller.predictor=\"{predictor}\"")];
        let scenario = Scenario::load("track-circle", &set).unwrap();
        let mut sim = Simulator::new(scenario, Some(&mut renderer), false).unwrap();
        sim.set_areas_of_interest(areas);
        let frames = if areas { "areas of interest" } else { "whole frames" };
        c.bench_function(
            &format!("closed-loop step (rendered stereo, {frames}, vision, switched + {predictor})"),
            |b| b.iter(|| sim.step(None).unwrap().expect("running")),
        );
    }
    // The camera in time: the same step with an instantaneous camera, an 8 ms global exposure
    // and an 8 ms rolling exposure (20 ms readout), in one run.
    for (label, timing) in [
        ("instant", &[][..]),
        ("8 ms global exposure", &["camera.exposure_s=0.008"][..]),
        (
            "8 ms rolling exposure, 20 ms readout",
            &["camera.exposure_s=0.008", "camera.shutter=\"rolling\"", "camera.readout_s=0.02"][..],
        ),
    ] {
        let mut set = vec!["duration_s=30000.0".to_string()];
        set.extend(timing.iter().map(|s| s.to_string()));
        let scenario = Scenario::load("track-circle", &set).unwrap();
        let mut sim = Simulator::new(scenario, Some(&mut renderer), false).unwrap();
        c.bench_function(&format!("closed-loop step (camera in time: {label})"), |b| {
            b.iter(|| sim.step(None).unwrap().expect("running"))
        });
    }
    // The sensor: the same step with the ideal camera, the Gaussian 8-bit sensor over the
    // preset's 4 ms exposure, and the preset's EMVA sensor, in one run.
    for (label, camera) in [
        ("ideal camera", &[][..]),
        ("4 ms exposure, 8-bit Gaussian sensor", &["camera.exposure_s=0.004"][..]),
        // The EMVA sensor's noise is about one gray level on the face: the detector works
        // as hard on its images as on these.
        ("4 ms exposure, 8-bit Gaussian sensor, σ = 1", &["camera.exposure_s=0.004", "camera.noise_sigma=1"][..]),
        ("4 ms exposure, 12-bit EMVA sensor (machine-vision preset)", &["camera.preset=\"machine-vision\""][..]),
    ] {
        let mut set = vec!["duration_s=30000.0".to_string()];
        set.extend(camera.iter().map(|s| s.to_string()));
        let scenario = Scenario::load("track-circle", &set).unwrap();
        let mut sim = Simulator::new(scenario, Some(&mut renderer), false).unwrap();
        c.bench_function(&format!("closed-loop step (sensor: {label})"), |b| {
            b.iter(|| sim.step(None).unwrap().expect("running"))
        });
    }
    let ideal =
        Scenario::load("track-circle", &["duration_s=30000.0".into(), "vision.source=\"ideal\"".into()]).unwrap();
    let mut sim = Simulator::new(ideal, None, false).unwrap();
    c.bench_function("closed-loop step (ideal features)", |b| b.iter(|| sim.step(None).unwrap().expect("running")));
}

criterion_group!(benches, bench);
criterion_main!(benches);
