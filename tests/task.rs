//! The plan of a run and the task's phase machine on synthetic inputs, without a renderer: the
//! rig is put where a test wants it and the measurements are the exact projections.

use nalgebra::{Isometry3, Point3, Vector3};
use stereo_servo::scenario::Scenario;
use stereo_servo::sim::event::{Event, Face};
use stereo_servo::sim::plan::{cube_from_tcp, sight, Plan};
use stereo_servo::sim::run::{feature_error, Phase, SimError};
use stereo_servo::sim::task::{Context, Profile, SeenAt, Task};
use stereo_servo::vision::StereoMeasurement;

fn scenario(name: &str, set: &[&str]) -> Scenario {
    let set: Vec<String> = set.iter().map(|s| s.to_string()).collect();
    Scenario::load(name, &set).expect("a valid scenario")
}

/// The exact projections of a face of edge `size` at `world_from_object`, seen from the rig at
/// `world_from_rig`, as a measurement (corners outside an image missing).
fn measure(
    plan: &Plan,
    world_from_rig: &Isometry3<f64>,
    world_from_object: &Isometry3<f64>,
    size: f64,
) -> StereoMeasurement {
    let cameras_from_object = (world_from_rig * plan.model_rig_from_true_rig).inverse() * world_from_object;
    let corners = stereo_servo::sim::world::face_corners(size);
    let mut m = StereoMeasurement::default();
    for (i, s) in sight(&plan.true_rig, &cameras_from_object, &corners).iter().enumerate() {
        m.left[i] = s.in_view(&plan.true_rig, 0, 0.0);
        m.right[i] = s.in_view(&plan.true_rig, 1, 0.0);
    }
    m
}

fn row(m: &StereoMeasurement) -> [[f64; 4]; 4] {
    let mut r = [[f64::NAN; 4]; 4];
    for (row, (l, rr)) in r.iter_mut().zip(m.left.iter().zip(&m.right)) {
        if let (Some(l), Some(rr)) = (l, rr) {
            *row = [l.x, l.y, rr.x, rr.y];
        }
    }
    r
}

/// One step of the task with the rig at `world_from_rig` and measurement `m`.
fn step(
    task: &mut Task,
    sc: &Scenario,
    plan: &Plan,
    k: usize,
    world_from_rig: Isometry3<f64>,
    m: &StereoMeasurement,
) -> Phase {
    let t = k as f64 * sc.dt;
    let err_px = feature_error(&row(m), &task.goal_px());
    let cx = Context {
        sc,
        plan,
        step: k,
        t,
        world_from_model_rig: world_from_rig,
        rig_at_effect: world_from_rig,
        executed: Default::default(),
        turn_room: None,
        depth_true: [0.3; 4],
        err_px,
        can_grasp: plan.chain.is_some(),
        seen: SeenAt::now(t, world_from_rig),
    };
    task.control(&cx, m);
    task.phase()
}

/// Where the rig is when the closing motion is on its reference, `standoff` above the object.
fn on_reference(plan: &Plan, world_from_object: &Isometry3<f64>, standoff: f64, turn: f64) -> Isometry3<f64> {
    world_from_object * cube_from_tcp(standoff, turn) * plan.rig_from_tcp.inverse()
}

#[test]
fn the_goal_image_is_the_pinhole_view_from_the_pre_grasp_pose() {
    let sc = scenario("grasp-static", &["calibration.mount_translation_mm=[1.0, -2.0, 0.5]"]);
    let plan = Plan::new(&sc).unwrap();
    let world_from_cube = sc.world_from_cube(0.0);
    let world_from_rig = world_from_cube * plan.cube.object_from_rig_goal;
    let cam = sc.camera.intrinsics();
    let h = sc.cube.size_m / 2.0;
    let corners = [(-h, -h), (h, -h), (h, h), (-h, h)].map(|(x, y)| world_from_cube * Point3::new(x, y, h));
    for (i, c) in corners.iter().enumerate() {
        for (k, side) in [-0.5, 0.5].iter().enumerate() {
            let world_from_camera = world_from_rig
                * plan.model_rig_from_true_rig
                * Isometry3::translation(side * sc.camera.baseline_m, 0.0, 0.0);
            let p = world_from_camera.inverse() * c;
            let (u, v) = (cam.fx * p.x / p.z + cam.cx, cam.fy * p.y / p.z + cam.cy);
            assert!((plan.cube.goal_px[i][2 * k] - u).abs() < 1e-9, "corner {i} camera {k}: u");
            assert!((plan.cube.goal_px[i][2 * k + 1] - v).abs() < 1e-9, "corner {i} camera {k}: v");
        }
        // The tool centre point at the goal is `standoff` straight above the cube's centre.
        let tcp = world_from_rig * plan.rig_from_tcp;
        let above = tcp.translation.vector - world_from_cube.translation.vector;
        assert!((above - Vector3::new(0.0, 0.0, sc.task.standoff_m)).norm() < 1e-9);
        assert!((tcp.rotation * Vector3::z() + Vector3::z()).norm() < 1e-9, "the tool points down");
    }
    // The goal's depths are the triangulated ones: the top face's corners at the same depth.
    assert!(plan.cube.goal.depth.iter().all(|z| (z - plan.cube.goal.depth[0]).abs() < 1e-3));
}

