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
    assert!(err.contains("hysteresis"), "{err}");
    let cfg = ControllerConfig { gain: Gain::Constant(-1.0), ..Default::default() };
    assert!(Ibvs::new(cfg, rig(), servo_sim::goal()).is_err());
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
