mod common;

use common::servo_sim::{self, corners_in_cube, rig, run_free, static_cube, world_from_rig_goal};
use nalgebra::{DVector, Isometry3, Matrix6xX, Point3, Translation3, UnitQuaternion, Vector2, Vector3, Vector6};
use stereo_servo::robot::urdf;
use stereo_servo::servo::{
    exp_twist, interaction, joints, Controller, ControllerConfig, ControllerKind, DepthPolicy, Gain, Goal, Ibvs,
    InteractionChoice, JointConfig, PredictorKind, Stage,
};

fn random_twist(rng: &mut rand_chacha::ChaCha8Rng) -> Vector6<f64> {
    Vector6::from_fn(|_, _| common::uniform(rng, -1.0, 1.0))
}

fn normalized(p: &Point3<f64>) -> Vector2<f64> {
    Vector2::new(p.x / p.z, p.y / p.z)
}

#[test]
fn point_interaction_matrix_matches_finite_differences() {
    let mut rng = common::rng(20);
    let h = 1e-6;
    for _ in 0..500 {
        let z = common::uniform(&mut rng, 0.1, 3.0);
        let p = Point3::new(common::uniform(&mut rng, -0.5, 0.5) * z, common::uniform(&mut rng, -0.4, 0.4) * z, z);
        let twist = random_twist(&mut rng);
        // The camera moves by exp(±h·twist); the point, fixed in the world, is seen from there.
        let seen = |s: f64| normalized(&(exp_twist(&twist, s).inverse() * p));
        let fd = (seen(h) - seen(-h)) / (2.0 * h);
        let s = normalized(&p);
        let analytic = interaction::point(s.x, s.y, z) * twist;
        let rel = (analytic - fd).norm() / analytic.norm().max(1e-3);
        assert!(rel <= 1e-6, "relative error {rel:e}");
        // In pixels: rows scaled by fx, fy.
        let lp = interaction::point_pixels(s.x, s.y, z, 600.0, 580.0) * twist;
        assert!((lp.x - 600.0 * analytic.x).abs() < 1e-9 && (lp.y - 580.0 * analytic.y).abs() < 1e-9);
        // The split: L = [(1/Z)·Lt′ | Lω].
        let (lt, lw) = interaction::point_split(s.x, s.y);
        let l = interaction::point(s.x, s.y, z);
        assert!((l.fixed_columns::<3>(0) - lt / z).norm() < 1e-12 && (l.fixed_columns::<3>(3) - lw).norm() < 1e-12);
    }
}

#[test]
fn stereo_interaction_matrix_matches_finite_differences() {
    let rig = rig();
    let mut rng = common::rng(21);
    let h = 1e-6;
    let (rl, rr) = (rig.camera_offset(0), rig.camera_offset(1));
    for _ in 0..500 {
        let z = common::uniform(&mut rng, 0.15, 3.0);
        let p = Point3::new(common::uniform(&mut rng, -0.4, 0.4) * z, common::uniform(&mut rng, -0.3, 0.3) * z, z);
        let twist = random_twist(&mut rng);
        let seen = |s: f64| {
            let q = exp_twist(&twist, s).inverse() * p;
            let (l, r) = (normalized(&(q - rl)), normalized(&(q - rr)));
            nalgebra::Vector4::new(l.x, l.y, r.x, r.y)
        };
        let fd = (seen(h) - seen(-h)) / (2.0 * h);
        let (l, r) = (normalized(&(p - rl)), normalized(&(p - rr)));
        // Depth from the disparity, as the controller gets it.
        let zd = rig.baseline / (l.x - r.x);
        assert!((zd - z).abs() < 1e-9 * z);
        let analytic = interaction::stereo_point((l.x, l.y), (r.x, r.y), zd, &rl, &rr) * twist;
        let rel = (analytic - fd).norm() / analytic.norm().max(1e-3);
        assert!(rel <= 1e-6, "relative error {rel:e}");
    }
}

fn configs() -> Vec<(&'static str, ControllerConfig)> {
    let base = ControllerConfig { predictor: PredictorKind::None, ..ControllerConfig::default() };
    let mono = ControllerConfig { kind: ControllerKind::Mono, ..base };
    let stereo = ControllerConfig { kind: ControllerKind::Stereo, ..base };
    vec![
        ("mono desired-depth current-L", mono),
        ("mono desired-L", ControllerConfig { interaction: InteractionChoice::Desired, ..mono }),
        ("mono mean-L", ControllerConfig { interaction: InteractionChoice::Mean, ..mono }),
        ("mono constant depth", ControllerConfig { depth: DepthPolicy::Constant, depth_constant: 0.4, ..mono }),
        ("mono oracle depth", ControllerConfig { depth: DepthPolicy::Oracle, ..mono }),
        ("mono estimated depth", ControllerConfig { depth: DepthPolicy::Estimated, ..mono }),
        ("mono + rls", ControllerConfig { predictor: PredictorKind::Rls, ..mono }),
        ("stereo", stereo),
        (
            "stereo mean-L constant gain",
            ControllerConfig { interaction: InteractionChoice::Mean, gain: Gain::Constant(1.5), ..stereo },
        ),
        ("stereo + rls", ControllerConfig { predictor: PredictorKind::Rls, ..stereo }),
        ("switched", base),
        ("switched + rls", ControllerConfig::default()),
        (
            "switched, adaptive gain large far away",
            ControllerConfig { gain: Gain::Adaptive { at_zero: 1.0, at_infinity: 3.0, slope_at_zero: -0.05 }, ..base },
        ),
    ]
}

