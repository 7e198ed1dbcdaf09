mod common;

use nalgebra::{Isometry3, Matrix3, Matrix6xX, Translation3, UnitQuaternion, Vector3};
use stereo_servo::robot::{urdf, Chain, JointKind, JointLimits, JointSpec, LinkSpec, RobotError};

fn random_q(chain: &Chain, rng: &mut rand_chacha::ChaCha8Rng) -> Vec<f64> {
    chain.limits().iter().map(|l| common::uniform(rng, l.lower.max(-3.0), l.upper.min(3.0))).collect()
}

#[test]
fn prbt_matches_spec_reference_values() {
    let prbt = urdf::prbt();
    assert_eq!(prbt.dof(), 6);
    let flange = prbt.forward(&[0.0; 6], "prbt_flange").unwrap();
    assert!((flange.translation.vector - Vector3::new(0.0, 0.0, 1.0014)).norm() < 1e-12);
    assert!(flange.rotation.angle() < 1e-12, "at q = 0 the flange is a pure translation");
    let flange = prbt.forward(&[0.0, std::f64::consts::FRAC_PI_2, 0.0, 0.0, 0.0, 0.0], "prbt_flange").unwrap();
    assert!((flange.translation.vector - Vector3::new(0.741, 0.0, 0.2604)).norm() < 1e-12, "{flange}");
    let tcp = prbt.forward(&[0.0; 6], "tcp").unwrap();
    assert!((tcp.translation.z - 1.1014).abs() < 1e-12);
    // The cameras: ∓b/2 along the rig's x axis, optical axes parallel to the flange's z.
    let q = [0.3, -0.4, 0.9, 0.2, -0.7, 1.1];
    let flange = prbt.forward(&q, "prbt_flange").unwrap();
    let rig = prbt.forward(&q, "rig").unwrap();
    let left = prbt.forward(&q, "left_camera").unwrap();
    let right = prbt.forward(&q, "right_camera").unwrap();
    assert!(((rig.inverse() * left).translation.vector - Vector3::new(-0.05, 0.0, 0.0)).norm() < 1e-12);
    assert!(((rig.inverse() * right).translation.vector - Vector3::new(0.05, 0.0, 0.0)).norm() < 1e-12);
    assert!((flange.rotation * Vector3::z() - left.rotation * Vector3::z()).norm() < 1e-12);
}

#[test]
fn prbt_limits_come_from_the_urdf() {
    let prbt = urdf::prbt();
    let expected = [2.96706, 2.53073, 2.35620, 2.96706, 2.96706, 3.12414];
    for (l, e) in prbt.limits().iter().zip(expected) {
        assert_eq!(l.upper, e);
        assert_eq!(l.lower, -e);
        assert_eq!(l.velocity, 1.57);
        assert_eq!(l.acceleration, 3.49);
    }
    let err = prbt.check_within_limits(&[0.0, 2.6, 0.0, 0.0, 0.0, 0.0]).unwrap_err();
    assert!(matches!(err, RobotError::OutOfLimit { ref joint_name, .. } if joint_name == "prbt_joint_2"), "{err}");
}

/// The PRBT's equivalent chain with no rotations in the origins.
fn aligned_prbt() -> Chain {
    let z = [0.2604, 0.0, 0.35, 0.0, 0.307, 0.084];
    let axes = [Vector3::z(), Vector3::y(), -Vector3::y(), Vector3::z(), -Vector3::y(), Vector3::z()];
    let names = ["base", "l1", "l2", "l3", "l4", "l5", "flange"];
    let limits = JointLimits { lower: -4.0, upper: 4.0, velocity: 1.57, acceleration: 3.49 };
    let joints = (0..6)
        .map(|i| {
            let translation = Vector3::new(0.0, 0.0, z[i]);
            JointSpec {
                name: format!("j{}", i + 1),
                kind: JointKind::Revolute,
                parent: names[i].into(),
                child: names[i + 1].into(),
                parent_from_joint: Isometry3::from_parts(Translation3::from(translation), UnitQuaternion::identity()),
                axis: axes[i],
                limits,
            }
        })
        .collect();
    let links = names.iter().map(|n| LinkSpec { name: n.to_string(), visuals: vec![] }).collect();
    Chain::new("aligned", links, joints, "test").unwrap()
}

