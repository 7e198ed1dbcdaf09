//! Properties of the math, over inputs proptest draws (and shrinks to a smallest failing case):
//! round trips (distortion, pixels, projection and triangulation, the SE(3) exponential) and
//! symmetries (of the interaction matrix, of the arm's Jacobians under a turn of the base and
//! between two links on one body).
use nalgebra::{Point3, UnitQuaternion, Vector2, Vector3, Vector6};
use proptest::prelude::*;
use stereo_servo::camera::{Distortion, Intrinsics, StereoRig};
use stereo_servo::robot::urdf;
use stereo_servo::servo::interaction::{point, rig_to_camera, skew, stereo_point};
use stereo_servo::servo::lie::exp_twist;

/// 256 cases each, from a fixed seed so that CI is repeatable (set PROPTEST_RNG_SEED, and
/// PROPTEST_CASES, for other and deeper runs); failures are reported, not written into the tree.
fn config() -> ProptestConfig {
    let mut c = ProptestConfig { cases: 256, failure_persistence: None, ..ProptestConfig::default() };
    if std::env::var_os("PROPTEST_RNG_SEED").is_none() {
        c.rng_seed = proptest::test_runner::RngSeed::Fixed(2026);
    }
    if let Some(n) = std::env::var("PROPTEST_CASES").ok().and_then(|v| v.parse().ok()) {
        c.cases = n;
    }
    c
}

/// Lenses of a realistic range, monotonic over the normalized disc of radius 0.6.
fn lens() -> impl Strategy<Value = Distortion> {
    (-0.3..0.1f64, -0.05..0.1f64, -0.002..0.002f64, -0.002..0.002f64, -0.01..0.01f64)
        .prop_map(|(k1, k2, p1, p2, k3)| Distortion { k1, k2, p1, p2, k3 })
}

fn camera() -> impl Strategy<Value = Intrinsics> {
    (300.0..1200.0f64, 0.9..1.1f64, -20.0..20.0f64, -20.0..20.0f64, lens()).prop_map(|(fx, aspect, dx, dy, d)| {
        Intrinsics { width: 640, height: 480, fx, fy: fx * aspect, cx: 319.5 + dx, cy: 239.5 + dy, distortion: d }
    })
}

fn unit_vector() -> impl Strategy<Value = Vector3<f64>> {
    (-1.0..1.0f64, -1.0..1.0f64, -1.0..1.0f64)
        .prop_filter("not too short", |(x, y, z)| x * x + y * y + z * z > 1e-2)
        .prop_map(|(x, y, z)| Vector3::new(x, y, z).normalize())
}

fn twist() -> impl Strategy<Value = Vector6<f64>> {
    prop::array::uniform6(-2.0..2.0f64).prop_map(Vector6::from)
}

fn joints() -> impl Strategy<Value = Vec<f64>> {
    prop::collection::vec(-2.3..2.3f64, 6)
}