#[test]
fn the_start_is_the_offset_from_the_pre_grasp_pose_on_the_same_arm_branch() {
    let sc = scenario("grasp-moving", &[]);
    let plan = Plan::new(&sc).unwrap();
    let chain = plan.chain.as_ref().unwrap();
    let fk = chain.forward_index(&plan.start_q, plan.rig_link);
    assert!((fk.translation.vector - plan.world_from_rig0.translation.vector).norm() < 1e-6);
    assert!(fk.rotation.angle_to(&plan.world_from_rig0.rotation) < 1e-6);
    let pre = sc.world_from_cube(0.0) * plan.cube.object_from_rig_goal;
    let offset = pre.inverse() * plan.world_from_rig0;
    assert!((offset.translation.vector - Vector3::from(sc.task.start_offset)).norm() < 1e-9);
    // An explicit start configuration is taken as it is.
    let q = "[0.1, 0.35, -1.5, 0.05, -1.2, 0.3]";
    let sc = scenario("grasp-static", &[&format!("robot.start_q={q}")]);
    let plan = Plan::new(&sc).unwrap();
    assert_eq!(plan.start_q, vec![0.1, 0.35, -1.5, 0.05, -1.2, 0.3]);
    // A free rig has no joints.
    let plan = Plan::new(&scenario("free-camera", &[])).unwrap();
    assert!(plan.chain.is_none());
    assert_eq!(plan.start_q, vec![0.0; 6]);
}

#[test]
fn a_plan_refuses_a_start_that_does_not_show_the_cube_or_shows_the_fixture() {
    let sc = scenario("grasp-static", &["task.start_offset=[0.25, 0.0, -0.05]"]);
    assert!(matches!(Plan::new(&sc), Err(SimError::NotInView { .. })), "{:?}", Plan::new(&sc).err());
    let sc = scenario("assemble", &["fixture.position=[0.56, 0.1]"]);
    let e = Plan::new(&sc).err().map(|e| e.to_string()).unwrap_or_default();
    assert!(e.contains("fixture is in view"), "{e}");
    let sc = scenario("grasp-static", &["cube.position=[1.6, 0.0]"]);
    assert!(matches!(Plan::new(&sc), Err(SimError::GoalUnreachable(_))));
}

/// Runs the cube's servo with the rig held at the pre-grasp pose, then the approach with the rig
/// on its reference; returns the task and the phase of every step.
fn grasp(sc: &Scenario, plan: &Plan) -> (Task, Vec<Phase>, usize) {
    let mut task = Task::new(sc, plan).unwrap();
    let cube = sc.world_from_cube(0.0);
    let pre = cube * plan.cube.object_from_rig_goal;
    let mut phases = Vec::new();
    let mut k = 0;
    while task.phase() == Phase::Servo && k < 1000 {
        phases.push(step(&mut task, sc, plan, k, pre, &measure(plan, &pre, &cube, sc.cube.size_m)));
        k += 1;
    }
    let k0 = k - 1;
    let profile = Profile::new(sc.task.standoff_m, sc.task.approach_speed, sc.task.closing_accel, sc.dt);
    while task.phase() == Phase::Approach && k < 1000 {
        let rig = on_reference(plan, &cube, profile.remaining(k - k0), plan.cube.turn);
        phases.push(step(&mut task, sc, plan, k, rig, &measure(plan, &rig, &cube, sc.cube.size_m)));
        k += 1;
    }
    (task, phases, k)
}