#[test]
fn urdf_and_aligned_forms_agree_over_1000_configurations() {
    let prbt = urdf::prbt();
    let aligned = aligned_prbt();
    let mut rng = common::rng(1);
    for _ in 0..1000 {
        let q = random_q(&prbt, &mut rng);
        let a = prbt.forward(&q, "prbt_flange").unwrap().to_homogeneous();
        let b = aligned.forward(&q, "flange").unwrap().to_homogeneous();
        assert!((a - b).abs().max() < 1e-12, "q = {q:?}\n{a}\n{b}");
    }
}

/// Central differences of FK: linear part from the origin, angular part from (dR/dq)·Rᵀ.
fn numeric_jacobian(chain: &Chain, q: &[f64], link: &str) -> Matrix6xX<f64> {
    let h = 1e-6;
    let mut jac = Matrix6xX::zeros(q.len());
    for i in 0..q.len() {
        let (mut qp, mut qm) = (q.to_vec(), q.to_vec());
        qp[i] += h;
        qm[i] -= h;
        let (tp, tm) = (chain.forward(&qp, link).unwrap(), chain.forward(&qm, link).unwrap());
        let dp = (tp.translation.vector - tm.translation.vector) / (2.0 * h);
        let r = chain.forward(q, link).unwrap().rotation.to_rotation_matrix();
        let dr: Matrix3<f64> =
            (tp.rotation.to_rotation_matrix().matrix() - tm.rotation.to_rotation_matrix().matrix()) / (2.0 * h);
        let w = dr * r.matrix().transpose();
        let omega = Vector3::new(w[(2, 1)] - w[(1, 2)], w[(0, 2)] - w[(2, 0)], w[(1, 0)] - w[(0, 1)]) * 0.5;
        jac.fixed_view_mut::<3, 1>(0, i).copy_from(&dp);
        jac.fixed_view_mut::<3, 1>(3, i).copy_from(&omega);
    }
    jac
}

fn check_jacobians(chain: &Chain, links: &[&str], seed: u64) {
    let mut rng = common::rng(seed);
    for _ in 0..120 {
        let q = random_q(chain, &mut rng);
        for link in links {
            let analytic = chain.jacobian_root(&q, link).unwrap();
            let numeric = numeric_jacobian(chain, &q, link);
            let rel = (&analytic - &numeric).norm() / analytic.norm();
            assert!(rel <= 1e-6, "{link} at {q:?}: relative error {rel:e}");
            // The local Jacobian is the root one with both halves rotated into the link.
            let r = chain.forward(&q, link).unwrap().rotation.inverse().to_rotation_matrix();
            let local = chain.jacobian_local(&q, link).unwrap();
            let mut expected = numeric.clone();
            expected.fixed_rows_mut::<3>(0).copy_from(&(r.matrix() * numeric.fixed_rows::<3>(0)));
            expected.fixed_rows_mut::<3>(3).copy_from(&(r.matrix() * numeric.fixed_rows::<3>(3)));
            let rel = (&local - &expected).norm() / local.norm();
            assert!(rel <= 1e-6, "{link} local at {q:?}: relative error {rel:e}");
        }
    }
}

#[test]
fn prbt_jacobians_match_central_differences() {
    check_jacobians(&urdf::prbt(), &["prbt_flange", "tcp", "rig", "left_camera", "prbt_link_4"], 2);
}

fn ur5() -> Chain {
    urdf::load(&common::data("ur5.urdf"), 15.0, &Default::default()).unwrap().chain
}

#[test]
fn second_arm_loads_and_its_jacobians_match_central_differences() {
    let ur5 = ur5();
    assert_eq!(ur5.dof(), 6);
    assert_eq!(ur5.root(), "base");
    check_jacobians(&ur5, &["tool0", "l3"], 3);
}

