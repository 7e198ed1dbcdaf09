//! One closed-loop step on track-circle: both views rendered, vision, control, joints; no frame
//! writing. Rendering only the areas of interest (the default) against whole frames in the
//! same run; the world-track predictor (the default) against the paper's RLS; and the same step
//! on ideal features (no rendering) for the control-only cost.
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
    let ideal =
        Scenario::load("track-circle", &["duration_s=30000.0".into(), "vision.source=\"ideal\"".into()]).unwrap();
    let mut sim = Simulator::new(ideal, None, false).unwrap();
    c.bench_function("closed-loop step (ideal features)", |b| b.iter(|| sim.step(None).unwrap().expect("running")));
}

criterion_group!(benches, bench);
criterion_main!(benches);