#[test]
fn every_controller_converges_from_20_random_starts() {
    let starts = servo_sim::random_starts(20, 22);
    for (name, cfg) in configs() {
        for (k, start) in starts.iter().enumerate() {
            let trace = run_free(cfg, *start, static_cube, 900, 0.02);
            assert!(trace.final_error() < 0.05, "{name}, start {k}: final error {:.4} px", trace.final_error());
        }
    }
}

#[test]
fn adaptive_gain_is_large_far_away_when_asked() {
    let g = Gain::Adaptive { at_zero: 1.0, at_infinity: 3.0, slope_at_zero: -0.05 };
    assert!((g.at(0.0) - 1.0).abs() < 1e-12);
    assert!((g.at(1e6) - 3.0).abs() < 1e-9);
    assert!(g.at(50.0) > g.at(5.0));
    let visp = Gain::Adaptive { at_zero: 4.0, at_infinity: 0.4, slope_at_zero: 30.0 };
    let h = 1e-6;
    assert!(((visp.at(h) - visp.at(0.0)) / h + 30.0).abs() < 1e-3, "slope at zero is -λ'0 for λ0 > λ∞");
}

fn half_turn_start() -> Isometry3<f64> {
    world_from_rig_goal()
        * Isometry3::from_parts(
            Translation3::identity(),
            UnitQuaternion::from_axis_angle(&Vector3::z_axis(), std::f64::consts::PI),
        )
}

/// How far the rig moved back along its starting optical axis, at most, over the run.
fn max_retreat(start: &Isometry3<f64>, poses: &[Isometry3<f64>]) -> f64 {
    poses.iter().map(|p| -(start.inverse() * p).translation.z).fold(0.0, f64::max)
}

#[test]
fn classic_mono_ibvs_retreats_on_a_half_turn() {
    let cfg = ControllerConfig { kind: ControllerKind::Mono, predictor: PredictorKind::None, ..Default::default() };
    // The cube centred on the left camera's optical axis, and the left camera turned half a turn about it.
    let rig_from_cube = Isometry3::translation(-0.05, 0.0, 0.0) * servo_sim::rig_from_cube_goal();
    let left_turn = Isometry3::translation(-0.05, 0.0, 0.0)
        * Isometry3::from_parts(
            Translation3::identity(),
            UnitQuaternion::from_axis_angle(&Vector3::z_axis(), std::f64::consts::PI),
        )
        * Isometry3::translation(0.05, 0.0, 0.0);
    let start = rig_from_cube.inverse() * left_turn;
    let trace = servo_sim::run_free_goal(cfg, rig_from_cube, start, static_cube, 400, 0.02);
    let retreat = max_retreat(&start, &trace.world_from_rig);
    // The known failure: no rotation about the optical axis, a pure retreat along it.
    assert!(retreat > 0.5, "classic IBVS retreated only {retreat:.3} m");
    // It does not turn while it retreats (the half turn is a saddle of the law: by symmetry the
    // commanded rotation is zero, and only rounding breaks the symmetry much later).
    let far =
        trace.world_from_rig.iter().position(|p| -(start.inverse() * p).translation.z > 0.3).expect("retreats 0.3 m");
    let turned = trace.world_from_rig[..far].iter().map(|p| (start.inverse() * p).rotation.angle()).fold(0.0, f64::max);
    assert!(turned < 1f64.to_radians(), "classic IBVS turned {turned} rad while retreating");
    assert!(trace.final_error() > 50.0);
}

#[test]
fn switched_controller_turns_first_and_solves_the_half_turn() {
    let start = half_turn_start();
    for predictor in [PredictorKind::None, PredictorKind::Rls] {
        let cfg = ControllerConfig { predictor, ..Default::default() };
        let trace = run_free(cfg, start, static_cube, 600, 0.02);
        assert_eq!(trace.stages[0], Stage::Rotation);
        let first_other = trace.stages.iter().position(|s| *s != Stage::Rotation).unwrap();
        assert!(trace.stages[first_other..].iter().all(|s| *s != Stage::Rotation), "no return to rotation");
        let retreat = max_retreat(&start, &trace.world_from_rig);
        assert!(retreat < 0.02, "retreat {retreat:.4} m");
        assert!(trace.final_error() < 0.05, "final error {}", trace.final_error());
    }
}

#[test]
fn switching_has_hysteresis_and_does_not_chatter() {
    for (k, start) in servo_sim::random_starts(20, 23).iter().enumerate() {
        let trace = run_free(ControllerConfig::default(), *start, static_cube, 600, 0.02);
        let switches = trace.stages.windows(2).filter(|w| w[0] != w[1]).count();
        assert!(switches <= 3, "start {k}: {switches} stage switches: {:?}", trace.stages.iter().collect::<Vec<_>>());
    }
}