#[test]
fn second_arm_matches_its_dh_parameters() {
    let a = [0.0, -0.425, -0.39225, 0.0, 0.0, 0.0];
    let d = [0.089159, 0.0, 0.0, 0.10915, 0.09465, 0.0823];
    let alpha = [std::f64::consts::FRAC_PI_2, 0.0, 0.0, std::f64::consts::FRAC_PI_2, -std::f64::consts::FRAC_PI_2, 0.0];
    let ur5 = ur5();
    let mut rng = common::rng(4);
    for _ in 0..200 {
        let q = random_q(&ur5, &mut rng);
        let mut t = Isometry3::identity();
        for i in 0..6 {
            t = t
                * UnitQuaternion::from_axis_angle(&Vector3::z_axis(), q[i])
                * Translation3::new(a[i], 0.0, d[i])
                * UnitQuaternion::from_axis_angle(&Vector3::x_axis(), alpha[i]);
        }
        let fk = ur5.forward(&q, "tool0").unwrap();
        assert!((fk.to_homogeneous() - t.to_homogeneous()).abs().max() < 1e-12);
    }
}

fn load_err(name: &str) -> String {
    let err = urdf::load(&common::data(name), 3.49, &Default::default()).unwrap_err();
    let text = err.to_string();
    assert!(text.contains(name), "the error names the file: {text}");
    text
}

#[test]
fn bad_descriptions_give_clear_errors() {
    let missing = load_err("no_such_robot.urdf");
    assert!(missing.contains("cannot read"), "{missing}");
    let malformed = load_err("malformed.urdf");
    assert!(malformed.contains("not valid URDF"), "{malformed}");
    let branching = load_err("branching.urdf");
    assert!(branching.contains("branch"), "{branching}");
    let looped = load_err("loop.urdf");
    assert!(looped.contains("loop"), "{looped}");
    let planar = load_err("planar.urdf");
    assert!(planar.contains("planar") && planar.contains("slider"), "{planar}");
}

#[test]
fn unknown_links_and_wrong_lengths_are_errors() {
    let prbt = urdf::prbt();
    assert!(matches!(prbt.forward(&[0.0; 6], "nope"), Err(RobotError::UnknownLink(_))));
    assert!(matches!(prbt.forward(&[0.0; 5], "tcp"), Err(RobotError::WrongDof { expected: 6, got: 5 })));
}

#[test]
fn prbt_visuals_are_loaded_with_their_colours() {
    let prbt = urdf::prbt();
    let base = prbt.visuals("base_link").unwrap();
    assert_eq!(base.len(), 1);
    assert!((base[0].rgba[0] - 0.88).abs() < 1e-6);
    let total: usize = prbt.link_names().map(|l| prbt.visuals(l).unwrap().len()).sum();
    assert!(total >= 12, "every link is drawn: {total} shapes");
}

#[test]
fn inverse_kinematics_recovers_reachable_poses_and_rejects_unreachable_ones() {
    let prbt = urdf::prbt();
    let mut rng = common::rng(5);
    for _ in 0..30 {
        let q_true: Vec<f64> =
            prbt.limits().iter().map(|l| common::uniform(&mut rng, l.lower * 0.6, l.upper * 0.6)).collect();
        let target = prbt.forward(&q_true, "rig").unwrap();
        let start: Vec<f64> = q_true.iter().map(|q| q + common::uniform(&mut rng, -0.3, 0.3)).collect();
        let q = prbt.inverse_kinematics("rig", &target, &start).unwrap();
        let reached = prbt.forward(&q, "rig").unwrap();
        assert!((reached.translation.vector - target.translation.vector).norm() < 1e-6);
        assert!((reached.rotation.inverse() * target.rotation).angle() < 1e-6);
        prbt.check_within_limits(&q).unwrap();
    }
    let far = Isometry3::translation(2.0, 0.0, 0.5);
    let err = prbt.inverse_kinematics("tcp", &far, &[0.0; 6]).unwrap_err();
    assert!(matches!(err, RobotError::Unreachable { .. }), "{err}");
    assert!(err.to_string().contains("cannot reach"));
}
