//! The metrics and the outcome against logs computed by hand, and the motion models of the world
//! track on synthetic tracks of each motion kind.

use nalgebra::{Isometry3, Vector3, Vector6};
use stereo_servo::record::summary::{metrics, outcome_text};
use stereo_servo::scenario::Scenario;
use stereo_servo::servo::track::{CubeTrack, MotionModel, TrackerConfig};
use stereo_servo::sim::run::{Phase, RunOutcome, StepRecord};

fn record(t: f64, phase: Phase, err_px: f64, distance: f64) -> StepRecord {
    StepRecord {
        t,
        phase,
        stage: "hybrid",
        q: [0.0; 6],
        dq: [0.1; 6],
        world_from_flange: None,
        world_from_true_rig: Isometry3::translation(0.0, 0.0, distance),
        world_from_cube: Isometry3::identity(),
        world_from_fixture: None,
        measured: [[f64::NAN; 4]; 4],
        truth: [[f64::NAN; 4]; 4],
        depth: [f64::NAN; 4],
        depth_true: [f64::NAN; 4],
        err_px,
        cond: f64::NAN,
        twist: Vector6::zeros(),
    }
}

#[test]
fn the_metrics_of_a_hand_made_log() {
    // dt = 0.1 s, track_s = 0.5 s: a window of five servo steps.
    let sc = Scenario::parse("dt = 0.1\n[camera]\nframe_rate_hz = 10\n[task]\ntrack_s = 0.5\n", "t", &[]).unwrap();
    let errors = [30.0, 10.0, 1.5, 3.0, 1.9, 1.0, 0.5, 2.5, 0.8, 0.6, 0.4];
    let distances = [0.5, 0.52, 0.58, 0.55, 0.4, 0.3, 0.3, 0.3, 0.3, 0.3, 0.3];
    let mut log: Vec<StepRecord> =
        (0..errors.len()).map(|k| record(k as f64 * 0.1, Phase::Servo, errors[k], distances[k])).collect();
    // The approach does not count towards the servo phase.
    log.push(record(1.1, Phase::Approach, 50.0, 0.9));
    let m = metrics(&sc, &log);
    // The error stays ≤ 2 px from t = 0.8 s (after the 2.5 px at 0.7 s).
    assert!((m.convergence_time_s.unwrap() - 0.8).abs() < 1e-12);
    assert!(m.converged);
    // The window: the last five servo errors 0.5, 2.5, 0.8, 0.6, 0.4.
    assert_eq!(m.max_tracking_error_px, Some(2.5));
    let rms = ((0.25 + 6.25 + 0.64 + 0.36 + 0.16) / 5.0_f64).sqrt();
    assert!((m.rms_tracking_error_px.unwrap() - rms).abs() < 1e-12);
    // The largest increase of the distance over its start: 0.58 − 0.5.
    assert!((m.max_retreat_m.unwrap() - 0.08).abs() < 1e-12);
    // The rig's path over the servo steps: out 0.08 m, then back 0.28 m (the approach is not
    // the servo phase).
    assert!((m.path_length_m.unwrap() - (0.08 + 0.28)).abs() < 1e-12, "{:?}", m.path_length_m);
    assert_eq!(m.final_feature_error_px, Some(0.4));
    assert!((m.max_joint_velocity_deg_s.unwrap() - 0.1f64.to_degrees()).abs() < 1e-12);
    // A servo phase shorter than the window has no tracking error; one that never converges has
    // one all the same.
    let short = metrics(&sc, &log[..4]);
    assert_eq!(short.max_tracking_error_px, None);
    let lagging: Vec<StepRecord> = (0..8).map(|k| record(k as f64 * 0.1, Phase::Servo, 20.0 + k as f64, 0.5)).collect();
    let m = metrics(&sc, &lagging);
    assert!(!m.converged && m.convergence_time_s.is_none());
    assert_eq!(m.max_tracking_error_px, Some(27.0));
    assert_eq!(m.max_retreat_m, Some(0.0));
}