/// Mean feature error over the last 4 s of 14 s with the cube moving at constant velocity.
fn steady_state_error(predictor: PredictorKind, kind: ControllerKind) -> f64 {
    let v = Vector3::new(0.04, -0.025, 0.0);
    let cube = move |t: f64| Isometry3::from_parts(Translation3::from(v * t), UnitQuaternion::identity());
    let cfg = ControllerConfig { kind, predictor, gain: Gain::Constant(1.5), ..Default::default() };
    let trace = run_free(cfg, world_from_rig_goal(), cube, 700, 0.02);
    let tail = &trace.error_px[500..];
    tail.iter().sum::<f64>() / tail.len() as f64
}

#[test]
fn feed_forward_cuts_the_tracking_error_of_a_moving_target_tenfold() {
    for kind in [ControllerKind::Stereo, ControllerKind::Switched, ControllerKind::Mono] {
        let without = steady_state_error(PredictorKind::None, kind);
        let with = steady_state_error(PredictorKind::Rls, kind);
        assert!(without > 1.0, "{kind:?}: the lag without prediction is visible ({without:.3} px)");
        assert!(with < 0.1 * without, "{kind:?}: {with:.4} px with, {without:.4} px without prediction");
    }
}

#[test]
fn predictor_bridges_short_gaps_then_servos_on_the_corners_it_has() {
    let rig = rig();
    let goal = servo_sim::goal();
    let cfg = ControllerConfig::default();
    let mut ctl = Ibvs::new(cfg, rig, goal).unwrap();
    let start = world_from_rig_goal() * Isometry3::translation(0.02, 0.0, 0.0);
    let obs = servo_sim::observe(&rig, &start.inverse());
    for _ in 0..5 {
        ctl.step(&obs, 0.02);
    }
    let mut blind = obs;
    blind.left[1] = None;
    blind.right[1] = None;
    for k in 0..cfg.rls.max_lost_frames {
        let out = ctl.step(&blind, 0.02);
        assert_ne!(out.stage, Stage::Lost, "frame {k} of the gap is bridged");
        assert!(out.depth[1].is_finite(), "the bridged corner is still in use");
    }
    // Past the bridge the corner drops out and the law goes on with the other three.
    let out = ctl.step(&blind, 0.02);
    assert_ne!(out.stage, Stage::Lost);
    assert!(out.depth[1].is_nan() && out.depth[0].is_finite(), "{:?}", out.depth);
    assert!(out.twist.iter().all(|v| v.is_finite()) && out.twist.norm() > 0.0);
    // Without a predictor: three corners in one image are enough ...
    let mut plain = Ibvs::new(ControllerConfig { predictor: PredictorKind::None, ..cfg }, rig, goal).unwrap();
    assert_ne!(plain.step(&blind, 0.02).stage, Stage::Lost);
    blind.left[2] = None;
    assert_ne!(plain.step(&blind, 0.02).stage, Stage::Lost, "the right image still holds three");
    // ... two in each are not: the arm stops.
    blind.right[2] = None;
    let out = plain.step(&blind, 0.02);
    assert_eq!(out.stage, Stage::Lost);
    assert_eq!(out.twist, Vector6::zeros());
}

/// With one corner gone for good (rejected by matching, hidden) every controller converges on
/// the other three, from starts around the goal.
#[test]
fn every_controller_converges_on_three_corners() {
    let starts = servo_sim::random_starts(6, 23);
    // Mono with a predictor and the desired depths is the exception: six rows for six unknowns
    // leave no redundancy, and the image-only predictor takes the desired depths' error for
    // target motion and feeds it forward; from two of these six starts the face leaves the view.
    // With the true depths it converges.
    let mono_rls = ControllerConfig { kind: ControllerKind::Mono, ..ControllerConfig::default() };
    let cases = configs()
        .into_iter()
        .filter(|(name, _)| *name != "mono + rls")
        .chain([("mono + rls, true depths", ControllerConfig { depth: DepthPolicy::Oracle, ..mono_rls })]);
    for (name, cfg) in cases {
        for (k, start) in starts.iter().enumerate() {
            let rig = rig();
            let goal = servo_sim::goal();
            let mut ctl = Ibvs::new(cfg, rig, goal).unwrap();
            let mut pose = *start;
            let mut err: f64 = f64::NAN;
            for step in 0..900 {
                let mut obs = servo_sim::observe(&rig, &pose.inverse());
                obs.left[2] = None;
                obs.right[2] = None;
                let out = ctl.step(&obs, 0.02);
                assert_ne!(out.stage, Stage::Lost, "{name}, start {k}, step {step}");
                pose *= stereo_servo::servo::exp_twist(&out.twist, 0.02);
                err = out.error_px;
            }
            assert!(err < 0.05, "{name}, start {k}: error {err:.4} px on three corners");
            // Three points fix the pose: the rig is at the goal.
            let off = (pose.translation.vector - world_from_rig_goal().translation.vector).norm();
            assert!(off < 1e-3, "{name}, start {k}: {off:.5} m from the goal");
        }
    }
}

#[test]
fn goal_from_points_rejects_points_behind_the_rig() {
    let pts = corners_in_cube().map(|c| Point3::new(c.x, c.y, c.z - 1.0));
    assert!(Goal::from_points(&rig(), &pts).is_none());
}

