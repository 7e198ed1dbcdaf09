//! The closed loop: every built-in scenario in a short version, the output contract of the README's "Outputs",
//! determinism, and the grasp task itself.
mod common;

use stereo_servo::jobs::{self, SimulateOptions};
use stereo_servo::record::{log, summary};
use stereo_servo::render::Renderer;
use stereo_servo::scenario::{Scenario, BUILT_IN};

/// The metrics of summary.json, in the order of compare.csv's columns.
const METRIC_KEYS: [&str; 27] = [
    "outcome",
    "converged",
    "convergence_time_s",
    "max_tracking_error_px",
    "rms_tracking_error_px",
    "max_retreat_m",
    "path_length_m",
    "max_joint_velocity_deg_s",
    "final_feature_error_px",
    "vision_rms_error_px",
    "vision_rms_error_servo_px",
    "vision_rms_error_approach_px",
    "vision_rms_error_place_px",
    "detection_rate",
    "grasped",
    "grasp_position_error_mm",
    "grasp_orientation_error_deg",
    "grasp_time_s",
    "target_lost_s",
    "placed",
    "placement_position_error_mm",
    "placement_orientation_error_deg",
    "cycle_time_s",
    "steps",
    "sim_time_s",
    "loop_rate_hz",
    "renderer",
];

fn run(name: &str, overrides: &[&str], renderer: Option<&mut Renderer>) -> jobs::Finished {
    let overrides: Vec<String> = overrides.iter().map(|s| s.to_string()).collect();
    let scenario = Scenario::load(name, &overrides).unwrap();
    jobs::simulate(&scenario, renderer, SimulateOptions::default()).unwrap()
}

#[test]
fn every_built_in_scenario_parses_and_runs_a_short_version() {
    let Some(mut r) = common::gpu::renderer() else { return };
    for (name, _) in BUILT_IN {
        let f = run(name, &["duration_s=0.3"], Some(&mut r));
        assert_eq!(f.records.len(), 15, "{name}");
        assert_eq!(f.summary.scenario, *name);
        // It servos: the controller commands the rig, and the rig moves.
        let (first, last) = (&f.records[0], &f.records[f.records.len() - 1]);
        let moved = first.world_from_true_rig.inverse() * last.world_from_true_rig;
        let (shift, turn) = (moved.translation.vector.norm(), moved.rotation.angle());
        assert!(f.records.iter().any(|r| r.twist.norm() > 1e-4), "{name}: no motion commanded");
        assert!(shift > 1e-4 || turn > 1e-3, "{name}: the rig moved {shift} m and turned {turn} rad in 0.3 s");
        assert!(f.summary.renderer.contains('('), "the summary names the adapter and backend");
        assert!(
            f.summary.metrics.vision_rms_error_px.unwrap() < 0.3,
            "{name}: vision RMS {:?}",
            f.summary.metrics.vision_rms_error_px
        );
    }
}

