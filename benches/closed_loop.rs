//! One closed-loop step on grasp-moving: both views rendered, vision, control, joints; no frame
//! writing. Also the same step on ideal features (no rendering) for the control-only cost.
use criterion::{criterion_group, criterion_main, Criterion};
use stereo_servo::render::{self, Renderer};
use stereo_servo::sim::run::Simulator;
use stereo_servo::sim::scenario::Scenario;

fn bench(c: &mut Criterion) {
    let mut renderer = Renderer::new(render::open(&render::AdapterChoice::from_env()).expect("an adapter"));
    eprintln!("renderer: {}", renderer.adapter());
    // The default predictor (world: the track's motion model refitted every frame) against the
    // paper's (rls), in the same run.
    for predictor in ["world", "rls"] {
        let set = ["duration_s=30000.0".to_string(), format!("controller.predictor=\"{predictor}\"")];
        let scenario = Scenario::load("track-circle", &set).unwrap();
        let mut sim = Simulator::new(scenario, Some(&mut renderer), false).unwrap();
        c.bench_function(&format!("closed-loop step (rendered stereo, vision, switched + {predictor})"), |b| {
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