#[test]
fn bad_controller_settings_are_rejected() {
    let mut cfg = ControllerConfig::default();
    cfg.switching.rotation_exit_deg = 40.0;
    let err = Ibvs::new(cfg, rig(), servo_sim::goal()).unwrap_err();
    assert_eq!(err.key, "controller.switching.rotation_exit_deg");
    assert_eq!(err.value, "40");
    assert!(err.message.contains("hysteresis"), "{err}");
    let cfg = ControllerConfig { gain: Gain::Constant(-1.0), ..Default::default() };
    let err = Ibvs::new(cfg, rig(), servo_sim::goal()).unwrap_err();
    assert_eq!((err.key.as_str(), err.value.as_str()), ("controller.gain", "-1"));
}

#[test]
fn damped_least_squares_inverts_away_from_singularities() {
    let prbt = urdf::prbt();
    let q = [0.2, -0.5, 1.2, 0.3, 0.8, -0.4];
    let jac: Matrix6xX<f64> = prbt.jacobian_local(&q, "rig").unwrap();
    let twist = Vector6::new(0.05, -0.02, 0.03, 0.1, -0.2, 0.05);
    let (dq, sigma) = joints::damped_inverse(&jac, &twist, &JointConfig::default());
    assert!(sigma > 0.04);
    assert!((&jac * &dq - DVector::from_column_slice(twist.as_slice())).norm() < 1e-10);
    // At the stretched-up singularity (q = 0) the damped solution stays bounded.
    let jac0: Matrix6xX<f64> = prbt.jacobian_local(&[0.0; 6], "rig").unwrap();
    let (dq0, sigma0) = joints::damped_inverse(&jac0, &twist, &JointConfig::default());
    assert!(sigma0 < 1e-9);
    assert!(dq0.norm() < 50.0 * twist.norm());
}

#[test]
fn arm_servoing_respects_joint_limits_on_exact_projections() {
    let prbt = urdf::prbt();
    let limits = prbt.limits();
    let rig = rig();
    let jcfg = JointConfig::default();
    let dt = 0.02;
    // A start with the rig looking down; the cube sits where the goal wants it, offset and turned.
    let q0 = [0.0, 0.3, -1.6, 0.0, -1.24, 0.0];
    let world_from_rig0 = prbt.forward(&q0, "rig").unwrap();
    let stereo = ControllerConfig { kind: ControllerKind::Stereo, ..Default::default() };
    // The switched controller takes a 52° turn; plain stereo IBVS a milder start (a large turn
    // sends its straight-line feature paths out of view, which is what the stages are for).
    for (cfg, turn) in [(ControllerConfig::default(), 0.9), (stereo, 0.3)] {
        let goal_pose = world_from_rig0
            * Isometry3::from_parts(
                Translation3::new(0.04, -0.03, 0.1),
                UnitQuaternion::from_euler_angles(0.1, -0.08, turn),
            );
        let world_from_cube = goal_pose * servo_sim::rig_from_cube_goal();
        let mut ctl = Ibvs::new(cfg, rig, servo_sim::goal()).unwrap();
        let mut q = q0.to_vec();
        let mut dq_prev = DVector::zeros(6);
        let mut executed = Vector6::zeros();
        let mut last_err = f64::INFINITY;
        for _ in 0..600 {
            let world_from_rig = prbt.forward(&q, "rig").unwrap();
            let mut obs = servo_sim::observe(&rig, &(world_from_rig.inverse() * world_from_cube));
            // The rig's executed twist over the last period, as the encoders report it.
            obs.rig_twist = Some(executed);
            let out = ctl.step(&obs, dt);
            assert_ne!(out.stage, Stage::Lost, "the cube stays in view");
            last_err = out.error_px;
            let jac = prbt.jacobian_local(&q, "rig").unwrap();
            let (dq_des, _) = joints::damped_inverse(&jac, &out.twist, &jcfg);
            let (dq, _) = joints::limit(&q, &dq_des, &dq_prev, &limits, dt, &jcfg);
            for (i, l) in limits.iter().enumerate() {
                assert!(dq[i].abs() <= l.velocity + 1e-12, "joint {i} velocity {}", dq[i]);
                assert!((dq[i] - dq_prev[i]).abs() <= l.acceleration * dt + 1e-12, "joint {i} acceleration");
                assert!(q[i] > l.lower && q[i] < l.upper);
            }
            executed = Vector6::from_iterator((&jac * &dq).iter().copied());
            for i in 0..6 {
                q[i] += dq[i] * dt;
            }
            dq_prev = dq;
        }
        assert!(last_err < 0.1, "{:?} converged to {last_err} px", cfg.kind);
    }
}