#[test]
fn the_outcome_names_how_a_run_ended() {
    let sc = Scenario::load("grasp-static", &[]).unwrap();
    let m = metrics(&sc, &[record(0.0, Phase::Servo, 0.5, 0.3)]);
    let mut o = RunOutcome::default();
    assert_eq!(outcome_text(&sc, &o, &m), "converged, no grasp in time");
    o.result.target_lost_s = Some(1.0);
    assert_eq!(outcome_text(&sc, &o, &m), "converged, no grasp in time", "lost once and found again");
    o.lost_since = Some(3.21);
    assert_eq!(outcome_text(&sc, &o, &m), "lost at 3.2 s");
    o.result.grasp_time_s = Some(5.0);
    o.result.grasp_position_error_mm = Some(6.13);
    o.result.grasp_orientation_error_deg = Some(0.5);
    assert_eq!(outcome_text(&sc, &o, &m), "missed: 6.1 mm > 5 mm");
    o.result.grasp_position_error_mm = Some(1.0);
    o.result.grasp_orientation_error_deg = Some(4.0);
    assert_eq!(outcome_text(&sc, &o, &m), "missed: 4.0° > 3°");
    o.result.grasped = true;
    assert_eq!(outcome_text(&sc, &o, &m), "grasped");
    let far = metrics(&sc, &[record(0.0, Phase::Servo, 9.0, 0.3)]);
    assert_eq!(outcome_text(&sc, &RunOutcome::default(), &far), "not converged");
    let track = Scenario::load("track-circle", &[]).unwrap();
    assert_eq!(outcome_text(&track, &RunOutcome::default(), &m), "tracking");
}

/// A target's position over time.
type Path = Box<dyn Fn(f64) -> Vector3<f64>>;

/// Positions of a target on a path, sampled at 50 Hz for `seconds`, with `noise` m of
/// deterministic jitter.
fn samples(path: &dyn Fn(f64) -> Vector3<f64>, seconds: f64, noise: f64) -> Vec<(f64, Vector3<f64>)> {
    let n = (seconds / 0.02).round() as usize;
    (0..n)
        .map(|k| {
            let t = k as f64 * 0.02;
            let j = ((k as f64 * 12.9898).sin() * 43758.5453).fract() - 0.5;
            let i = ((k as f64 * 78.233).sin() * 12345.6789).fract() - 0.5;
            (t, path(t) + Vector3::new(j, i, 0.5 * (i - j)) * (2.0 * noise))
        })
        .collect()
}

#[test]
fn each_motion_model_predicts_its_own_kind_of_motion_and_auto_finds_it() {
    let w = 2.0 * std::f64::consts::PI * 0.1273;
    let paths: [(&str, Path, MotionModel); 5] = [
        ("static", Box::new(|_| Vector3::new(0.5, 0.0, 0.025)), MotionModel::Constant),
        ("linear", Box::new(|t| Vector3::new(0.5 + 0.03 * t, -0.02 * t, 0.025)), MotionModel::Velocity),
        ("accelerating", Box::new(|t| Vector3::new(0.5 + 0.01 * t * t, 0.0, 0.025)), MotionModel::Acceleration),
        ("sinusoidal", Box::new(move |t| Vector3::new(0.5, 0.05 * (w * t + 0.7).sin(), 0.025)), MotionModel::Sinusoid),
        (
            "circular",
            Box::new(|t| {
                let a = 2.0 * std::f64::consts::PI * 0.2 * t;
                Vector3::new(0.5 + 0.03 * a.cos(), 0.03 * a.sin(), 0.025)
            }),
            MotionModel::Sinusoid,
        ),
    ];
    let horizon = 0.7;
    for (name, path, own) in &paths {
        let data = samples(path.as_ref(), 5.0, 1e-4);
        let t_last = data.last().unwrap().0;
        let truth = path(t_last + horizon);
        let error = |model: MotionModel| {
            let mut track = CubeTrack::new(TrackerConfig { model, ..Default::default() });
            data.iter().for_each(|(t, p)| track.push(*t, *p));
            ((track.predict(t_last + horizon).unwrap() - truth).norm(), track.fit().unwrap().model)
        };
        let (own_error, _) = error(*own);
        assert!(own_error < 1.5e-3, "{name}: its own model ({}) is {own_error} m off", own.as_str());
        let (auto_error, chosen) = error(MotionModel::Auto);
        assert!(auto_error < 1.5e-3, "{name}: auto ({}) is {auto_error} m off", chosen.as_str());
        // The velocity the model implies, against the path's own (finite differences).
        let mut track = CubeTrack::new(TrackerConfig::default());
        data.iter().for_each(|(t, p)| track.push(*t, *p));
        let v_true = (path(t_last + 1e-4) - path(t_last - 1e-4)) / 2e-4;
        let v = track.velocity(t_last).unwrap();
        assert!((v - v_true).norm() < 2e-3, "{name}: velocity {v:?} against {v_true:?}");
    }
    // The quadratic of old, over 0.28 s, misses the sinusoid's turn by far more.
    let (_, path, _) = &paths[3];
    let data = samples(path.as_ref(), 5.0, 1e-4);
    let t_last = data.last().unwrap().0;
    let mut short =
        CubeTrack::new(TrackerConfig { window_s: 0.28, validation_s: 0.1, model: MotionModel::Acceleration });
    data.iter().for_each(|(t, p)| short.push(*t, *p));
    let short_error = (short.predict(t_last + horizon).unwrap() - path(t_last + horizon)).norm();
    assert!(short_error > 2e-3, "{short_error}");
}