proptest! {
    #![proptest_config(config())]

    #[test]
    fn undistortion_inverts_distortion(d in lens(), r in 0.0..0.6f64, a in 0.0..std::f64::consts::TAU) {
        let p = Vector2::new(r * a.cos(), r * a.sin());
        let back = d.undistort(d.distort(p)).expect("invertible inside the disc");
        prop_assert!((back - p).norm() < 1e-10, "{p:?} → {back:?}");
    }

    #[test]
    fn pixels_and_normalized_coordinates_round_trip(c in camera(), r in 0.0..0.6f64, a in 0.0..std::f64::consts::TAU) {
        // Inside the disc where the lenses drawn are invertible (a wide short-focal camera's
        // image corners may lie beyond it: there the lens folds back and no inverse exists).
        let n0 = Vector2::new(r * a.cos(), r * a.sin());
        let px = c.pixel_from_normalized(n0);
        let n = c.normalized_from_pixel(px).expect("invertible inside the disc");
        prop_assert!((n - n0).norm() < 1e-10, "{n0:?} → {n:?}");
        let again = c.pixel_from_normalized(n);
        prop_assert!((again - px).norm() < 1e-7, "{px:?} → {again:?}");
        let p = c.unproject(px, 0.7).unwrap();
        prop_assert!((p.z - 0.7).abs() < 1e-12);
        prop_assert!((c.project(&p).unwrap() - px).norm() < 1e-7);
    }

    #[test]
    fn triangulation_inverts_stereo_projection(
        c in camera(), baseline in 0.03..0.3f64, x in -0.2..0.2f64, y in -0.15..0.15f64, z in 0.2..2.0f64
    ) {
        let c = Intrinsics { distortion: Distortion::default(), ..c };
        let rig = StereoRig::new(c, baseline).unwrap();
        let p = Point3::new(x, y, z);
        let (l, r) = rig.project(&p).unwrap();
        let t = rig.triangulate(l, r).unwrap();
        prop_assert!((t.point_in_rig - p).norm() < 1e-9 * z * z, "{p:?} → {:?}", t.point_in_rig);
    }

    #[test]
    fn the_exponential_is_a_one_parameter_group(xi in twist(), a in -1.0..1.0f64, b in -1.0..1.0f64) {
        // exp(a ξ) exp(b ξ) = exp((a + b) ξ), and exp(ξ) exp(−ξ) = identity.
        let ab = exp_twist(&xi, a) * exp_twist(&xi, b);
        let sum = exp_twist(&xi, a + b);
        prop_assert!((ab.translation.vector - sum.translation.vector).norm() < 1e-12);
        prop_assert!(ab.rotation.angle_to(&sum.rotation) < 1e-12);
        let id = exp_twist(&xi, a) * exp_twist(&(-xi), a);
        prop_assert!(id.translation.vector.norm() < 1e-12 && id.rotation.angle() < 1e-12);
    }

    #[test]
    fn the_skew_matrix_is_the_cross_product(a in unit_vector(), b in unit_vector(), s in -3.0..3.0f64) {
        let k = skew(&(a * s));
        prop_assert!((k * b - (a * s).cross(&b)).norm() < 1e-14);
        prop_assert!((k + k.transpose()).norm() == 0.0);
    }

    #[test]
    fn a_point_does_not_move_under_motion_along_its_own_ray(
        x in -0.6..0.6f64, y in -0.5..0.5f64, z in 0.1..3.0f64, s in -1.0..1.0f64
    ) {
        // Turning about the ray through the point, or moving along it, leaves its image fixed.
        let ray = Vector3::new(x, y, 1.0);
        let l = point(x, y, z);
        let turn = Vector6::new(0.0, 0.0, 0.0, ray.x * s, ray.y * s, ray.z * s);
        let slide = Vector6::new(ray.x * s, ray.y * s, ray.z * s, 0.0, 0.0, 0.0);
        prop_assert!((l * turn).norm() < 1e-12 && (l * slide).norm() < 1e-12);
    }

    #[test]
    fn the_stereo_matrix_is_two_camera_matrices_moved_to_the_rig(
        xl in -0.5..0.5f64, y in -0.4..0.4f64, z in 0.2..2.0f64, b in 0.03..0.3f64, v in twist()
    ) {
        // A rig twist seen by each camera: the camera's own twist through W(r); W(r)W(−r) = I.
        let (rl, rr) = (Vector3::new(-b / 2.0, 0.0, 0.0), Vector3::new(b / 2.0, 0.0, 0.0));
        let xr = xl - b / z;
        let j = stereo_point((xl, y), (xr, y), z, &rl, &rr);
        let cam_l = rig_to_camera(&rl) * v;
        let cam_r = rig_to_camera(&rr) * v;
        let expect_l = point(xl, y, z) * cam_l;
        let expect_r = point(xr, y, z) * cam_r;
        let got = j * v;
        prop_assert!((got.fixed_rows::<2>(0) - expect_l).norm() < 1e-12);
        prop_assert!((got.fixed_rows::<2>(2) - expect_r).norm() < 1e-12);
        prop_assert!((rig_to_camera(&rl) * rig_to_camera(&(-rl)) - nalgebra::Matrix6::identity()).norm() < 1e-15);
    }

    #[test]
    fn turning_the_base_turns_the_jacobian(q in joints(), a in -0.5..0.5f64) {
        // FK(q + a·e1) = Rz(a)·FK(q) for the PRBT (joint 1 turns about the base's z axis through
        // the origin), so J_root(q + a·e1) = Rz(a)·J_root(q), both halves.
        let arm = urdf::prbt();
        let mut turned = q.clone();
        turned[0] += a;
        let (j0, j1) = (arm.jacobian_root(&q, "tcp").unwrap(), arm.jacobian_root(&turned, "tcp").unwrap());
        let rz = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), a);
        for c in 0..6 {
            let (lin, ang) = (j0.fixed_view::<3, 1>(0, c).into_owned(), j0.fixed_view::<3, 1>(3, c).into_owned());
            prop_assert!((rz * lin - j1.fixed_view::<3, 1>(0, c)).norm() < 1e-12);
            prop_assert!((rz * ang - j1.fixed_view::<3, 1>(3, c)).norm() < 1e-12);
        }
    }

    #[test]
    fn two_links_on_one_body_share_the_angular_jacobian_and_transport_the_linear_one(q in joints()) {
        // rig and tcp are both fixed to the flange: ω equal, v_tcp = v_rig + ω × (p_tcp − p_rig).
        let arm = urdf::prbt();
        let (jr, jt) = (arm.jacobian_root(&q, "rig").unwrap(), arm.jacobian_root(&q, "tcp").unwrap());
        let d = arm.forward(&q, "tcp").unwrap().translation.vector - arm.forward(&q, "rig").unwrap().translation.vector;
        for c in 0..6 {
            let w = jr.fixed_view::<3, 1>(3, c).into_owned();
            prop_assert!((w - jt.fixed_view::<3, 1>(3, c)).norm() < 1e-12);
            let v = jr.fixed_view::<3, 1>(0, c) + w.cross(&d);
            prop_assert!((v - jt.fixed_view::<3, 1>(0, c)).norm() < 1e-12);
        }
        // And the local Jacobian is the root one seen from the link.
        let jl = arm.jacobian_local(&q, "tcp").unwrap();
        let r = arm.forward(&q, "tcp").unwrap().rotation.inverse();
        for c in 0..6 {
            prop_assert!((r * jt.fixed_view::<3, 1>(0, c) - jl.fixed_view::<3, 1>(0, c)).norm() < 1e-12);
            prop_assert!((r * jt.fixed_view::<3, 1>(3, c) - jl.fixed_view::<3, 1>(3, c)).norm() < 1e-12);
        }
    }

    #[test]
    fn joint_velocities_move_the_link_as_the_jacobian_says(q in joints(), dq in prop::collection::vec(-1.0..1.0f64, 6)) {
        // Central difference of FK along q̇ against J q̇ (position and rotation).
        let arm = urdf::prbt();
        let h = 1e-6;
        let at = |s: f64| {
            let q: Vec<f64> = q.iter().zip(&dq).map(|(a, b)| a + s * b).collect();
            arm.forward(&q, "rig").unwrap()
        };
        let (p, m) = (at(h), at(-h));
        let v = (p.translation.vector - m.translation.vector) / (2.0 * h);
        let w = (p.rotation * m.rotation.inverse()).scaled_axis() / (2.0 * h);
        let j = arm.jacobian_root(&q, "rig").unwrap() * nalgebra::DVector::from_vec(dq.clone());
        prop_assert!((v - j.fixed_rows::<3>(0)).norm() < 1e-7 * (1.0 + v.norm()));
        prop_assert!((w - j.fixed_rows::<3>(3)).norm() < 1e-7 * (1.0 + w.norm()));
    }
}