#[test]
fn servo_settles_then_approaches_grasps_and_lifts() {
    let sc = scenario("grasp-static", &[]);
    let plan = Plan::new(&sc).unwrap();
    let (mut task, phases, mut k) = grasp(&sc, &plan);
    // The error is zero from the first step: the approach starts once it has settled for
    // settle_s and then tracked for track_s.
    let settle_steps = (sc.task.settle_s / sc.dt).round() as usize;
    let track_steps = (sc.task.track_s / sc.dt).round() as usize;
    let servo_steps = settle_steps + track_steps - 1;
    assert_eq!(phases.iter().filter(|p| **p == Phase::Servo).count(), servo_steps);
    assert_eq!(task.outcome.result.approach_started_s, Some(servo_steps as f64 * sc.dt));
    // The closing motion takes its profile's frames (accelerating, at speed, braking), and the
    // gripper closes on the frame it ends.
    let approach = phases.iter().filter(|p| **p == Phase::Approach).count();
    let profile = Profile::new(sc.task.standoff_m, sc.task.approach_speed, sc.task.closing_accel, sc.dt);
    let nominal = sc.task.standoff_m / sc.task.approach_speed + sc.task.approach_speed / sc.task.closing_accel;
    assert_eq!(profile.steps, (nominal / sc.dt).ceil() as usize);
    assert_eq!(approach, profile.steps, "approach {approach} frames, profile {}", profile.steps);
    assert!(task.outcome.result.grasped, "{:?}", task.outcome.events);
    assert!(task.outcome.result.grasp_position_error_mm.unwrap() < 1e-3);
    // The lift rises lift_m and holds, then the run is done.
    let lift_start = task.outcome.result.grasp_time_s.unwrap();
    let grasp_pose = on_reference(&plan, &sc.world_from_cube(0.0), 0.0, plan.cube.turn);
    let mut lift_steps = 0;
    while task.phase() == Phase::Lift {
        step(&mut task, &sc, &plan, k, grasp_pose, &StereoMeasurement::default());
        k += 1;
        lift_steps += 1;
    }
    assert_eq!(task.phase(), Phase::Done);
    let lift_time = lift_steps as f64 * sc.dt;
    let nominal = sc.task.lift_m / sc.task.approach_speed + sc.task.lift_hold_s;
    assert!((lift_time - nominal).abs() < 0.5 * sc.dt, "lift {lift_time} s after {lift_start} s");
    let events: Vec<&Event> = task.outcome.events.iter().map(|(_, e)| e).collect();
    assert_eq!(events.len(), 4, "{events:?}");
    assert!(matches!(events[0], Event::Converged), "{events:?}");
    assert!(matches!(events[2], Event::Grasped { .. }) && matches!(events[3], Event::Lifted), "{events:?}");
    // The motion model the blind part of the approach used: the cube stood still.
    assert!(matches!(events[1], Event::CubeTrack { model, .. } if model == "constant"), "{:?}", events[1]);
    // As summary.json writes them.
    assert_eq!(events[3].to_string(), "lifted: done");
}

#[test]
fn an_error_above_the_threshold_restarts_the_settle_time() {
    let sc = scenario("grasp-static", &["task.track_s=0"]);
    let plan = Plan::new(&sc).unwrap();
    let mut task = Task::new(&sc, &plan).unwrap();
    let cube = sc.world_from_cube(0.0);
    let pre = cube * plan.cube.object_from_rig_goal;
    let exact = measure(&plan, &pre, &cube, sc.cube.size_m);
    let mut off = exact.clone();
    off.left[0] = off.left[0].map(|p| p + Vector3::new(2.5, 0.0, 0.0).xy());
    let mut k = 0;
    while task.phase() == Phase::Servo && k < 100 {
        let m = if k == 10 { &off } else { &exact };
        step(&mut task, &sc, &plan, k, pre, m);
        k += 1;
    }
    // Calm again from step 11 on: the approach starts settle_s / dt frames later.
    let settle_steps = (sc.task.settle_s / sc.dt).round() as usize;
    assert_eq!(k - 1, 11 + settle_steps - 1, "approach at step {}", k - 1);
}