#[test]
fn log_csv_and_summary_json_follow_the_output_contract() {
    let f = run("grasp-moving", &["duration_s=0.5", "vision.source=\"ideal\""], None);
    let dir = std::env::temp_dir().join(format!("stereo-servo-contract-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    jobs::write_outputs(&dir, &f).unwrap();
    let csv = std::fs::read_to_string(dir.join("log.csv")).unwrap();
    let mut lines = csv.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let mut required: Vec<String> = ["t", "stage"].map(String::from).to_vec();
    required.extend((1..=6).map(|i| format!("q{i}")));
    required.extend((1..=6).map(|i| format!("dq{i}")));
    for frame in ["flange", "rig", "cube"] {
        for c in ["x", "y", "z", "qw", "qx", "qy", "qz"] {
            required.push(format!("{frame}_{c}"));
        }
    }
    for i in 0..4 {
        for c in ["ul", "vl", "ur", "vr"] {
            required.push(format!("{c}{i}"));
            required.push(format!("{c}{i}_true"));
        }
        required.push(format!("z{i}"));
        required.push(format!("z{i}_true"));
    }
    required.extend(["err_px", "cond", "vx", "vy", "vz", "wx", "wy", "wz"].map(String::from));
    for col in &required {
        assert!(header.contains(&col.as_str()), "log.csv lacks column {col}");
    }
    let rows: Vec<Vec<&str>> = lines.map(|l| l.split(',').collect()).collect();
    assert_eq!(rows.len(), 25);
    let col = |name: &str| header.iter().position(|h| *h == name).unwrap();
    for row in &rows {
        assert_eq!(row.len(), header.len());
        // Unit quaternions, and exact projections of the true corners beside the measurements.
        let q: Vec<f64> =
            ["rig_qw", "rig_qx", "rig_qy", "rig_qz"].iter().map(|c| row[col(c)].parse().unwrap()).collect();
        assert!((q.iter().map(|v| v * v).sum::<f64>() - 1.0).abs() < 1e-9);
        let measured: f64 = row[col("ul0")].parse().unwrap();
        let truth: f64 = row[col("ul0_true")].parse().unwrap();
        assert!((measured - truth).abs() < 1e-9, "ideal features without noise equal the truth");
    }
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap();
    let keys = ["scenario", "controller", "predictor", "wall_time_s", "camera", "baseline_m", "cube_size_m", "seed"];
    for key in keys.into_iter().chain(METRIC_KEYS) {
        assert!(json.get(key).is_some(), "summary.json lacks {key}");
    }
    for key in ["width", "height", "fx", "fy", "cx", "cy"] {
        assert!(json["camera"].get(key).is_some(), "summary.json camera lacks {key}");
    }
    assert_eq!(json["steps"], 25);
    assert!(json["outcome"].is_string(), "{}", json["outcome"]);
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn metrics_follow_their_definitions() {
    let f = run("grasp-static", &["vision.source=\"ideal\""], None);
    let sc = Scenario::load("grasp-static", &[]).unwrap();
    let m = summary::metrics(&sc, &f.records);
    let servo: Vec<_> = f.records.iter().filter(|r| r.phase == stereo_servo::sim::run::Phase::Servo).collect();
    let tc = m.convergence_time_s.expect("converges");
    // Independently: every servo step from tc on is within 2 px, the one before it is not.
    assert!(servo.iter().filter(|r| r.t >= tc).all(|r| r.err_px <= 2.0));
    let before = servo.iter().rfind(|r| r.t < tc).unwrap();
    assert!(!(before.err_px <= 2.0));
    let max_dq = f.records.iter().flat_map(|r| r.dq).map(|v| v.abs()).fold(0.0, f64::max).to_degrees();
    assert!((m.max_joint_velocity_deg_s.unwrap() - max_dq).abs() < 1e-9);
}

#[test]
fn same_scenario_seed_and_backend_give_a_byte_identical_log() {
    let Some(mut r) = common::gpu::renderer() else { return };
    let overrides = ["duration_s=0.6", "camera.noise_sigma=4.0"];
    let a = log::csv(&run("grasp-moving", &overrides, Some(&mut r)).records);
    let b = log::csv(&run("grasp-moving", &overrides, Some(&mut r)).records);
    assert!(a == b, "two runs differ");
    // The second run drew on the first run's views, given back when it ended.
    assert_eq!(r.allocated_views(), 2);
    let c =
        log::csv(&run("grasp-moving", &["duration_s=0.6", "camera.noise_sigma=4.0", "seed=2"], Some(&mut r)).records);
    assert!(a != c, "another seed gives other noise");
}

/// Rendering the next frame ahead (while this frame's vision runs) changes nothing: the log of
/// an assembly — whose grasp, lift and transfer make some foreseen frames wrong, to be rendered
/// afresh — is byte-identical with it off.
#[test]
fn rendering_the_next_frame_ahead_gives_the_same_log() {
    let Some(mut r) = common::gpu::renderer() else { return };
    let scenario = Scenario::load("assemble", &["camera.noise_sigma=2.0".into()]).unwrap();
    let mut logs = Vec::new();
    for ahead in [true, false] {
        let mut sim = stereo_servo::sim::run::Simulator::new(scenario.clone(), Some(&mut r), false).unwrap();
        sim.set_render_ahead(ahead);
        let mut records = Vec::new();
        while let Some(rec) = sim.step(None).unwrap() {
            records.push(rec);
        }
        assert!(records.iter().any(|r| r.phase == stereo_servo::sim::run::Phase::Place), "reaches the place phase");
        logs.push(log::csv(&records));
    }
    assert!(logs[0] == logs[1], "the logs differ");
}

/// Rendering only the areas of interest (the default) changes nothing: the logs of a moving
/// cube under noise, a face occluded in part (its trackers lose it: whole frames), and a
/// target leaving the view are byte-identical with every frame rendered whole, with the
/// render ahead on and off. While tracking, nearly every frame renders windows, a small part
/// of the image.
#[test]
fn areas_of_interest_give_the_same_log_as_whole_frames() {
    let Some(mut r) = common::gpu::renderer() else { return };
    let full_area = 640.0 * 480.0;
    for (name, overrides) in [
        ("grasp-moving", vec!["camera.noise_sigma=4.0"]),
        ("fault-occlusion", vec![]),
        ("fault-leave-view", vec!["duration_s=3.0"]),
    ] {
        let overrides: Vec<String> = overrides.iter().map(|s| s.to_string()).collect();
        let scenario = Scenario::load(name, &overrides).unwrap();
        let mut logs = Vec::new();
        for (aoi, ahead) in [(false, true), (true, true), (true, false)] {
            let mut sim = stereo_servo::sim::run::Simulator::new(scenario.clone(), Some(&mut r), false).unwrap();
            sim.set_areas_of_interest(aoi);
            sim.set_render_ahead(ahead);
            let mut records = Vec::new();
            while let Some(rec) = sim.step(None).unwrap() {
                records.push(rec);
            }
            let stats = sim.capture_stats();
            let share = stats.windowed as f64 / stats.frames as f64;
            let pixels = stats.pixels as f64 / stats.frames as f64 / full_area;
            eprintln!("{name}, areas of interest {aoi}, ahead {ahead}: {stats:?}: {share:.2} windowed, {pixels:.3} of the pixels");
            if aoi {
                // (The target leaving the view is lost for the last third of its run.)
                let (least, most) = if name == "fault-leave-view" { (0.5, 0.5) } else { (0.8, 0.3) };
                assert!(
                    share >= least && pixels < most,
                    "{name}: {share:.2} of the frames windowed, {pixels:.3} of the pixels"
                );
            } else {
                assert_eq!(stats.windowed, 0);
            }
            logs.push(log::csv(&records));
        }
        assert!(logs[0] == logs[1], "{name}: the logs with and without areas of interest differ");
        assert!(logs[1] == logs[2], "{name}: the logs with and without the render ahead differ");
    }
}

#[test]
fn switched_stereo_with_prediction_tracks_and_grasps_the_moving_cube_on_rendered_pixels() {
    let Some(mut r) = common::gpu::renderer() else { return };
    let f = run("grasp-moving", &[], Some(&mut r));
    let s = &f.summary;
    assert!(s.metrics.convergence_time_s.unwrap() <= 3.0, "converged at {:?}", s.metrics.convergence_time_s);
    assert!(s.result.grasped, "{:?}", s.events.iter().map(|e| &e.what).collect::<Vec<_>>());
    assert!(s.result.grasp_position_error_mm.unwrap() <= 5.0 && s.result.grasp_orientation_error_deg.unwrap() <= 3.0);
    assert!(s.metrics.max_joint_velocity_deg_s.unwrap() <= 90.0);
    // The start is no small correction: at least 15 cm and 30° from the pre-grasp pose.
    let first = &f.records[0];
    let approach = f.records.iter().find(|r| r.phase != stereo_servo::sim::run::Phase::Servo).unwrap();
    let rel = first.world_from_true_rig.inverse() * approach.world_from_true_rig;
    assert!(rel.translation.vector.norm() >= 0.15, "{}", rel.translation.vector.norm());
    assert!(rel.rotation.angle().to_degrees() >= 30.0);
}

#[test]
fn rotate_180_is_solved_by_the_switched_controller_and_not_by_classic_mono_ibvs() {
    let switched = run("rotate-180", &["vision.source=\"ideal\""], None);
    assert!(switched.summary.metrics.converged);
    assert!(switched.summary.metrics.final_feature_error_px.unwrap() < 1.0);
    let mono = run(
        "rotate-180",
        &["vision.source=\"ideal\"", "controller.kind=\"mono\"", "controller.predictor=\"none\""],
        None,
    );
    assert!(!mono.summary.metrics.converged);
}

#[test]
fn joint_limits_hold_in_every_closed_loop_step() {
    let prbt = stereo_servo::robot::urdf::prbt();
    let limits = prbt.limits();
    for name in ["grasp-moving", "grasp-static", "rotate-180", "track-circle"] {
        let f = run(name, &["vision.source=\"ideal\""], None);
        let dt = 0.02;
        for w in f.records.windows(2) {
            for i in 0..6 {
                assert!(w[1].dq[i].abs() <= limits[i].velocity + 1e-9, "{name}: joint {i} at {}", w[1].dq[i]);
                assert!(
                    (w[1].dq[i] - w[0].dq[i]).abs() <= limits[i].acceleration * dt + 1e-9,
                    "{name}: joint {i} acceleration"
                );
                assert!(w[1].q[i] > limits[i].lower && w[1].q[i] < limits[i].upper);
            }
        }
    }
}

#[test]
fn bad_scenarios_are_clear_errors() {
    let err = |text: &str| Scenario::parse(text, "test.toml", &[]).unwrap_err().to_string();
    let e = err("durration_s = 3.0");
    assert!(e.contains("durration_s") && e.contains("test.toml") && e.contains("line 1"), "{e}");
    let e = err("[camera]\nfx = -600.0");
    assert!(e.contains("camera.fx") && e.contains("positive"), "{e}");
    let e = err("[camera]\nnoise_sigma = -1.0");
    assert!(e.contains("noise_sigma"), "{e}");
    let e = err("[camera]\nbaseline_m = 0.0");
    assert!(e.contains("baseline"), "{e}");
    let e = err("dt = 0.02\nduration_s = [");
    assert!(e.contains("test.toml"), "{e}");
    // A control period shorter than a frame period: no new frame for every step.
    let e = err("dt = 0.01");
    assert!(e.contains("dt = 0.01") && e.contains("frame period") && e.contains("frame_rate_hz"), "{e}");
    assert!(Scenario::parse("dt = 0.01\n[camera]\nframe_rate_hz = 100.0", "test.toml", &[]).is_ok());
    let e = err("[calibration]\nmount_rotation_deg = [0.0, 90.0, 0.0]");
    assert!(e.contains("mount_rotation_deg") && e.contains("45"), "{e}");
    // A component's own check (the controller's, the tracker's) names the key, its value and its line.
    let e = err("dt = 0.02\n[controller.rls]\nforgetting = 2.0");
    assert!(e.contains("controller.rls.forgetting = 2: must lie in (0, 1]") && e.contains("line 3"), "{e}");
    let e = err("[tracker]\nwindow_s = 2.0\nvalidation_s = 3.0");
    assert!(e.contains("tracker.validation_s = 3") && e.contains("line 3"), "{e}");
    let e = err("[controller]\nkind = \"fast\"");
    assert!(e.contains("fast") && e.contains("mono"), "allowed values are named: {e}");
    let e = Scenario::load("no-such-scenario", &[]).unwrap_err().to_string();
    assert!(e.contains("grasp-moving"), "the built-ins are listed: {e}");
    let e = Scenario::load("grasp-moving", &["camera.fx".to_string()]).unwrap_err().to_string();
    assert!(e.contains("KEY=VALUE"), "{e}");
    // A cube out of the arm's reach.
    let s = Scenario::load(
        "grasp-static",
        &["cube.position=[2.0, 0.0]".to_string(), "vision.source=\"ideal\"".to_string()],
    )
    .unwrap();
    let e = jobs::simulate(&s, None, SimulateOptions::default()).err().unwrap().to_string();
    assert!(e.contains("cannot reach") || e.contains("pre-grasp"), "{e}");
}

#[test]
fn plots_are_written_as_png() {
    let scenario =
        Scenario::load("grasp-static", &["duration_s=1.0".into(), "vision.source=\"ideal\"".into()]).unwrap();
    let f = jobs::simulate(&scenario, None, SimulateOptions::default()).unwrap();
    let dir = std::env::temp_dir().join(format!("stereo-servo-plots-{}", std::process::id()));
    jobs::write_plots(&dir, &scenario, &f).unwrap();
    for name in [
        "features_left",
        "features_right",
        "feature_error",
        "error_norm",
        "twist",
        "paths",
        "joint_velocities",
        "stage",
    ] {
        let img = image::open(dir.join("plots").join(format!("{name}.png"))).unwrap().to_rgb8();
        assert!(img.width() >= 800, "{name}");
        // The data are drawn: coloured curves, not axes and labels alone (black and grays).
        let coloured = img.pixels().filter(|p| p.0.iter().max().unwrap() - p.0.iter().min().unwrap() > 60).count();
        assert!(coloured > 300, "{name}: {coloured} coloured pixels: no curve drawn");
    }
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn a_truly_distorted_lens_is_harmless_only_when_the_model_knows_it() {
    let Some(mut r) = common::gpu::renderer() else { return };
    let lens = "camera.distortion={k1=-0.2,k2=0.05,p1=0.0005}";
    let known = run("grasp-static", &[lens], Some(&mut r)).summary;
    let unknown = run("grasp-static", &[lens, "calibration.distortion_modelled=false"], Some(&mut r)).summary;
    // Two bilinear resamplings (the lens remap, then rectification) cost some precision.
    assert!(known.metrics.vision_rms_error_px.unwrap() < 0.15, "{:?}", known.metrics.vision_rms_error_px);
    assert!(known.result.grasped, "{:?}", known.events);
    // A pinhole model of a distorted lens reads the features as the wrong rays: the servo ends
    // where the pixels match the goal, but the approach's track of the cube, fed by corners
    // that move out toward the image's edge (where the lens bends them most), leads the
    // gripper astray.
    let (k, u) = (known.result.grasp_position_error_mm.unwrap(), unknown.result.grasp_position_error_mm.unwrap());
    assert!(u > 1.5 * k, "grasp error {u:.2} mm without the lens model, {k:.2} mm with it");
}

#[test]
fn a_short_occlusion_is_bridged_by_the_predictor() {
    let Some(mut r) = common::gpu::renderer() else { return };
    let f = run("fault-occlusion", &[], Some(&mut r));
    let hidden: Vec<_> = f.records.iter().filter(|r| r.t >= 1.5 - 1e-9 && r.t < 1.62 - 1e-9).collect();
    assert_eq!(hidden.len(), 6);
    assert!(hidden.iter().all(|r| r.measured[2][0].is_nan()), "the plate hides the face from the detector");
    assert!(hidden.iter().all(|r| r.stage != "lost"), "six frames are bridged");
    assert!(f.summary.result.target_lost_s.is_none());
    assert!(f.summary.metrics.converged);
}

#[test]
fn a_long_dropout_stops_the_arm_within_its_limits_and_servoing_resumes() {
    let f = run("fault-dropout", &["vision.source=\"ideal\""], None);
    let lost_at = f.summary.result.target_lost_s.expect("lost");
    // 1.2 s plus the predictor's 10 bridged frames.
    assert!((lost_at - (1.2 + 10.0 * 0.02)).abs() < 0.021, "lost at {lost_at}");
    let lost: Vec<_> = f.records.iter().filter(|r| r.stage == "lost").collect();
    assert!(lost.iter().all(|r| r.twist.norm() == 0.0), "zero twist while lost");
    // The arm comes to rest: within its acceleration limit (3.49 rad/s², 0.02 s steps).
    let last_lost = lost.last().unwrap();
    assert!(last_lost.dq.iter().all(|v| v.abs() < 1e-9), "stopped: {:?}", last_lost.dq);
    assert!(f.summary.events.iter().any(|e| e.what.contains("found again")));
    assert!(f.summary.metrics.converged && f.summary.metrics.final_feature_error_px.unwrap() < 1.0);
}

#[test]
fn a_sudden_jump_is_recovered() {
    let f = run("fault-jump", &["vision.source=\"ideal\""], None);
    let after: Vec<_> = f.records.iter().filter(|r| r.t > 3.0 && r.t < 3.2).collect();
    assert!(after.iter().any(|r| r.err_px > 20.0), "the jump shows in the features");
    assert!(f.summary.metrics.convergence_time_s.unwrap() > 3.0);
    assert!(f.summary.metrics.final_feature_error_px.unwrap() < 1.0);
}

#[test]
fn a_target_leaving_the_view_is_reported_and_the_arm_stops() {
    let f = run("fault-leave-view", &["vision.source=\"ideal\""], None);
    let lost_at = f.summary.result.target_lost_s.expect("lost");
    // The cube slides from 2.0 s to 2.5 s and its face leaves the view on the way; the law goes
    // on while an image holds three corners, the predictor bridges 10 frames (0.2 s) more, then
    // the target counts as lost.
    let first_miss =
        f.records.iter().find(|r| r.measured.iter().flatten().any(|v| v.is_nan())).expect("a corner leaves the view").t;
    assert!(first_miss > 2.0 && first_miss <= 2.5, "the face left the view at {first_miss} s");
    assert!(lost_at > first_miss && lost_at <= 2.5 + 10.0 * 0.02 + 0.021, "lost at {lost_at}");
    let last = f.records.last().unwrap();
    assert!(last.dq.iter().all(|v| v.abs() < 1e-9), "at rest at the end: {:?}", last.dq);
    assert!(!f.summary.metrics.converged);
}

#[test]
fn an_explicit_start_configuration_is_used_and_checked_against_the_limits() {
    // The configuration the default start resolves to, given explicitly, gives the same first row.
    let f = run("grasp-static", &["vision.source=\"ideal\"", "duration_s=0.1"], None);
    let q = f.records[0].q;
    let set = format!("robot.start_q=[{}]", q.map(|v| format!("{v:?}")).join(", "));
    let g = run("grasp-static", &["vision.source=\"ideal\"", "duration_s=0.1", &set], None);
    assert_eq!(g.records[0].q, q);
    // Beyond a joint limit: refused, naming the joint.
    let s = Scenario::load(
        "grasp-static",
        &["vision.source=\"ideal\"".into(), "robot.start_q=[0.0, 2.6, -1.6, 0.0, -1.2, 0.0]".into()],
    )
    .unwrap();
    let e = jobs::simulate(&s, None, SimulateOptions::default()).err().unwrap().to_string();
    assert!(e.contains("prbt_joint_2") && e.contains("outside its limits"), "{e}");
}

/// A detector of one's own closes the loop: here the built-in pixel pipeline behind a wrapper
/// that counts its calls and checks that it is handed both images.
#[test]
fn a_feature_source_of_ones_own_closes_the_loop() {
    use stereo_servo::vision::{FeatureSource, PixelPipeline, RowTolerance, StereoMeasurement, Truth};
    struct Counted(PixelPipeline, std::sync::Arc<std::sync::atomic::AtomicUsize>);
    impl FeatureSource for Counted {
        fn name(&self) -> &str {
            "counted"
        }
        fn measure(
            &mut self,
            left: Option<&image::GrayImage>,
            right: Option<&image::GrayImage>,
            truth: &Truth,
        ) -> StereoMeasurement {
            assert!(left.is_some() && right.is_some(), "both images are handed over");
            self.1.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
            self.0.measure(left, right, truth)
        }
    }
    let Some(mut r) = common::gpu::renderer() else { return };
    let scenario = Scenario::load("grasp-static", &[]).unwrap();
    let model =
        stereo_servo::camera::StereoRig::new(scenario.controller_camera(), scenario.controller_baseline()).unwrap();
    let calls = std::sync::Arc::new(std::sync::atomic::AtomicUsize::new(0));
    let own =
        PixelPipeline::new(model, scenario.vision.detector, RowTolerance::constant(scenario.vision.row_tolerance_px));
    let mut sim = stereo_servo::sim::run::Simulator::new(scenario.clone(), Some(&mut r), false).unwrap();
    sim.set_feature_source(Box::new(Counted(own, calls.clone()))).unwrap();
    let mut looking = 0;
    while let Some(rec) = sim.step(None).unwrap() {
        looking += usize::from(matches!(
            rec.phase,
            stereo_servo::sim::run::Phase::Servo | stereo_servo::sim::run::Phase::Approach
        ));
    }
    assert_eq!(calls.load(std::sync::atomic::Ordering::Relaxed), looking, "called once per step that looks");
    assert!(sim.outcome().result.grasped, "{:?}", sim.outcome().events);
    // Without a renderer, a source that reads pixels is refused.
    let ideal = Scenario::load("grasp-static", &["vision.source=\"ideal\"".into()]).unwrap();
    let mut sim = stereo_servo::sim::run::Simulator::new(ideal, None, false).unwrap();
    let own =
        PixelPipeline::new(model, scenario.vision.detector, RowTolerance::constant(scenario.vision.row_tolerance_px));
    assert!(sim.set_feature_source(Box::new(own)).is_err());
}

/// The approach brakes onto the grasp pose: the tool centre point never goes below it, and the
/// gripper closes as the profile ends, whatever frame the approach started on.
#[test]
fn the_approach_lands_on_the_grasp_pose_from_any_start_frame() {
    use stereo_servo::sim::run::Phase;
    for settle in [1.0, 1.02, 1.04, 1.06, 1.08, 1.10] {
        for name in ["grasp-static", "grasp-moving"] {
            let set = [format!("task.settle_s={settle}"), "vision.source=\"ideal\"".to_string()];
            let sc = Scenario::load(name, &set).unwrap();
            let plan = stereo_servo::sim::plan::Plan::new(&sc).unwrap();
            let f = jobs::simulate(&sc, None, SimulateOptions::default()).unwrap();
            let s = &f.summary;
            assert!(s.result.grasped, "{name}, settle {settle}: {:?}", s.events);
            assert!(s.result.grasp_position_error_mm.unwrap() < 1.0, "{name}: {:?}", s.result.grasp_position_error_mm);
            let profile = stereo_servo::sim::task::Profile::new(
                sc.task.standoff_m,
                sc.task.approach_speed,
                sc.task.closing_accel,
                sc.dt,
            );
            let frames =
                ((s.result.grasp_time_s.unwrap() - s.result.approach_started_s.unwrap()) / sc.dt).round() as usize;
            assert_eq!(frames, profile.steps, "{name}, settle {settle}");
            // The tool centre point's height above the cube's centre, over the approach.
            let lowest = f
                .records
                .iter()
                .filter(|r| r.phase == Phase::Approach)
                .map(|r| {
                    let tcp = r.world_from_true_rig * plan.rig_from_tcp;
                    (tcp.translation.vector - r.world_from_cube.translation.vector).z
                })
                .fold(f64::INFINITY, f64::min);
            assert!(
                lowest > -0.5e-3,
                "{name}, settle {settle}: the tool went {:.2} mm below the grasp pose",
                -lowest * 1e3
            );
        }
    }
}

/// Cameras tilted toward the tool keep the cube's face in view closer to the grasp: the blind
/// part of the approach shortens, and the grasp is as good.
#[test]
fn a_camera_tilt_shortens_the_blind_part_of_the_approach() {
    use stereo_servo::sim::run::Phase;
    let last_full_face = |tilt: f64| {
        let set = [format!("robot.camera_tilt_deg={tilt}"), "vision.source=\"ideal\"".to_string()];
        let sc = Scenario::load("grasp-moving", &set).unwrap();
        let plan = stereo_servo::sim::plan::Plan::new(&sc).unwrap();
        let f = jobs::simulate(&sc, None, SimulateOptions::default()).unwrap();
        assert!(f.summary.result.grasped, "tilt {tilt}: {:?}", f.summary.events);
        assert!(f.summary.result.grasp_position_error_mm.unwrap() < 1.0);
        f.records
            .iter()
            .filter(|r| r.phase == Phase::Approach && r.truth.iter().flatten().all(|v| v.is_finite()))
            .map(|r| {
                ((r.world_from_true_rig * plan.rig_from_tcp).translation.vector - r.world_from_cube.translation.vector)
                    .z
            })
            .fold(f64::INFINITY, f64::min)
    };
    let (straight, tilted) = (last_full_face(0.0), last_full_face(10.0));
    assert!(straight > 0.15 && tilted < straight - 0.05, "face in view down to {straight:.3} m, tilted {tilted:.3} m");
    let e = Scenario::load("grasp-moving", &["robot.camera_tilt_deg=45".into()]).unwrap_err().to_string();
    assert!(e.contains("robot.camera_tilt_deg"), "{e}");
}

/// compare.csv's columns and trials.csv's metric columns, as the README lists them, and every
/// one a key of summary.json.
#[test]
fn the_comparison_and_sweep_columns_are_the_summary_metrics() {
    let metrics = METRIC_KEYS;
    let mut expected = vec!["controller", "predictor"];
    expected.extend(metrics);
    assert_eq!(stereo_servo::jobs::compare::columns(), expected);
    let sweep: Vec<&str> = stereo_servo::jobs::sweep::report::metric_columns().map(|m| m.key).collect();
    assert_eq!(sweep, metrics.iter().copied().filter(|k| *k != "loop_rate_hz").collect::<Vec<_>>());
    let f = run("grasp-static", &["vision.source=\"ideal\"", "duration_s=0.5"], None);
    let json = serde_json::to_value(&f.summary).unwrap();
    for k in metrics {
        assert!(json.get(k).is_some(), "summary.json lacks {k}");
    }
    let csv = stereo_servo::jobs::compare::csv(std::slice::from_ref(&f.summary));
    assert_eq!(csv.lines().next().unwrap(), expected.join(","));
    assert_eq!(csv.lines().nth(1).unwrap().split(',').count(), expected.len(), "{csv}");
}

/// An unmodelled lens (k1 = −0.3, k2 = 0.1, the model a pinhole) moves the two images of a corner
/// 1.5 px apart in rows: the calibration's epipolar error, allowed on top of the detector's
/// share, keeps every pair and the servo converges. With no allowance the pairs the lens moves
/// furthest are dropped, each with an event that says why, and the servo goes on with the
/// corners it has until fewer than three remain in both images.
#[test]
fn an_unmodelled_lens_widens_the_row_tolerance_and_the_servo_converges() {
    let Some(mut r) = common::gpu::renderer() else { return };
    let lens = ["camera.distortion={k1=-0.3,k2=0.1}", "calibration.distortion_modelled=false"];
    let f = run("grasp-static", &lens, Some(&mut r));
    assert!(f.summary.metrics.converged, "{:?}", f.summary.events);
    assert!(f.summary.row_tolerance_px > 1.5, "{}", f.summary.row_tolerance_px);
    assert_eq!(f.summary.metrics.detection_rate, Some(1.0), "no pair is dropped");
    let strict = [lens[0], lens[1], "calibration.epipolar_error_px=0"];
    let f = run("grasp-static", &strict, Some(&mut r));
    let dropped =
        f.summary.events.iter().find(|e| e.what.contains("dropped by stereo matching")).expect("a pair dropped");
    assert!(dropped.what.contains("rows") && dropped.what.contains("tolerance 1.50 px"), "{}", dropped.what);
    let servoing =
        f.records.iter().filter(|r| r.phase == stereo_servo::sim::run::Phase::Servo && r.stage != "lost").count();
    let measured_three = f.records.iter().filter(|r| (0..4).filter(|&i| r.measured[i][0].is_finite()).count() == 3);
    assert!(measured_three.count() > 10, "steps servoed on three corners");
    assert!(servoing > 20, "the servo went on after the first pair was dropped ({servoing} steps)");
}

/// The stepping hooks bindings use: a frame rendered ahead of its step is the one the step
/// uses, features handed in replace the source, a commanded twist moves the rig, and colour
/// views leave the gray images alone.
#[test]
fn the_stepping_hooks_change_nothing_they_should_not() {
    use stereo_servo::sim::run::Simulator;
    use stereo_servo::vision::StereoMeasurement;
    let Some(mut renderer) = common::gpu::renderer() else { return };
    let sc = Scenario::load("grasp-moving", &["duration_s=0.3".into(), "camera.noise_sigma=5".into()]).unwrap();
    // The plain loop, and the loop that looks at each frame first (in colour from step 3 on).
    let plain: Vec<String> = {
        let mut sim = Simulator::new(sc.clone(), Some(&mut renderer), false).unwrap();
        std::iter::from_fn(|| sim.step(None).unwrap()).map(|r| log::csv_row(&r)).collect()
    };
    let mut sim = Simulator::owning(sc.clone(), Some(renderer), false).unwrap();
    let mut looked = Vec::new();
    while !sim.done() {
        if sim.snapshot().step == 3 {
            sim.enable_color().unwrap();
        }
        let frame = sim.frame_now(false).unwrap().expect("a rendered scenario renders");
        let (gray, color) = (frame.left.clone(), frame.color.clone());
        if let Some((l, _)) = color {
            let luma = |p: &image::Rgba<u8>| 0.299 * p[0] as f64 + 0.587 * p[1] as f64 + 0.114 * p[2] as f64;
            // Noise aside (σ = 5), the gray image is the colour one's luma.
            let d: f64 = l.pixels().zip(gray.pixels()).map(|(c, g)| (luma(c) - g[0] as f64).abs()).sum::<f64>()
                / gray.len() as f64;
            assert!(d < 5.0, "mean |luma − gray| = {d}");
        }
        looked.push(log::csv_row(&sim.step(None).unwrap().unwrap()));
    }
    assert_eq!(plain, looked, "a frame looked at first is the frame the step uses");
    // Exact features handed in reproduce the ideal source's run, row for row.
    let ideal = Scenario::load("grasp-moving", &["vision.source=\"ideal\"".into(), "duration_s=2.0".into()]).unwrap();
    let want: Vec<String> = {
        let mut sim = Simulator::new(ideal.clone(), None, false).unwrap();
        std::iter::from_fn(|| sim.step(None).unwrap()).map(|r| log::csv_row(&r)).collect()
    };
    let mut sim = Simulator::new(ideal.clone(), None, false).unwrap();
    let mut got = Vec::new();
    while !sim.done() {
        let truth = sim.snapshot().exact.truth;
        let m = StereoMeasurement { left: truth.left, right: truth.right, ..Default::default() };
        got.push(log::csv_row(&sim.step_given(m, None).unwrap().unwrap()));
    }
    assert_eq!(want, got);
    // A commanded twist moves the rig by about twist · dt (after the latency), within the limits.
    let mut sim = Simulator::new(ideal, None, false).unwrap();
    let start = sim.snapshot().world_from_true_rig;
    let v = nalgebra::Vector6::new(0.02, 0.0, 0.0, 0.0, 0.0, 0.0);
    let mut last = None;
    for _ in 0..25 {
        last = sim.step_commanded(v, None, None).unwrap();
    }
    let r = last.unwrap();
    assert_eq!(r.stage, "external");
    let moved = start.inverse() * sim.snapshot().world_from_true_rig;
    assert!((moved.translation.x - 0.02 * 0.02 * 24.0).abs() < 2e-3, "{:?}", moved.translation);
    assert!(sim.step_commanded(nalgebra::Vector6::repeat(f64::NAN), None, None).is_err());
}

/// `task.start_pivot = "target"` turns the start about the cube's centre: the centre sits where
/// it sits in the pre-grasp view, however far the rig is turned and tilted; about the rig's
/// origin (the default) the same turn moves it.
#[test]
fn a_start_turned_about_the_target_keeps_it_where_the_goal_view_has_it() {
    use stereo_servo::sim::plan::Plan;
    let centre_in_rig = |pivot: &str, rotation: &str| {
        let set = [
            format!("task.start_pivot=\"{pivot}\""),
            format!("task.start_rotation_deg={rotation}"),
            "task.start_offset=[0.0, 0.0, 0.0]".to_string(),
            "cube.position=[0.40, 0.0]".to_string(),
        ];
        let sc = Scenario::load("grasp-static", &set).unwrap();
        // About the rig's origin a tilt may turn the cube out of view: no start then.
        Plan::new(&sc).ok().map(|plan| (plan.world_from_rig0.inverse() * sc.world_from_cube(0.0)).translation.vector)
    };
    let goal = centre_in_rig("rig", "[0.0, 0.0, 0.0]").unwrap();
    for rotation in ["[0.0, 20.0, 0.0]", "[0.0, 0.0, 135.0]", "[-10.0, 25.0, 60.0]"] {
        let orbit = centre_in_rig("target", rotation).expect("in view");
        assert!((orbit - goal).norm() < 1e-6, "{rotation}: the cube's centre moved by {:.2e} m", (orbit - goal).norm());
        if let Some(turned) = centre_in_rig("rig", rotation) {
            assert!((turned - goal).norm() > 0.02, "{rotation}: a turn about the rig moves it");
        }
    }
    assert!(
        centre_in_rig("rig", "[0.0, 0.0, 135.0]").is_some(),
        "a turn about the optical axis keeps the cube in view"
    );
}

/// The arm says how far its wrist lets the rig turn about the optical axis each way: the last
/// joint's distance to its limits (less the margin), on the side that turn moves it.
#[test]
fn the_arm_reports_the_wrists_room_to_turn_the_cameras() {
    use stereo_servo::sim::{body::Body, plan::Plan};
    for name in ["rotate-180", "grasp-moving"] {
        let sc = Scenario::load(name, &[]).unwrap();
        let plan = Plan::new(&sc).unwrap();
        let chain = plan.chain.as_ref().unwrap();
        let [up, down] = Body::new(&plan, &sc).turn_room().expect("the PRBT's wrist turns the cameras");
        let (q, limits, margin) = (plan.start_q.clone(), chain.limits()[5], sc.robot.joints.position_margin);
        assert!((up + down - (limits.upper - limits.lower - 2.0 * margin)).abs() < 1e-9, "{name}");
        // Which side: a small turn of the last joint turns the rig about its z one way.
        let mut q2 = q.clone();
        q2[5] += 1e-3;
        let turn = chain.forward_index(&q, plan.rig_link).inverse() * chain.forward_index(&q2, plan.rig_link);
        let about_z = turn.rotation.scaled_axis().z;
        assert!(about_z.abs() > 0.8e-3, "{name}: the last joint turns the rig about its optical axis");
        let toward_upper = if about_z > 0.0 { up } else { down };
        assert!((toward_upper - (limits.upper - margin - q[5])).abs() < 1e-9, "{name}");
    }
    let free = Scenario::load("free-camera", &[]).unwrap();
    assert_eq!(Body::new(&Plan::new(&free).unwrap(), &free).turn_room(), None);
}

/// A free rig's mount is data: `robot.tcp_offset_m` (or the `rig` and `tcp` links of the URDF
/// given) says where its tool centre point sits, so a rig can be centred on its target.
#[test]
fn a_free_rigs_mount_comes_from_its_description_or_its_keys() {
    use stereo_servo::sim::plan::Plan;
    // The goal view's centroid per image, pixels.
    let centroid = |set: &[String]| {
        let sc = Scenario::load("free-camera", set).unwrap();
        let px = Plan::new(&sc).unwrap().cube.goal_px;
        let mean = |k: usize| px.iter().map(|c| c[k]).sum::<f64>() / 4.0;
        (sc, [mean(0), mean(1), mean(2), mean(3)])
    };
    // Centred between the cameras, 6 cm along the optical axis: the target's centre sits on the
    // rig's axis, half the disparity either side of the principal point, on its row.
    let (sc, [ul, vl, ur, vr]) = centroid(&["robot.tcp_offset_m=[0.0, 0.0, 0.06]".into()]);
    let (cx, cy) = (sc.camera.cx, sc.camera.cy);
    assert!((ul + ur - 2.0 * cx).abs() < 1e-6 && ul > cx, "u: {ul}, {ur}");
    assert!((vl - cy).abs() < 0.5 && (vr - cy).abs() < 0.5, "v: {vl}, {vr}");
    // The default is the built-in description's mount: the target off to one side.
    let (_, [_, v_default, _, _]) = centroid(&[]);
    assert!((v_default - cy).abs() > 50.0, "{v_default}");
    // The same mount read from a description file: the built-in one with its rig moved.
    let dir = std::env::temp_dir().join(format!("stereo-servo-mount-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let urdf = dir.join("centred.urdf");
    let text = stereo_servo::robot::PRBT_URDF
        .replace(r#"<origin xyz="0 -0.055 0.04" rpy="0 0 0"/>"#, r#"<origin xyz="0 0 0.04" rpy="0 0 0"/>"#);
    assert_ne!(text, stereo_servo::robot::PRBT_URDF, "the rig joint's origin was found");
    std::fs::write(&urdf, text).unwrap();
    let (_, [ul2, vl2, ur2, vr2]) = centroid(&[format!("robot.urdf={:?}", urdf.display().to_string())]);
    for (a, b) in [(ul, ul2), (vl, vl2), (ur, ur2), (vr, vr2)] {
        assert!((a - b).abs() < 1e-6, "{a} against {b}");
    }
    let _ = std::fs::remove_dir_all(&dir);
    // An arm's tool centre point is its gripper's: the key is refused there.
    let e = Scenario::load("grasp-static", &["robot.tcp_offset_m=[0.0, 0.0, 0.06]".into()]).unwrap_err().to_string();
    assert!(e.contains("robot.tcp_offset_m") && e.contains("free rig"), "{e}");
}

/// A single camera centred on its target: the tool centre point on the left camera's optical
/// axis (`robot.tcp_offset_m` = [−b/2, 0, z]) and Mono-IBVS, which servos on the left camera
/// alone, converges with the face centred on the principal point.
#[test]
fn mono_ibvs_on_a_camera_centred_on_its_target_converges_to_the_centre() {
    let Some(mut r) = common::gpu::renderer() else { return };
    let sets = ["robot.tcp_offset_m=[-0.05, 0.0, 0.06]", "controller.kind=\"mono\"", "controller.predictor=\"none\""];
    let f = run("free-camera", &sets, Some(&mut r));
    let sc = Scenario::load("free-camera", &sets.map(String::from)).unwrap();
    assert!(f.summary.metrics.converged, "{:?}", f.summary.metrics.convergence_time_s);
    let last = f.records.last().unwrap();
    let centre = |k: usize| last.measured.iter().map(|c| c[k]).sum::<f64>() / 4.0;
    assert!(
        (centre(0) - sc.camera.cx).abs() < 0.1 && (centre(1) - sc.camera.cy).abs() < 0.1,
        "{} {}",
        centre(0),
        centre(1)
    );
}