#[test]
fn limits_keep_direction_and_guard_position_limits() {
    let prbt = urdf::prbt();
    let limits = prbt.limits();
    let cfg = JointConfig::default();
    let desired = DVector::from_column_slice(&[3.0, -1.0, 0.5, 0.0, 0.2, 0.1]);
    let (dq, scale) = joints::limit(&[0.0; 6], &desired, &(&desired * (1.57 / 3.0)), &limits, 0.02, &cfg);
    assert!((scale - 1.57 / 3.0).abs() < 1e-12);
    assert!((&dq / dq.norm() - &desired / desired.norm()).norm() < 1e-12, "direction kept");
    // A joint next to its upper limit may not move further toward it.
    let mut q = [0.0; 6];
    q[1] = limits[1].upper - cfg.position_margin;
    let toward = DVector::from_column_slice(&[0.0, 1.0, 0.0, 0.0, 0.0, 0.0]);
    let rest = DVector::zeros(6);
    let (dq, _) = joints::limit(&q, &toward, &rest, &limits, 0.02, &cfg);
    assert!(dq[1].abs() < 1e-12);
    let (dq, _) = joints::limit(&q, &(-&toward), &(-&toward), &limits, 0.02, &cfg);
    assert!((dq[1] + 1.0).abs() < 1e-12, "moving away is free");
    // Approaching, the guard brakes in time: from full speed the joint stops before the limit.
    let mut q = [0.0; 6];
    let mut v = DVector::zeros(6);
    let fast = DVector::from_column_slice(&[0.0, 1.57, 0.0, 0.0, 0.0, 0.0]);
    for _ in 0..2000 {
        let (next, _) = joints::limit(&q, &fast, &v, &limits, 0.01, &cfg);
        v = next;
        q[1] += v[1] * 0.01;
        assert!(q[1] < limits[1].upper, "joint 2 at {} passed its limit", q[1]);
    }
}

#[test]
fn free_flyer_integrates_with_the_exponential_map() {
    // A constant twist for 1 s in 1000 small steps equals one exact step.
    let twist = Vector6::new(0.1, -0.2, 0.05, 0.3, 0.5, -0.4);
    let mut fly = stereo_servo::servo::FreeFlyer::new(Isometry3::identity());
    for _ in 0..1000 {
        fly.step(&twist, 0.001);
    }
    let exact = exp_twist(&twist, 1.0);
    assert!((fly.world_from_frame.to_homogeneous() - exact.to_homogeneous()).abs().max() < 1e-12);
    // The body velocity of exp(t·twist) at t = 0 is the twist.
    let h = 1e-6;
    let d = (exp_twist(&twist, h).translation.vector - exp_twist(&twist, -h).translation.vector) / (2.0 * h);
    assert!((d - Vector3::new(0.1, -0.2, 0.05)).norm() < 1e-8);
}

#[test]
fn image_rotation_measures_turns_of_the_quadrilateral() {
    let square = [Vector2::new(-1.0, -1.0), Vector2::new(1.0, -1.0), Vector2::new(1.0, 1.0), Vector2::new(-1.0, 1.0)];
    for deg in [-170.0f64, -30.0, 0.0, 10.0, 90.0, 180.0] {
        let a = deg.to_radians();
        let turned = square.map(|p| {
            Vector2::new(a.cos() * p.x - a.sin() * p.y, a.sin() * p.x + a.cos() * p.y) + Vector2::new(3.0, 1.0)
        });
        let theta = stereo_servo::servo::controller::image_rotation(&square, &turned);
        assert!((theta - a).abs() < 1e-9, "{deg}: {}", theta.to_degrees());
    }
}

/// The rig turned by `angle` about the line through the cube's centre along the goal's optical
/// axis: the centroid stays, the quadrilateral turns in both images.
fn turned_about_target(angle: f64) -> Isometry3<f64> {
    let centre = servo_sim::rig_from_cube_goal().translation.vector;
    let turn = Translation3::from(centre)
        * UnitQuaternion::from_axis_angle(&Vector3::z_axis(), angle)
        * Translation3::from(-centre);
    world_from_rig_goal() * turn
}

/// A controller of `kind` (no predictor) and the observation of a rig at `world_from_rig`.
fn controller_and_view(
    kind: ControllerKind,
    world_from_rig: &Isometry3<f64>,
) -> (Ibvs, stereo_servo::servo::Observation) {
    let cfg = ControllerConfig { kind, predictor: PredictorKind::None, ..Default::default() };
    let ctl = Ibvs::new(cfg, rig(), servo_sim::goal()).unwrap();
    (ctl, servo_sim::observe(&rig(), &(world_from_rig.inverse() * static_cube(0.0))))
}

#[test]
fn rotation_stage_turns_about_the_target_at_a_ramped_rate() {
    let sw = ControllerConfig::default().switching;
    let (dt, angle) = (0.02, 120f64.to_radians());
    let (mut ctl, obs) = controller_and_view(ControllerKind::Switched, &turned_about_target(angle));
    let mut rates = Vec::new();
    for _ in 0..60 {
        let out = ctl.step(&obs, dt);
        assert_eq!(out.stage, Stage::Rotation);
        let t = out.twist;
        // A turn about the optical axis through the target: no tilt, no motion along the axis
        // (no retreat), and the lateral velocity that keeps the target's centre still, v = p × ω.
        assert!(t[3].abs() < 1e-6 * t[5].abs() && t[4].abs() < 1e-6 * t[5].abs(), "tilt in {t:?}");
        assert!(t[2].abs() < 1e-6 * t[5].abs(), "motion along the optical axis in {t:?}");
        let p = servo_sim::rig_from_cube_goal().translation.vector;
        let v = p.cross(&Vector3::new(0.0, 0.0, t[5]));
        assert!((Vector3::new(t[0], t[1], t[2]) - v).norm() < 1e-6 * t[5].abs(), "{t:?} against {v:?}");
        rates.push(t[5]);
    }
    // The rig turned by +θ about its optical axis turns back: ω_z < 0.
    assert!(rates.iter().all(|w| *w < 0.0));
    // From rest the rate grows by turn_accel·dt per step up to the angular speed limit.
    for (k, w) in rates.iter().map(|w| -w).enumerate() {
        let expected = (sw.turn_accel * dt * (k + 1) as f64).min(sw.turn_rate_limit);
        assert!((w - expected).abs() < 1e-6, "step {k}: {w} rad/s, expected {expected}");
    }
}