#[test]
fn a_lost_target_is_an_event_and_the_arm_stops() {
    let sc = scenario("grasp-static", &[]);
    let plan = Plan::new(&sc).unwrap();
    let mut task = Task::new(&sc, &plan).unwrap();
    let cube = sc.world_from_cube(0.0);
    let start = plan.world_from_rig0;
    let seen = measure(&plan, &start, &cube, sc.cube.size_m);
    let max_lost = sc.controller.rls.max_lost_frames;
    for k in 0..5 {
        step(&mut task, &sc, &plan, k, start, &seen);
    }
    for k in 5..(5 + max_lost + 3) {
        step(&mut task, &sc, &plan, k, start, &StereoMeasurement::default());
    }
    assert_eq!(task.phase(), Phase::Servo);
    let lost = task.outcome.result.target_lost_s.expect("the target was lost");
    assert!(lost > 5.0 * sc.dt, "lost at {lost} s: the predictor bridges the first frames");
    step(&mut task, &sc, &plan, 40, start, &seen);
    let events: Vec<&Event> = task.outcome.events.iter().map(|(_, e)| e).collect();
    assert_eq!(events, [&Event::Lost { face: Face::Target }, &Event::Found { face: Face::Target }]);
    let texts: Vec<String> = events.iter().map(|e| e.to_string()).collect();
    assert_eq!(texts, ["target lost: the arm stops", "target found again: servoing resumes"]);
}

#[test]
fn an_assembly_runs_through_every_phase_to_the_seat() {
    let sc = scenario("assemble", &["cube.motion={ kind = \"static\" }"]);
    let plan = Plan::new(&sc).unwrap();
    let seat_plan = plan.seat.clone().expect("an assembly plans a seat");
    let (mut task, _, mut k) = grasp(&sc, &plan);
    assert!(task.outcome.result.grasped);
    let grasp_pose = on_reference(&plan, &sc.world_from_cube(0.0), 0.0, plan.cube.turn);
    while task.phase() == Phase::Lift {
        step(&mut task, &sc, &plan, k, grasp_pose, &StereoMeasurement::default());
        k += 1;
    }
    assert_eq!(task.phase(), Phase::Transfer);
    // Put over the place location, the transfer ends at once.
    let preplace = seat_plan.world_from_rig_preplace;
    step(&mut task, &sc, &plan, k, preplace, &StereoMeasurement::default());
    k += 1;
    assert_eq!(task.phase(), Phase::Place);
    let fixture = sc.world_from_fixture(0.0).unwrap();
    let size = sc.fixture.as_ref().unwrap().size_m;
    while task.phase() == Phase::Place && k < 2000 {
        step(&mut task, &sc, &plan, k, preplace, &measure(&plan, &preplace, &fixture, size));
        k += 1;
    }
    assert_eq!(task.phase(), Phase::Insert);
    let k0 = k - 1;
    let seat = fixture * seat_plan.fixture_from_seat;
    let f = sc.fixture.as_ref().unwrap();
    let profile = Profile::new(f.standoff_m, f.insert_speed, sc.task.closing_accel, sc.dt);
    while task.phase() == Phase::Insert && k < 2000 {
        let rig = on_reference(&plan, &seat, profile.remaining(k - k0), seat_plan.target.turn);
        step(&mut task, &sc, &plan, k, rig, &measure(&plan, &rig, &fixture, size));
        k += 1;
    }
    assert_eq!(task.phase(), Phase::Retreat);
    assert!(task.outcome.result.placed, "{:?}", task.outcome.events);
    assert!(task.outcome.result.placement_position_error_mm.unwrap() < 0.01);
    while task.phase() == Phase::Retreat && k < 3000 {
        step(&mut task, &sc, &plan, k, preplace, &StereoMeasurement::default());
        k += 1;
    }
    assert_eq!(task.phase(), Phase::Done);
    assert!(task.outcome.result.cycle_time_s.is_some());
    // The cube stays on the seat after the release.
    let on_seat = task.world_from_cube(&sc, &plan, k as f64 * sc.dt, &preplace);
    assert!((on_seat.translation.vector - seat.translation.vector).norm() < 1e-5);
}

#[test]
fn a_transfer_that_does_not_arrive_stops_after_its_timeout() {
    let sc = scenario("assemble", &["cube.motion={ kind = \"static\" }", "fixture.transfer_timeout_s=1.5"]);
    let plan = Plan::new(&sc).unwrap();
    let (mut task, _, mut k) = grasp(&sc, &plan);
    let grasp_pose = on_reference(&plan, &sc.world_from_cube(0.0), 0.0, plan.cube.turn);
    while task.phase() == Phase::Lift {
        step(&mut task, &sc, &plan, k, grasp_pose, &StereoMeasurement::default());
        k += 1;
    }
    let mut transfer_steps = 0;
    while task.phase() == Phase::Transfer && transfer_steps < 1000 {
        step(&mut task, &sc, &plan, k, grasp_pose, &StereoMeasurement::default());
        k += 1;
        transfer_steps += 1;
    }
    assert_eq!(task.phase(), Phase::Done);
    let limit = (1.5 / sc.dt).round() as usize;
    assert!(transfer_steps > limit && transfer_steps <= limit + 2, "{transfer_steps} steps");
    let last = &task.outcome.events.last().unwrap().1;
    assert_eq!(last, &Event::TransferTimedOut { timeout_s: 1.5 });
    assert!(last.to_string().contains("did not reach the place location in 1.5 s"), "{last}");
}

