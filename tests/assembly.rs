//! Assembly: grasp the moving cube, carry it to the fixture, servo on the fixture's seat with the
//! same stereo cameras, put the cube down; the placement is checked here from the logged poses.
mod common;

use nalgebra::{UnitQuaternion, Vector3};
use stereo_servo::jobs::{self, Finished, SimulateOptions};
use stereo_servo::robot::urdf;
use stereo_servo::scenario::Scenario;
use stereo_servo::sim::run::Phase;

fn run(overrides: &[&str], renderer: Option<&mut stereo_servo::render::Renderer>) -> (Scenario, Finished) {
    let o: Vec<String> = overrides.iter().map(|s| s.to_string()).collect();
    let scenario = Scenario::load("assemble", &o).unwrap();
    let f = jobs::simulate(&scenario, renderer, SimulateOptions::default()).unwrap();
    (scenario, f)
}

/// The placement from the last logged poses: the cube's centre against the seat's (horizontal
/// distance, in the fixture's frame), its height, and its turn about the vertical modulo 90°.
fn placement_from_log(s: &Scenario, f: &Finished) -> (f64, f64, f64) {
    let last = f.records.last().unwrap();
    let fixture = last.world_from_fixture.expect("the fixture is logged");
    let rel = fixture.inverse() * last.world_from_cube;
    let size_f = s.fixture.as_ref().unwrap().size_m;
    let height = rel.translation.z - (size_f + s.cube.size_m) / 2.0;
    let x = rel.rotation * Vector3::x();
    let yaw = x.y.atan2(x.x).to_degrees();
    let yaw_mod = (yaw - (yaw / 90.0).round() * 90.0).abs();
    (rel.translation.x.hypot(rel.translation.y) * 1000.0, height, yaw_mod)
}

fn check_limits(f: &Finished, dt: f64) {
    let limits = urdf::prbt().limits();
    for w in f.records.windows(2) {
        for (i, l) in limits.iter().enumerate() {
            let (q, dq) = (w[1].q[i], w[1].dq[i]);
            assert!(q >= l.lower - 1e-9 && q <= l.upper + 1e-9, "joint {i} at {q} (t = {})", w[1].t);
            assert!(dq.abs() <= l.velocity + 1e-9, "joint {i} velocity {dq} (t = {})", w[1].t);
            assert!((dq - w[0].dq[i]).abs() <= l.acceleration * dt + 1e-9, "joint {i} acceleration (t = {})", w[1].t);
        }
    }
}

#[test]
fn the_assemble_scenario_puts_the_moving_cube_on_the_seat() {
    let Some(mut r) = common::gpu::renderer() else { return };
    let (s, f) = run(&[], Some(&mut r));
    let m = &f.summary;
    assert_eq!((m.controller.as_str(), m.predictor.as_str()), ("switched", "world"));
    assert!(m.result.grasped, "{:?}", m.events);
    assert!(m.result.placed, "{:?}", m.events);
    let (mm, deg) = (m.result.placement_position_error_mm.unwrap(), m.result.placement_orientation_error_deg.unwrap());
    assert!(mm <= 2.0 && deg <= 2.0, "placement {mm} mm, {deg}°");
    // The summary's placement is where the log says the cube lies on the seat.
    let (log_mm, height, log_deg) = placement_from_log(&s, &f);
    assert!((log_mm - mm).abs() < 1e-9 && (log_deg - deg).abs() < 1e-9, "{log_mm} vs {mm}, {log_deg} vs {deg}");
    assert!(height.abs() < 1e-12, "the cube rests on the seat: {height}");
    // The phases in their order, and the seat's features while placing.
    let mut phases: Vec<Phase> = f.records.iter().map(|r| r.phase).collect();
    phases.dedup();
    use Phase::*;
    assert_eq!(phases, [Servo, Approach, Lift, Transfer, Place, Insert, Retreat]);
    let placing: Vec<_> = f.records.iter().filter(|r| r.phase == Place).collect();
    assert!(!placing.is_empty());
    for r in &placing {
        // Measured seat corners against the exact projections of the fixture's top face.
        for i in 0..4 {
            for k in 0..4 {
                assert!(
                    (r.measured[i][k] - r.truth[i][k]).abs() < 0.5,
                    "t = {}: {:?} vs {:?}",
                    r.t,
                    r.measured,
                    r.truth
                );
            }
        }
    }
    // The arm stayed within its limits throughout, the transfer and the insertion included.
    check_limits(&f, s.dt);
    assert!(m.metrics.max_joint_velocity_deg_s.unwrap() <= 90.0 + 1e-6);
    // The outputs carry the fixture and the placement.
    let header = stereo_servo::record::log::csv_header();
    for c in ["phase", "fixture_x", "fixture_qz"] {
        assert!(header.split(',').any(|h| h == c), "{c}");
    }
    let json = serde_json::to_value(&f.summary).unwrap();
    for k in ["placed", "placement_position_error_mm", "placement_orientation_error_deg", "cycle_time_s", "grasped"] {
        assert!(json.get(k).is_some(), "{k}");
    }
    let cycle = m.result.cycle_time_s.unwrap();
    assert!(cycle > m.result.place_time_s.unwrap() && cycle < s.duration_s);
    eprintln!("placed {mm:.2} mm / {deg:.2}°, cycle {cycle:.2} s");
}

