//! One control step: 4 points, stereo, switched controller, with the predictor; and the joint
//! mapping (DLS + limits) that follows it.
use criterion::{criterion_group, criterion_main, Criterion};
use nalgebra::{DVector, Isometry3, Point3, Translation3, UnitQuaternion, Vector2, Vector3};
use std::hint::black_box;
use stereo_servo::camera::{Intrinsics, StereoRig};
use stereo_servo::robot::urdf;
use stereo_servo::servo::{joints, Controller, ControllerConfig, Goal, Ibvs, JointConfig, Observation};

fn bench(c: &mut Criterion) {
    let rig = StereoRig::new(Intrinsics::default(), 0.1).unwrap();
    let h = 0.025;
    let corners = [Point3::new(-h, -h, h), Point3::new(h, -h, h), Point3::new(h, h, h), Point3::new(-h, h, h)];
    let goal_pose = Isometry3::from_parts(
        Translation3::new(0.0, 0.0, 0.3),
        UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI),
    );
    let goal = Goal::from_points(&rig, &corners.map(|p| goal_pose * p)).unwrap();
    let now = Isometry3::translation(0.01, 0.02, 0.03) * goal_pose;
    let mut obs = Observation::default();
    for (i, p) in corners.iter().enumerate() {
        let p = now * p;
        for cam in 0..2 {
            let q = p - rig.camera_offset(cam);
            let n = Some(Vector2::new(q.x / q.z, q.y / q.z));
            if cam == 0 {
                obs.left[i] = n
            } else {
                obs.right[i] = n
            }
        }
    }
    let mut ctl = Ibvs::new(ControllerConfig::default(), rig, goal).unwrap();
    c.bench_function("control step (stereo, switched, world predictor)", |b| {
        b.iter(|| ctl.step(black_box(&obs), 0.02))
    });

    let prbt = urdf::prbt();
    let limits = prbt.limits();
    let q = [0.0, 0.6, 1.6, 0.0, 0.95, 0.0];
    let cfg = JointConfig::default();
    let prev = DVector::zeros(6);
    let twist = ctl.step(&obs, 0.02).twist;
    c.bench_function("twist to limited joint velocities", |b| {
        b.iter(|| {
            let jac = prbt.jacobian_local(black_box(&q), "rig").unwrap();
            let (dq, _) = joints::damped_inverse(&jac, &twist, &cfg);
            joints::limit(&q, &dq, &prev, &limits, 0.02, &cfg)
        })
    });
}

/// The world track: one new sample of a moving cube (50 Hz) and the refit of its motion model,
/// averaged over the samples (with `auto` a tenth of them choose the model anew), against a
/// fixed constant-velocity model as the baseline.
fn track(c: &mut Criterion) {
    use stereo_servo::servo::track::{CubeTrack, MotionModel, TrackerConfig};
    let w = 2.0 * std::f64::consts::PI * 0.1273;
    let at = |k: usize| {
        let t = k as f64 * 0.02;
        (t, Vector3::new(0.5, 0.05 * (w * t).sin(), 0.025))
    };
    for model in [MotionModel::Auto, MotionModel::Sinusoid, MotionModel::Velocity] {
        let mut track = CubeTrack::new(TrackerConfig { model, ..Default::default() });
        let mut k = 0;
        while k < 300 {
            let (t, p) = at(k);
            track.push(t, p);
            k += 1;
        }
        c.bench_function(&format!("world track: push and refit, 6 s window, model {}", model.as_str()), |b| {
            b.iter(|| {
                let (t, p) = at(k);
                track.push(black_box(t), black_box(p));
                k += 1;
            })
        });
    }
}

criterion_group!(benches, bench, track);
criterion_main!(benches);