#[test]
fn the_controller_latency_is_set_in_one_place() {
    let e = Scenario::load("grasp-static", &["controller.latency_frames=2".into()]).unwrap_err().to_string();
    assert!(e.contains("controller.latency_frames") && e.contains("top-level `latency_frames`"), "{e}");
    let text = "name = \"x\"\n[controller]\nlatency_frames = 3\n";
    assert!(Scenario::parse(text, "x.toml", &[]).is_err());
}

#[test]
fn the_closing_profile_ends_on_a_frame_within_its_speed_and_acceleration() {
    for (distance, speed, accel, dt) in
        [(0.28, 0.25, 1.0, 0.02), (0.25, 0.1, 1.0, 0.02), (0.01, 0.25, 1.0, 0.02), (0.3, 0.2, 0.5, 1.0 / 30.0)]
    {
        let p = Profile::new(distance, speed, accel, dt);
        assert_eq!(p.remaining(0), distance);
        assert_eq!(p.remaining(p.steps), 0.0, "exactly zero on its last frame");
        assert!(p.remaining(p.steps - 1) > 0.0, "not over a frame early");
        let travelled: Vec<f64> = (0..=p.steps + 2).map(|n| p.travelled(n)).collect();
        for w in travelled.windows(3) {
            let (v0, v1) = ((w[1] - w[0]) / dt, (w[2] - w[1]) / dt);
            assert!(v0 >= -1e-12 && v0 <= speed + 1e-9, "speed {v0}");
            assert!((v1 - v0).abs() / dt <= accel * 1.0001 + 1e-9, "acceleration {}", (v1 - v0) / dt);
        }
        // At rest at both ends: the first and the last frame move at most a·dt²/2.
        assert!(travelled[1] <= 0.5 * accel * dt * dt * 1.0001);
        assert!(distance - travelled[p.steps - 1] <= 0.5 * accel * dt * dt * 1.0001);
    }
}

#[test]
fn the_grasp_fires_on_every_start_step() {
    // The servo settles at a different frame in each run (a large error for `late` frames
    // first): the gripper must close on the frame the closing profile ends, whatever the start.
    let sc = scenario("grasp-static", &["task.track_s=0.1"]);
    let plan = Plan::new(&sc).unwrap();
    let cube = sc.world_from_cube(0.0);
    let pre = cube * plan.cube.object_from_rig_goal;
    let exact = measure(&plan, &pre, &cube, sc.cube.size_m);
    let mut far = exact.clone();
    far.left[1] = far.left[1].map(|p| p + Vector3::new(0.0, 9.0, 0.0).xy());
    let profile = Profile::new(sc.task.standoff_m, sc.task.approach_speed, sc.task.closing_accel, sc.dt);
    let settle = (sc.task.settle_s / sc.dt).round() as usize;
    let track = (sc.task.track_s / sc.dt).round() as usize;
    for late in 0..60 {
        let mut task = Task::new(&sc, &plan).unwrap();
        let mut k = 0;
        while task.phase() == Phase::Servo && k < 500 {
            step(&mut task, &sc, &plan, k, pre, if k < late { &far } else { &exact });
            k += 1;
        }
        let k0 = k - 1;
        assert_eq!(k0, late + settle - 1 + track, "start {late}: the approach starts on its frame");
        while task.phase() == Phase::Approach && k < 1000 {
            let rig = on_reference(&plan, &cube, profile.remaining(k - k0), plan.cube.turn);
            step(&mut task, &sc, &plan, k, rig, &measure(&plan, &rig, &cube, sc.cube.size_m));
            k += 1;
        }
        assert_eq!(k - 1, k0 + profile.steps, "start {late}: the gripper closes as the profile ends");
        assert!(task.outcome.result.grasped, "start {late}: {:?}", task.outcome.events);
    }
}