#[test]
fn rotation_stage_brakes_at_the_turn_deceleration_then_decays_at_its_gain() {
    let sw = ControllerConfig::default().switching;
    // Near the exit the rate is λ_r·θ; further out √(2·a·θ), whichever is smaller (the limit
    // and the ramp out of the way: a controller that has been turning at the limit).
    for deg in [10.0f64, 20.0, 40.0, 60.0] {
        let angle = deg.to_radians();
        let (mut ctl, _) = controller_and_view(ControllerKind::Switched, &turned_about_target(angle));
        // Enter the rotation stage far away, turning at the limit, then look at `angle`.
        let (_, far) = controller_and_view(ControllerKind::Switched, &turned_about_target(150f64.to_radians()));
        for _ in 0..60 {
            ctl.step(&far, 0.02);
        }
        let (_, near) = controller_and_view(ControllerKind::Switched, &turned_about_target(angle));
        let out = ctl.step(&near, 0.02);
        let expected = (sw.rotation_gain * angle).min((2.0 * sw.turn_accel * angle).sqrt()).min(sw.turn_rate_limit);
        assert_eq!(out.stage, Stage::Rotation, "{deg}°: still above the exit threshold");
        assert!(
            (out.twist[5] + expected).abs() < 1e-6 * expected,
            "{deg}°: {} rad/s, expected −{expected}",
            out.twist[5]
        );
    }
}

#[test]
fn rotation_stage_corrects_the_offset_while_it_turns() {
    // Turned 90° and shifted 3 cm sideways: the turn goes on, and the image velocity asked for
    // moves the centroid toward the goal's at the hybrid gain.
    let start = turned_about_target(90f64.to_radians()) * Isometry3::translation(0.03, 0.0, 0.0);
    let (mut ctl, obs) = controller_and_view(ControllerKind::Switched, &start);
    let out = ctl.step(&obs, 0.02);
    assert_eq!(out.stage, Stage::Rotation);
    // The rig moves toward the goal: its velocity has a component along the offset back.
    let back = (start.inverse() * turned_about_target(90f64.to_radians())).translation.vector.normalize();
    let v = Vector3::new(out.twist[0], out.twist[1], out.twist[2]);
    let p = servo_sim::rig_from_cube_goal().translation.vector;
    let lateral =
        v - (start.inverse() * world_from_rig_goal()).rotation * p.cross(&Vector3::new(0.0, 0.0, out.twist[5]));
    assert!(lateral.dot(&back) > 0.0, "no correction of the offset: {lateral:?} against {back:?}");
}

#[test]
fn switched_law_is_the_stereo_law_below_the_rotation_threshold() {
    // Small turns (below rotation_enter_deg) and offsets: the same twists, step for step, as
    // the stereo law at the switched law's hybrid gain.
    let hybrid = ControllerConfig::default().switching.hybrid_gain;
    let mut compared = 0;
    for (k, start) in servo_sim::random_starts(8, 31).iter().enumerate() {
        let a = run_free(
            ControllerConfig { kind: ControllerKind::Switched, ..Default::default() },
            *start,
            static_cube,
            200,
            0.02,
        );
        let b = run_free(
            ControllerConfig { kind: ControllerKind::Stereo, gain: hybrid, ..Default::default() },
            *start,
            static_cube,
            200,
            0.02,
        );
        if a.stages.iter().any(|s| *s != Stage::Hybrid) {
            continue; // a start turned further than rotation_enter_deg
        }
        compared += 1;
        for (i, (x, y)) in a.twists.iter().zip(&b.twists).enumerate() {
            assert!((x - y).norm() <= 1e-12 * y.norm().max(1.0), "start {k}, step {i}: {x:?} against {y:?}");
        }
    }
    assert!(compared >= 4, "only {compared} of 8 random starts stayed below the rotation threshold");
}