#[test]
fn a_fixture_on_a_conveyor_is_followed_to_the_seat() {
    // Ideal features (no renderer): the fixture moves 0.8 cm/s along the table (it must still be in
    // view when the arm arrives over where it started, about 11 s later).
    let (s, f) = run(&["vision.source=\"ideal\"", "fixture.motion={kind=\"linear\",velocity=[0.0,-0.008,0.0]}"], None);
    let m = &f.summary;
    assert!(m.result.placed, "{:?}", m.events);
    let (mm, height, deg) = placement_from_log(&s, &f);
    assert!(mm <= 2.0 && deg <= 2.0 && height.abs() < 1e-12, "{mm} mm, {deg}°");
    // The seat moved by then: the arm followed it, not its start.
    let start = s.world_from_fixture(0.0).unwrap().translation.vector;
    let end = f.records.last().unwrap().world_from_fixture.unwrap().translation.vector;
    assert!((end - start).norm() > 0.1, "{}", (end - start).norm());
    check_limits(&f, s.dt);
}

#[test]
fn bad_assemblies_are_clear_errors() {
    let e = Scenario::load("grasp-moving", &["task.kind=\"assemble\"".into()]).unwrap_err().to_string();
    assert!(e.contains("task.kind") && e.contains("[fixture]"), "{e}");
    let e = Scenario::load("assemble", &["fixture.position=[0.52, 0.02]".into()]).unwrap_err().to_string();
    assert!(e.contains("fixture.position") && e.contains("overlaps"), "{e}");
    let e = Scenario::load("assemble", &["robot.platform=\"free\"".into()]).unwrap_err().to_string();
    assert!(e.contains("robot.platform") && e.contains("needs the arm"), "{e}");
    let e = Scenario::load("assemble", &["fixture.tolerance_mm=0".into()]).unwrap_err().to_string();
    assert!(e.contains("fixture.tolerance_mm"), "{e}");
    let ideal = |o: &str| {
        let s = Scenario::load("assemble", &["vision.source=\"ideal\"".into(), o.into()]).unwrap();
        jobs::simulate(&s, None, SimulateOptions::default()).err().map(|e| e.to_string()).unwrap_or_default()
    };
    let e = ideal("fixture.position=[0.35, -0.30]");
    assert!(e.contains("fixture is in view at the start"), "{e}");
    let e = ideal("fixture.position=[0.55, 0.35]");
    assert!(e.contains("pre-place pose") && e.contains("closer to the arm"), "{e}");
    // A turn of the seat is taken up by the place servo.
    let s = Scenario::load("assemble", &["vision.source=\"ideal\"".into(), "fixture.yaw_deg=25".into()]).unwrap();
    let f = jobs::simulate(&s, None, SimulateOptions::default()).unwrap();
    assert!(f.summary.result.placed, "{:?}", f.summary.events);
    let q = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), 25f64.to_radians());
    assert!(f.records.last().unwrap().world_from_fixture.unwrap().rotation.angle_to(&q) < 1e-12);
}
