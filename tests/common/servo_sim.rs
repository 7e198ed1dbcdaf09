//! A free-flying stereo rig servoing on exact projections of the cube's top-face corners.
#![allow(dead_code)]

use std::collections::VecDeque;

use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector2, Vector3, Vector6};
use stereo_servo::camera::{Intrinsics, StereoRig};
use stereo_servo::servo::{Controller, ControllerConfig, Goal, Ibvs, Observation, Stage, POINTS};

pub const CUBE: f64 = 0.05;

pub fn corners_in_cube() -> [Point3<f64>; POINTS] {
    let h = CUBE / 2.0;
    [Point3::new(-h, -h, h), Point3::new(h, -h, h), Point3::new(h, h, h), Point3::new(-h, h, h)]
}

pub fn rig() -> StereoRig {
    StereoRig::new(Intrinsics::default(), 0.1).unwrap()
}

/// The goal: the rig 0.3 m in front of the cube's centre, looking at its top face.
pub fn rig_from_cube_goal() -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::new(0.0, 0.0, 0.3),
        UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI),
    )
}

pub fn goal() -> Goal {
    let t = rig_from_cube_goal();
    Goal::from_points(&rig(), &corners_in_cube().map(|c| t * c)).unwrap()
}

pub struct Trace {
    pub error_px: Vec<f64>,
    pub world_from_rig: Vec<Isometry3<f64>>,
    pub stages: Vec<Stage>,
    pub twists: Vec<Vector6<f64>>,
}

impl Trace {
    pub fn final_error(&self) -> f64 {
        *self.error_px.last().unwrap()
    }
}

/// Exact features of the corners in both images, or None for any that leave an image; the true
/// depths ride along for the oracle depth policy.
pub fn observe(rig: &StereoRig, rig_from_cube: &Isometry3<f64>) -> Observation {
    let mut obs = Observation::default();
    let mut depth = [0.0; POINTS];
    for (i, c) in corners_in_cube().iter().enumerate() {
        let p = rig_from_cube * c;
        depth[i] = p.z;
        for cam in 0..2 {
            let pc = p - rig.camera_offset(cam);
            let intr = rig.camera(cam);
            if intr.project(&pc).is_some_and(|pix| intr.contains(&pix, 0.0)) {
                let n = Some(Vector2::new(pc.x / pc.z, pc.y / pc.z));
                if cam == 0 {
                    obs.left[i] = n;
                } else {
                    obs.right[i] = n;
                }
            }
        }
    }
    obs.true_depth = Some(depth);
    obs
}

/// Runs a controller on a free-flying rig for `steps` of `dt`, with `latency` frames between
/// capture and command; the cube moves as `world_from_cube(t)`.
pub fn run_free(
    config: ControllerConfig,
    world_from_rig: Isometry3<f64>,
    world_from_cube: impl Fn(f64) -> Isometry3<f64>,
    steps: usize,
    dt: f64,
) -> Trace {
    run_free_goal(config, rig_from_cube_goal(), world_from_rig, world_from_cube, steps, dt)
}

/// [`run_free`] with another goal pose of the cube in the rig.
pub fn run_free_goal(
    config: ControllerConfig,
    goal_rig_from_cube: Isometry3<f64>,
    world_from_rig: Isometry3<f64>,
    world_from_cube: impl Fn(f64) -> Isometry3<f64>,
    steps: usize,
    dt: f64,
) -> Trace {
    let rig = rig();
    let goal = Goal::from_points(&rig, &corners_in_cube().map(|c| goal_rig_from_cube * c)).unwrap();
    let mut ctl = Ibvs::new(config, rig, goal).unwrap();
    let mut pending: VecDeque<Vector6<f64>> = (0..config.latency_frames).map(|_| Vector6::zeros()).collect();
    let mut pose = world_from_rig;
    let mut trace = Trace { error_px: vec![], world_from_rig: vec![], stages: vec![], twists: vec![] };
    for k in 0..steps {
        let t = k as f64 * dt;
        let rig_from_cube = pose.inverse() * world_from_cube(t);
        let obs = observe(&rig, &rig_from_cube);
        let mut err: f64 = 0.0;
        for i in 0..POINTS {
            for (m, g) in [(obs.left[i], goal.left[i]), (obs.right[i], goal.right[i])] {
                err = err.max(m.map_or(f64::INFINITY, |m| (m - g).norm() * 600.0));
            }
        }
        let out = ctl.step(&obs, dt);
        pending.push_back(out.twist);
        let applied = pending.pop_front().unwrap();
        pose *= stereo_servo::servo::exp_twist(&applied, dt);
        trace.error_px.push(err);
        trace.world_from_rig.push(pose);
        trace.stages.push(out.stage);
        trace.twists.push(out.twist);
    }
    trace
}

pub fn static_cube(_t: f64) -> Isometry3<f64> {
    Isometry3::identity()
}

/// world_from_rig at the goal for a cube at the world origin.
pub fn world_from_rig_goal() -> Isometry3<f64> {
    rig_from_cube_goal().inverse()
}

/// Random start poses around the goal with all corners in view of both cameras.
pub fn random_starts(n: usize, seed: u64) -> Vec<Isometry3<f64>> {
    let mut rng = super::rng(seed);
    let rig = rig();
    let mut starts = Vec::new();
    while starts.len() < n {
        let u = |rng: &mut _, a: f64| super::uniform(rng, -a, a);
        let perturb = Isometry3::from_parts(
            Translation3::new(u(&mut rng, 0.06), u(&mut rng, 0.06), u(&mut rng, 0.08)),
            UnitQuaternion::from_euler_angles(
                u(&mut rng, 15f64.to_radians()),
                u(&mut rng, 15f64.to_radians()),
                u(&mut rng, 40f64.to_radians()),
            ),
        );
        let start = world_from_rig_goal() * perturb;
        let obs = observe(&rig, &start.inverse());
        if obs.left.iter().chain(obs.right.iter()).all(|f| f.is_some()) {
            starts.push(start);
        }
    }
    starts
}