#[test]
fn turn_stage_switches_with_hysteresis_on_the_image_rotation() {
    let sw = ControllerConfig::default().switching;
    let at = |deg: f64| controller_and_view(ControllerKind::Switched, &turned_about_target(deg.to_radians())).1;
    let between = 0.5 * (sw.rotation_enter_deg + sw.rotation_exit_deg);
    // From hybrid, a turn between the thresholds stays hybrid; above the entry, rotation.
    let (mut ctl, _) = controller_and_view(ControllerKind::Switched, &world_from_rig_goal());
    assert_eq!(ctl.step(&at(between), 0.02).stage, Stage::Hybrid);
    assert_eq!(ctl.step(&at(sw.rotation_enter_deg + 1.0), 0.02).stage, Stage::Rotation);
    // Once turning, it keeps turning down to the exit threshold, then hands over.
    assert_eq!(ctl.step(&at(between), 0.02).stage, Stage::Rotation);
    assert_eq!(ctl.step(&at(sw.rotation_exit_deg + 0.5), 0.02).stage, Stage::Rotation);
    assert_eq!(ctl.step(&at(sw.rotation_exit_deg - 0.5), 0.02).stage, Stage::Hybrid);
    assert_eq!(ctl.step(&at(between), 0.02).stage, Stage::Hybrid);
    // Negative turns the same way.
    assert_eq!(ctl.step(&at(-sw.rotation_enter_deg - 1.0), 0.02).stage, Stage::Rotation);
}

#[test]
fn strict_law_runs_its_three_stages_in_sequence() {
    let start = half_turn_start() * Isometry3::translation(0.03, -0.02, -0.05);
    let cfg =
        ControllerConfig { kind: ControllerKind::SwitchedStrict, predictor: PredictorKind::None, ..Default::default() };
    let trace = run_free(cfg, start, static_cube, 900, 0.02);
    let mut order: Vec<Stage> = Vec::new();
    for s in &trace.stages {
        if order.last() != Some(s) {
            order.push(*s);
        }
    }
    assert_eq!(order, [Stage::Rotation, Stage::Translation, Stage::Hybrid], "stages {order:?}");
    // Pure rotation: no translation but the one that keeps the target's centre; pure translation: no rotation.
    for (s, t) in trace.stages.iter().zip(&trace.twists) {
        if *s == Stage::Translation {
            assert_eq!((t[3], t[4], t[5]), (0.0, 0.0, 0.0));
        }
        if *s == Stage::Rotation {
            assert_eq!((t[3], t[4]), (0.0, 0.0));
        }
    }
    assert!(trace.final_error() < 0.05, "final error {}", trace.final_error());
}

#[test]
fn switched_law_turns_a_half_turn_near_the_time_the_limits_allow() {
    let sw = ControllerConfig::default().switching;
    let cfg = ControllerConfig { predictor: PredictorKind::None, ..Default::default() };
    let trace = run_free(cfg, half_turn_start(), static_cube, 600, 0.02);
    let last_above = trace.error_px.iter().rposition(|e| *e > 2.0).expect("starts far");
    let time = (last_above + 1) as f64 * 0.02;
    // A half turn at ω_max, ramped up at a and braked at a, takes π/ω_max + ω_max/a: 2.52 s.
    let bound = std::f64::consts::PI / sw.turn_rate_limit + sw.turn_rate_limit / sw.turn_accel;
    assert!(time >= bound - 0.1 && time < bound + 0.4, "converged in {time:.2} s, the limits allow {bound:.2} s");
    assert!(trace.twists.iter().all(|t| t[5].abs() <= sw.turn_rate_limit + 1e-9));
}

#[test]
fn rotation_stage_takes_the_long_way_where_the_wrist_has_no_room_for_the_short_one() {
    // Turned 120°: the short way back is a negative turn (see the ramp test).
    for kind in [ControllerKind::Switched, ControllerKind::SwitchedStrict] {
        let turn_to = |room: Option<[f64; 2]>| {
            let (mut ctl, mut obs) = controller_and_view(kind, &turned_about_target(120f64.to_radians()));
            obs.turn_room = room;
            ctl.step(&obs, 0.02).twist[5]
        };
        assert!(turn_to(None) < 0.0, "{kind:?}: the short way without word of the wrist");
        assert!(turn_to(Some([6.0, 2.5])) < 0.0, "{kind:?}: room both ways: the short way");
        assert!(turn_to(Some([6.0, 1.0])) > 0.0, "{kind:?}: 1 rad of room for a 2.1 rad turn: the long way");
        // No room either way: the short way, and the joint limits stop it where they must.
        assert!(turn_to(Some([1.0, 1.0])) < 0.0, "{kind:?}: no way round: the short way");
    }
}

#[test]
fn strict_law_switches_on_the_error_a_translation_can_correct_with_hysteresis() {
    let sw = ControllerConfig::default().switching;
    // A sideways offset of the rig: an error that a pure translation corrects whole, of
    // 600 px · δx / 0.3 m in every feature.
    let at = |px: f64| {
        let start = world_from_rig_goal() * Isometry3::translation(px * 0.3 / 600.0, 0.0, 0.0);
        controller_and_view(ControllerKind::SwitchedStrict, &start).1
    };
    let (between, below, above) =
        (0.5 * (sw.hybrid_enter_px + sw.hybrid_exit_px), sw.hybrid_enter_px - 5.0, sw.hybrid_exit_px + 5.0);
    let (mut ctl, _) = controller_and_view(ControllerKind::SwitchedStrict, &world_from_rig_goal());
    let stages: Vec<Stage> =
        [between, between, below, between, above, between].iter().map(|px| ctl.step(&at(*px), 0.02).stage).collect();
    assert_eq!(
        stages,
        [
            Stage::Translation, // entered above hybrid_enter_px
            Stage::Translation, // stays until below it
            Stage::Hybrid,
            Stage::Hybrid, // stays until above hybrid_exit_px
            Stage::Translation,
            Stage::Translation,
        ]
    );
    // The translation stage commands no rotation, and moves the rig back toward the goal.
    let (mut ctl, obs) = controller_and_view(
        ControllerKind::SwitchedStrict,
        &(world_from_rig_goal() * Isometry3::translation(0.02, 0.0, 0.0)),
    );
    let t = ctl.step(&obs, 0.02).twist;
    assert_eq!((t[3], t[4], t[5]), (0.0, 0.0, 0.0));
    assert!(t[0] < 0.0 && t[1].abs() < 1e-9 * t[0].abs() && t[2].abs() < 1e-9 * t[0].abs(), "{t:?}");
}

#[test]
fn the_images_rotations_are_averaged_on_the_circle() {
    // One image reads the quadrilateral turned by +179°, the other by −179°: a half turn, which
    // a plain mean of the two angles would call no turn at all.
    let goal = servo_sim::goal();
    let turn = |points: &[Vector2<f64>; 4], deg: f64| {
        let c = points.iter().sum::<Vector2<f64>>() / 4.0;
        let r = nalgebra::Rotation2::new(deg.to_radians());
        points.map(|p| Some(r * (p - c) + c))
    };
    let obs = stereo_servo::servo::Observation {
        left: turn(&goal.left, 179.0),
        right: turn(&goal.right, -179.0),
        ..Default::default()
    };
    for kind in [ControllerKind::Stereo, ControllerKind::Switched, ControllerKind::SwitchedStrict] {
        let cfg = ControllerConfig { kind, predictor: PredictorKind::None, ..Default::default() };
        let out = Ibvs::new(cfg, rig(), goal).unwrap().step(&obs, 0.02);
        assert!((out.image_rotation.abs() - std::f64::consts::PI).abs() < 1e-9, "{kind:?}: {}", out.image_rotation);
        if kind != ControllerKind::Stereo {
            assert_eq!(out.stage, Stage::Rotation, "{kind:?}");
        }
    }
}

#[test]
fn a_turn_at_the_rigs_speed_limit_is_not_taken_for_a_blocked_one() {
    // The strict law asks ω_z = λ·θ, far above the rig's limit on a half turn; the rig turning
    // at its limit is following, not blocked, and the turn must not reverse.
    let sw = ControllerConfig::default().switching;
    for kind in [ControllerKind::SwitchedStrict, ControllerKind::Switched] {
        let (mut ctl, mut obs) = controller_and_view(kind, &turned_about_target(170f64.to_radians()));
        let mut executed = 0.0f64;
        let mut signs = Vec::new();
        for _ in 0..50 {
            obs.rig_twist = Some(Vector6::new(0.0, 0.0, 0.0, 0.0, 0.0, executed));
            let w = ctl.step(&obs, 0.02).twist[5];
            signs.push(w.signum());
            // The rig follows at up to its angular speed limit, ramping at 3 rad/s².
            executed = w.clamp(-sw.turn_rate_limit, sw.turn_rate_limit).clamp(executed - 0.06, executed + 0.06);
        }
        assert!(signs.iter().all(|s| *s == signs[0]), "{kind:?} reversed its turn: {signs:?}");
    }
}

/// The world predictor feeds the target's own motion forward: at the goal (no error to
/// correct) with the target moving at V (rig frame), the stereo law commands the rig to move
/// with it, twist (V, 0), whatever the direction of V and with the command's latency covered or
/// not. (ṡ = J·v + ṡ_target, with ṡ_target = J·(−V, 0): the features stand still for v = (V, 0).)
#[test]
fn the_world_predictors_feed_forward_moves_the_rig_with_the_target() {
    let goal = servo_sim::goal();
    for latency_frames in [0, 1] {
        for v in [
            Vector3::new(0.03, 0.0, 0.0),
            Vector3::new(0.0, -0.02, 0.0),
            Vector3::new(0.0, 0.0, 0.04),
            Vector3::new(0.01, 0.02, -0.015),
        ] {
            let cfg = ControllerConfig {
                kind: ControllerKind::Stereo,
                predictor: PredictorKind::World,
                latency_frames,
                ..Default::default()
            };
            let obs = stereo_servo::servo::Observation {
                left: goal.left.map(Some),
                right: goal.right.map(Some),
                target_velocity: Some(v),
                ..Default::default()
            };
            let t = Ibvs::new(cfg, rig(), goal).unwrap().step(&obs, 0.02).twist;
            let (lin, ang) = (Vector3::new(t[0], t[1], t[2]), Vector3::new(t[3], t[4], t[5]));
            // With one frame of latency the feature is carried ahead by the target's motion over
            // it, an error of V·dt the law corrects at its gain besides: the feed-forward still
            // dominates and points the same way.
            let tol = if latency_frames == 0 { 1e-9 } else { 0.2 };
            assert!((lin - v).norm() <= tol * v.norm(), "latency {latency_frames}, V = {v:?}: v = {lin:?}");
            assert!(ang.norm() <= tol * v.norm() * 10.0, "latency {latency_frames}, V = {v:?}: ω = {ang:?}");
        }
    }
}
