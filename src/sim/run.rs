//! The closed loop: world → renderer → vision → controller → joints → world, one fixed control
//! period at a time, with the phases of a grasp (servo, approach, grasp, lift).

use std::collections::VecDeque;

use nalgebra::{
    DVector, Isometry3, Matrix6xX, Point2, Point3, Translation3, UnitQuaternion, Vector2, Vector3, Vector6,
};

use super::scenario::{Platform, Scenario, SourceKind, TaskKind};
use super::world::{cube_object, face_corners, push_arm, table_object, Table};
use crate::camera::{Intrinsics, StereoRig};
use crate::render::{sensor::PixelNoise, PixelFormat, RenderConfig, Renderer, Scene, Submission, ViewId};
use crate::robot::{urdf, Chain, RobotError};
use crate::servo::{joints, Controller, FreeFlyer, Goal, Ibvs, Observation, PredictorKind, Stage, POINTS};
use crate::vision::{FeatureSource, IdealSource, PixelPipeline, StereoMeasurement, Truth};

/// Why a run could not start.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum SimError {
    #[error(transparent)]
    Robot(#[from] RobotError),
    #[error("the start pose cannot be reached: {0}")]
    StartUnreachable(RobotError),
    #[error("the pre-grasp pose cannot be reached: {0}")]
    GoalUnreachable(RobotError),
    #[error("the pre-place pose above the fixture at ({0:.3}, {1:.3}) cannot be reached within the joint limits at any quarter turn: move the fixture (fixture.position) closer to the arm")]
    PlaceUnreachable(f64, f64),
    #[error("the robot description has no '{0}' link (the simulator needs 'rig' and 'tcp')")]
    MissingLink(String),
    #[error("at the start, corner {corner} of the cube is not in view of the {camera} camera: move the cube or change task.start_offset")]
    NotInView { corner: usize, camera: &'static str },
    #[error("the renderer: {0}")]
    Render(#[from] crate::render::RenderError),
    #[error("invalid setting: {0}")]
    Invalid(String),
}

/// Phase of the task.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Phase {
    Servo,
    Approach,
    Lift,
    /// Assembly: carrying the cube to the taught place location above the fixture.
    Transfer,
    /// Assembly: visual servo on the fixture's seat, the cube in the gripper.
    Place,
    /// Assembly: lowering the cube onto the seat along the tool axis.
    Insert,
    /// Assembly: the gripper opened; moving up and away.
    Retreat,
    Done,
}

impl Phase {
    pub fn as_str(&self) -> &'static str {
        match self {
            Phase::Servo => "servo",
            Phase::Approach => "approach",
            Phase::Lift => "lift",
            Phase::Transfer => "transfer",
            Phase::Place => "place",
            Phase::Insert => "insert",
            Phase::Retreat => "retreat",
            Phase::Done => "done",
        }
    }
}

/// Everything recorded about one control step (one row of log.csv).
#[derive(Debug, Clone)]
pub struct StepRecord {
    pub t: f64,
    pub phase: Phase,
    pub stage: &'static str,
    pub q: [f64; 6],
    pub dq: [f64; 6],
    pub world_from_flange: Option<Isometry3<f64>>,
    /// The true camera rig (off the robot description's `rig` frame by any hand–eye error).
    pub world_from_rig: Isometry3<f64>,
    pub world_from_cube: Isometry3<f64>,
    /// The fixture block (assembly tasks).
    pub world_from_fixture: Option<Isometry3<f64>>,
    /// Measured (ul, vl, ur, vr) per corner, NaN where missing: the cube's top face, or in the
    /// place phases the fixture's seat.
    pub measured: [[f64; 4]; POINTS],
    /// Exact projections, NaN where outside an image or behind a camera.
    pub truth: [[f64; 4]; POINTS],
    pub depth: [f64; POINTS],
    pub depth_true: [f64; POINTS],
    /// Feature error (SPEC §10), NaN when a feature is missing.
    pub err_px: f64,
    pub cond: f64,
    pub twist: Vector6<f64>,
}

/// Events and results of a run.
#[derive(Debug, Clone, Default)]
pub struct RunOutcome {
    pub renderer: String,
    pub grasped: bool,
    pub grasp_position_error_mm: Option<f64>,
    pub grasp_orientation_error_deg: Option<f64>,
    pub approach_started_s: Option<f64>,
    pub grasp_time_s: Option<f64>,
    pub target_lost_s: Option<f64>,
    pub events: Vec<(f64, String)>,
    /// The desired features in pixels (ul, vl, ur, vr) per corner.
    pub goal_px: [[f64; 4]; POINTS],
    /// Assembly: the cube sits on the seat within the fixture's tolerances.
    pub placed: bool,
    /// Assembly: where the cube came to rest on the seat (horizontal distance of its centre from
    /// the seat's centre, and its turn about the vertical modulo a quarter turn).
    pub placement_position_error_mm: Option<f64>,
    pub placement_orientation_error_deg: Option<f64>,
    pub place_servo_started_s: Option<f64>,
    pub insert_started_s: Option<f64>,
    /// When the gripper opened on the seat, and when the arm was clear of it (the cycle time).
    pub place_time_s: Option<f64>,
    pub cycle_time_s: Option<f64>,
    /// The place servo's desired features (the fixture's seat) in pixels.
    pub place_goal_px: Option<[[f64; 4]; POINTS]>,
}

/// The frames a run renders, if asked: (step, left, right, external).
pub type FrameSink<'a> = &'a mut dyn FnMut(usize, &image::GrayImage, &image::GrayImage, Option<&image::RgbaImage>);

struct Views {
    left: ViewId,
    right: ViewId,
    external: Option<ViewId>,
}

/// World-frame position of the cube's centre, with a least-squares quadratic (constant
/// acceleration) over a sliding window of the last second, to predict where it will be.
#[derive(Default)]
struct CubeTrack {
    samples: VecDeque<(f64, Vector3<f64>)>,
}

impl CubeTrack {
    const WINDOW: usize = 15;

    fn push(&mut self, t: f64, p: Vector3<f64>) {
        self.samples.push_back((t, p));
        while self.samples.len() > Self::WINDOW {
            self.samples.pop_front();
        }
    }

    /// The predicted position at time `t` (a quadratic fit; linear or constant with few samples).
    fn predict(&self, t: f64) -> Option<Vector3<f64>> {
        let n = self.samples.len();
        let (t_last, p_last) = *self.samples.back()?;
        if n < 3 {
            return Some(p_last);
        }
        // Fit p(τ) = a + b·τ + c·τ² with τ = time − t_last, per axis (normal equations).
        let degree = if n >= 10 { 3 } else { 2 };
        let mut m = nalgebra::DMatrix::<f64>::zeros(n, degree);
        let mut y = nalgebra::DMatrix::<f64>::zeros(n, 3);
        for (k, (ts, p)) in self.samples.iter().enumerate() {
            let tau = ts - t_last;
            for d in 0..degree {
                m[(k, d)] = tau.powi(d as i32);
            }
            for a in 0..3 {
                y[(k, a)] = p[a];
            }
        }
        let coef = m.clone().svd(true, true).solve(&y, 1e-12).ok()?;
        let tau = t - t_last;
        let mut out = Vector3::zeros();
        for a in 0..3 {
            out[a] = (0..degree).map(|d| coef[(d, a)] * tau.powi(d as i32)).sum();
        }
        Some(out)
    }
}

/// The place phases of an assembly: the seat's goal image, its own vision and controller, and
/// the track of the fixture. The seat frame is where the cube's centre sits when placed: the
/// fixture's frame raised by half the fixture and half the cube.
struct Place {
    /// Which way round the gripper holds the cube over the seat (a quarter turn about the vertical).
    turn: f64,
    seat_from_rig_goal: Isometry3<f64>,
    fixture_from_seat: Isometry3<f64>,
    /// The taught place location: the pre-place rig pose over the fixture where it starts.
    world_from_rig_preplace: Isometry3<f64>,
    goal_px: [[f64; 4]; POINTS],
    controller: Ibvs,
    source: Box<dyn FeatureSource>,
    track: CubeTrack,
    lost: bool,
    transfer_from: Option<f64>,
    settled_since: Option<f64>,
    insert: Option<(f64, Isometry3<f64>)>,
    /// The cube on the seat, in the fixture frame, once released.
    fixture_from_cube: Option<Isometry3<f64>>,
}

/// Triangulates a top face's corners (through the camera model) and tracks its centre in world.
fn track_face(track: &mut CubeTrack, rig: &StereoRig, t: f64, m: &StereoMeasurement, world_from_rig: &Isometry3<f64>) {
    let mut pts = Vec::with_capacity(POINTS);
    for i in 0..POINTS {
        if let (Some(l), Some(r)) = (m.left[i], m.right[i]) {
            if let Ok(tri) = rig.triangulate(l, r) {
                pts.push(world_from_rig * tri.point_in_rig);
            }
        }
    }
    if pts.len() == POINTS {
        let centre = pts.iter().map(|p| p.coords).sum::<Vector3<f64>>() / POINTS as f64;
        track.push(t, centre);
    }
}

/// An object's pose at time `at` as the vision predicts it: the orientation the converged servo
/// implies (the rig sits at `object_from_rig_goal`), the position from the tracked centre of the
/// top face, which lies `top_above_origin` above the object's origin.
fn predicted_pose(
    world_from_rig_at_convergence: &Isometry3<f64>,
    object_from_rig_goal: &Isometry3<f64>,
    track: &CubeTrack,
    top_above_origin: f64,
    at: f64,
) -> Isometry3<f64> {
    let mut est = world_from_rig_at_convergence * object_from_rig_goal.inverse();
    if let Some(p) = track.predict(at) {
        est.translation.vector = p - est.rotation * Vector3::new(0.0, 0.0, top_above_origin);
    }
    est
}

/// Records a servo's change between tracking and lost (`what` it servos on) as an event; true
/// when it was lost at this step.
fn note_lost(events: &mut Vec<(f64, String)>, lost: &mut bool, now_lost: bool, t: f64, what: &str) -> bool {
    let was_lost = std::mem::replace(lost, now_lost);
    if now_lost && !was_lost {
        events.push((t, format!("{what} lost: the arm stops")));
    } else if was_lost && !now_lost {
        events.push((t, format!("{what} found again: servoing resumes")));
    }
    now_lost && !was_lost
}

fn nan4() -> [f64; 4] {
    [f64::NAN; 4]
}

fn pose_error(current: &Isometry3<f64>, target: &Isometry3<f64>) -> (Vector3<f64>, Vector3<f64>) {
    (
        target.translation.vector - current.translation.vector,
        (target.rotation * current.rotation.inverse()).scaled_axis(),
    )
}

/// The views a frame renders, each with its world-from-camera pose (optical frame).
type ViewList = Vec<(ViewId, Isometry3<f64>)>;

/// One run of a scenario.
pub struct Simulator<'r> {
    pub scenario: Scenario,
    chain: Option<Chain>,
    rig_link: usize,
    flange_link: Option<usize>,
    renderer: Option<&'r mut Renderer>,
    views: Option<Views>,
    /// With a distorted lens: the pinhole camera the views render with, and the remap to the lens.
    lens: Option<(Intrinsics, crate::camera::remap::Remap)>,
    source: Box<dyn FeatureSource>,
    controller: Ibvs,
    noise: PixelNoise,
    /// True cameras (rendering, truth) and the controller's model of them.
    true_rig: StereoRig,
    model_rig: StereoRig,
    table: Table,
    /// The true camera rig in the modelled `rig` frame (the hand–eye error).
    mount: Isometry3<f64>,
    /// cube_from_rig at the pre-grasp pose, and rig_from_tcp.
    cube_from_rig_goal: Isometry3<f64>,
    rig_from_tcp: Isometry3<f64>,
    /// Which of the cube's four sides the fingers close on (a turn about the cube's z axis).
    grasp_turn: f64,
    goal_px: [[f64; 4]; POINTS],
    // state
    step: usize,
    q: Vec<f64>,
    dq: DVector<f64>,
    flyer: FreeFlyer,
    phase: Phase,
    pending: VecDeque<Vector6<f64>>,
    /// The rig's twist over the last control period.
    executed: Vector6<f64>,
    /// Whether the controller reported the target lost at the last step.
    lost: bool,
    settled_since: Option<f64>,
    approach: Option<(f64, Isometry3<f64>)>,
    cube_track: CubeTrack,
    tcp_from_cube: Option<Isometry3<f64>>,
    lift_from: Option<(f64, Isometry3<f64>)>,
    place: Option<Place>,
    /// The next frame, submitted before this frame's vision and control ran (see
    /// `Simulator::predicted_frame`), with the scene and views it was rendered from: used only
    /// if the next step's scene and views turn out equal to them.
    speculative: Option<(Scene, ViewList, Submission)>,
    render_ahead: bool,
    pub outcome: RunOutcome,
}

impl<'r> Simulator<'r> {
    /// Prepares a run. `renderer` is needed unless the scenario uses the ideal feature source.
    pub fn new(scenario: Scenario, renderer: Option<&'r mut Renderer>, external_view: bool) -> Result<Self, SimError> {
        let sc = &scenario;
        let true_cam = sc.camera.intrinsics();
        let true_rig = StereoRig::new(true_cam, sc.camera.baseline_m).map_err(|e| SimError::Invalid(e.to_string()))?;
        let model_rig = StereoRig::new(sc.controller_camera(), sc.controller_baseline())
            .map_err(|e| SimError::Invalid(e.to_string()))?;
        let chain = match sc.robot.platform {
            Platform::Free => None,
            Platform::Arm => Some(if sc.robot.urdf == "builtin" {
                let mut c = urdf::prbt();
                c.set_acceleration_limit(sc.robot.acceleration_limit);
                c
            } else {
                urdf::load(std::path::Path::new(&sc.robot.urdf), sc.robot.acceleration_limit)?
            }),
        };
        let link = |c: &Chain, n: &str| c.link_index(n).map_err(|_| SimError::MissingLink(n.to_string()));
        let (rig_link, flange_link, rig_from_tcp) = match &chain {
            Some(c) => {
                if c.dof() != 6 {
                    return Err(SimError::Invalid(format!("the arm has {} joints; the simulator logs six", c.dof())));
                }
                let (r, t) = (link(c, "rig")?, link(c, "tcp")?);
                let q0 = vec![0.0; c.dof()];
                let rig_from_tcp = c.forward_index(&q0, r).inverse() * c.forward_index(&q0, t);
                (r, c.link_index("prbt_flange").ok(), rig_from_tcp)
            }
            // A free rig carries the same mount: tcp 0.055 m along +y and 0.06 m along +z.
            None => (0, None, Isometry3::translation(0.0, 0.055, 0.06)),
        };
        // Pre-grasp: the tool centre point `standoff` above the cube's centre, tool z down, the
        // fingers across one of the cube's four sides: the one that leaves the joints furthest
        // from their limits (the cube looks the same to the gripper every quarter turn).
        let world_from_cube0 = sc.world_from_cube(0.0);
        let mut grasp_turn = 0.0;
        if let Some(c) = &chain {
            grasp_turn = roomiest_turn(c, &world_from_cube0, sc.task.standoff_m, &rig_from_tcp, &sc.robot.seed)
                .ok_or_else(|| {
                    SimError::GoalUnreachable(RobotError::Unreachable {
                        link: "rig".into(),
                        target: format!(
                            "the pre-grasp pose above the cube at ({:.3}, {:.3})",
                            sc.cube.position[0], sc.cube.position[1]
                        ),
                        residual: f64::NAN,
                    })
                })?;
        }
        let cube_from_rig_goal = cube_from_tcp(sc.task.standoff_m, grasp_turn) * rig_from_tcp.inverse();
        // The goal image is taught by showing: the true cameras' view at the pre-grasp pose, read
        // through the controller's camera model.
        let corners = face_corners(sc.cube.size_m);
        // The cameras sit where the mount really puts them (a hand–eye error moves them off the
        // robot description's `rig` frame, which is all the controller knows).
        let mount = sc.calibration.model_rig_from_true_rig();
        let rig_from_cube_goal = mount.inverse() * cube_from_rig_goal.inverse();
        let mut goal_px = [nan4(); POINTS];
        let (mut left_px, mut right_px) = ([Point2::origin(); POINTS], [Point2::origin(); POINTS]);
        for (i, c) in corners.iter().enumerate() {
            let (l, r) = true_rig
                .project(&(rig_from_cube_goal * c))
                .ok_or_else(|| SimError::Invalid("goal behind the cameras".into()))?;
            goal_px[i] = [l.x, l.y, r.x, r.y];
            left_px[i] = l;
            right_px[i] = r;
        }
        let goal = goal_from_pixels(&model_rig, &left_px, &right_px)
            .ok_or_else(|| SimError::Invalid("the goal image cannot be read through the camera model".into()))?;
        let mut controller_cfg = sc.controller;
        controller_cfg.latency_frames = sc.latency_frames;
        let controller = Ibvs::new(controller_cfg, model_rig, goal).map_err(SimError::Invalid)?;

        // Start pose: relative to the pre-grasp rig pose.
        let r = sc.task.start_rotation_deg.map(f64::to_radians);
        let goal_rig_from_start = Isometry3::from_parts(
            Translation3::from(Vector3::from(sc.task.start_offset)),
            UnitQuaternion::from_euler_angles(r[0], r[1], r[2]),
        );
        let mut world_from_rig0 = world_from_cube0 * cube_from_rig_goal * goal_rig_from_start;
        let q = match &chain {
            Some(c) => {
                // The pre-grasp pose must be reachable too, or the task is impossible; the start is
                // solved from it, so that both lie on the same branch of the arm.
                let pre = c
                    .inverse_kinematics("rig", &(world_from_cube0 * cube_from_rig_goal), &sc.robot.seed)
                    .map_err(SimError::GoalUnreachable)?;
                if let Some(q) = sc.robot.start_q {
                    c.check_within_limits(&q).map_err(SimError::StartUnreachable)?;
                    world_from_rig0 = c.forward_index(&q, rig_link);
                }
                // A start turned far about the tool axis may need the last joint on its other side,
                // or the wrist flipped (q4 + π, −q5, q6 + π: the same flange pose).
                let mut first_error = None;
                let mut found = None;
                let pi = std::f64::consts::PI;
                let seeds = [(0.0, 1.0, 0.0), (0.0, 1.0, pi), (0.0, 1.0, -pi), (pi, -1.0, pi), (-pi, -1.0, -pi)];
                for (d4, s5, d6) in seeds {
                    if let Some(q) = sc.robot.start_q {
                        found = Some(q.to_vec());
                        break;
                    }
                    let mut seed = pre.clone();
                    let n = c.dof();
                    if n >= 3 {
                        seed[n - 3] += d4;
                        seed[n - 2] *= s5;
                        seed[n - 1] += d6;
                    }
                    match c.inverse_kinematics("rig", &world_from_rig0, &seed) {
                        Ok(q) => {
                            found = Some(q);
                            break;
                        }
                        Err(e) => {
                            first_error.get_or_insert(e);
                        }
                    }
                }
                match found {
                    Some(q) => q,
                    None => return Err(SimError::StartUnreachable(first_error.expect("tried"))),
                }
            }
            None => vec![0.0; 6],
        };
        for (i, c) in corners.iter().enumerate() {
            let p = (world_from_rig0 * mount).inverse() * world_from_cube0 * c;
            for (cam, name) in [(0, "left"), (1, "right")] {
                let intr = true_rig.camera(cam);
                let seen = intr.project(&(p - true_rig.camera_offset(cam))).filter(|px| intr.contains(px, 2.0));
                if seen.is_none() {
                    return Err(SimError::NotInView { corner: i, camera: name });
                }
            }
        }
        let source: Box<dyn FeatureSource> = match sc.vision.source {
            SourceKind::Pixels => {
                Box::new(PixelPipeline::new(model_rig, sc.vision.detector, sc.vision.row_tolerance_px))
            }
            SourceKind::Ideal => {
                Box::new(IdealSource::new(sc.vision.ideal_noise_px, sc.seed).map_err(SimError::Invalid)?)
            }
        };
        let lens = (!true_cam.distortion.is_zero()).then(|| crate::camera::remap::Remap::distorting(&true_cam));
        let mut renderer = renderer;
        let views = match (&mut renderer, source.needs_images() || external_view) {
            (Some(r), true) => {
                // A distorted lens: render a pinhole image large enough, then remap it (below).
                let render_cam = match &lens {
                    Some((pinhole, _)) => *pinhole,
                    None => true_cam,
                };
                let cfg = RenderConfig::new(render_cam, PixelFormat::Gray, sc.camera.samples);
                let [left, right] = r.add_stereo_views(cfg)?;
                let external = if external_view {
                    Some(r.add_view(RenderConfig::new(Intrinsics::default(), PixelFormat::Rgba, 4))?)
                } else {
                    None
                };
                Some(Views { left, right, external })
            }
            (None, true) => return Err(SimError::Invalid("rendered features need a renderer".into())),
            _ => None,
        };
        let place = match (&sc.fixture, sc.task.kind) {
            (Some(f), TaskKind::Assemble) => {
                let world_from_fixture0 = sc.world_from_fixture(0.0).expect("a fixture");
                let fixture_from_seat = Isometry3::translation(0.0, 0.0, (f.size_m + sc.cube.size_m) / 2.0);
                let seat0 = world_from_fixture0 * fixture_from_seat;
                // The quarter turn over the seat that leaves the joints the most room.
                let turn = match &chain {
                    Some(c) => roomiest_turn(c, &seat0, f.standoff_m, &rig_from_tcp, &sc.robot.seed)
                        .ok_or(SimError::PlaceUnreachable(f.position[0], f.position[1]))?,
                    None => 0.0,
                };
                let seat_from_rig_goal = cube_from_tcp(f.standoff_m, turn) * rig_from_tcp.inverse();
                // The seat's goal image, taught by showing: the true cameras at the pre-place pose.
                let cameras_from_fixture = (seat_from_rig_goal * mount).inverse() * fixture_from_seat.inverse();
                let mut goal_px = [nan4(); POINTS];
                let (mut left_px, mut right_px) = ([Point2::origin(); POINTS], [Point2::origin(); POINTS]);
                for (i, c) in face_corners(f.size_m).iter().enumerate() {
                    let (l, r) = true_rig.project(&(cameras_from_fixture * c)).ok_or_else(|| {
                        SimError::Invalid("the seat is behind the cameras at the pre-place pose".into())
                    })?;
                    goal_px[i] = [l.x, l.y, r.x, r.y];
                    left_px[i] = l;
                    right_px[i] = r;
                }
                let goal = goal_from_pixels(&model_rig, &left_px, &right_px).ok_or_else(|| {
                    SimError::Invalid("the seat's goal image cannot be read through the camera model".into())
                })?;
                // At the start only the cube may be in view: two marked faces would leave the
                // vision stage to guess which one to servo on.
                for c in face_corners(f.size_m) {
                    let p = (world_from_rig0 * mount).inverse() * world_from_fixture0 * c;
                    for cam in 0..2 {
                        let intr = true_rig.camera(cam);
                        if intr.project(&(p - true_rig.camera_offset(cam))).is_some_and(|px| intr.contains(&px, -20.0))
                        {
                            return Err(SimError::Invalid(
                                "the fixture is in view at the start, beside the cube: move it (fixture.position) out of the cameras' view"
                                    .into(),
                            ));
                        }
                    }
                }
                let source: Box<dyn FeatureSource> = match sc.vision.source {
                    SourceKind::Pixels => {
                        Box::new(PixelPipeline::new(model_rig, sc.vision.detector, sc.vision.row_tolerance_px))
                    }
                    SourceKind::Ideal => Box::new(
                        IdealSource::new(sc.vision.ideal_noise_px, sc.seed ^ 0xf1c7).map_err(SimError::Invalid)?,
                    ),
                };
                Some(Place {
                    turn,
                    seat_from_rig_goal,
                    fixture_from_seat,
                    world_from_rig_preplace: seat0 * seat_from_rig_goal,
                    goal_px,
                    controller: Ibvs::new(controller_cfg, model_rig, goal).map_err(SimError::Invalid)?,
                    source,
                    track: CubeTrack::default(),
                    lost: false,
                    transfer_from: None,
                    settled_since: None,
                    insert: None,
                    fixture_from_cube: None,
                })
            }
            _ => None,
        };
        let place_goal_px = place.as_ref().map(|p| p.goal_px);
        let renderer_name = renderer.as_ref().map(|r| r.adapter()).unwrap_or_else(|| "none (ideal features)".into());
        let noise = PixelNoise::new(sc.camera.noise_sigma, sc.seed ^ 0x5eed).map_err(SimError::Invalid)?;
        let dof = chain.as_ref().map_or(6, |c| c.dof());
        Ok(Simulator {
            flyer: FreeFlyer::new(world_from_rig0),
            pending: (0..sc.latency_frames).map(|_| Vector6::zeros()).collect(),
            scenario,
            chain,
            rig_link,
            flange_link,
            renderer,
            views,
            lens,
            source,
            controller,
            noise,
            true_rig,
            model_rig,
            table: Table::default(),
            mount,
            cube_from_rig_goal,
            rig_from_tcp,
            grasp_turn,
            goal_px,
            step: 0,
            q,
            dq: DVector::zeros(dof),
            phase: Phase::Servo,
            executed: Vector6::zeros(),
            lost: false,
            settled_since: None,
            approach: None,
            cube_track: CubeTrack::default(),
            tcp_from_cube: None,
            lift_from: None,
            place,
            speculative: None,
            render_ahead: true,
            outcome: RunOutcome { renderer: renderer_name, goal_px, place_goal_px, ..Default::default() },
        })
    }

    pub fn phase(&self) -> Phase {
        self.phase
    }

    /// Whether each step submits the next frame before its own vision and control run (on by
    /// default). The results are the same either way; off, each frame renders only when its step
    /// needs it, which is slower wherever the renderer works beside the CPU (a GPU, or
    /// lavapipe's threads).
    pub fn set_render_ahead(&mut self, on: bool) {
        self.render_ahead = on;
    }

    pub fn steps(&self) -> usize {
        (self.scenario.duration_s / self.scenario.dt).round() as usize
    }

    fn world_from_rig(&self) -> Isometry3<f64> {
        match &self.chain {
            Some(c) => c.forward_index(&self.q, self.rig_link),
            None => self.flyer.world_from_frame,
        }
    }

    fn world_from_cube(&self, t: f64, world_from_rig: &Isometry3<f64>) -> Isometry3<f64> {
        if let (Some(f), Some(fixture_from_cube)) =
            (self.scenario.world_from_fixture(t), self.place.as_ref().and_then(|p| p.fixture_from_cube))
        {
            return f * fixture_from_cube;
        }
        match self.tcp_from_cube {
            Some(tcp_from_cube) => world_from_rig * self.rig_from_tcp * tcp_from_cube,
            None => self.scenario.world_from_cube(t),
        }
    }

    /// Whether the cameras work on the fixture's seat (the place phases) rather than the cube.
    fn placing(&self) -> bool {
        matches!(self.phase, Phase::Transfer | Phase::Place | Phase::Insert)
    }

    /// The scene at time `t` with the arm at `q`.
    fn scene(&self, t: f64, world_from_cube: &Isometry3<f64>, q: &[f64]) -> Scene {
        let mut scene = Scene::default();
        scene.objects.push(table_object(&self.table));
        scene.objects.push(cube_object(*world_from_cube, self.scenario.cube.size_m));
        if let (Some(f), Some(pose)) = (&self.scenario.fixture, self.scenario.world_from_fixture(t)) {
            scene.objects.push(cube_object(pose, f.size_m));
        }
        let size = self.scenario.cube.size_m;
        for o in self.scenario.faults.occluders.iter().filter(|o| t >= o.start_s && t < o.start_s + o.duration_s) {
            let c = face_corners(size)[o.corner];
            let above = world_from_cube * Isometry3::translation(c.x, c.y, c.z + 0.012);
            scene.objects.push(crate::render::SceneObject {
                world_from_object: above,
                shape: crate::render::Shape::Box { size: Vector3::new(o.size_m, o.size_m, 0.004) },
                rgba: [0.18, 0.18, 0.2, 1.0],
                material: crate::render::Material::Plain,
            });
        }
        if let Some(c) = &self.chain {
            push_arm(&mut scene, c, q, &Isometry3::identity());
        }
        scene
    }

    /// The views to render with the rig at `world_from_rig`.
    fn view_list(&self, v: &Views, world_from_rig: &Isometry3<f64>, frames: bool) -> ViewList {
        let world_from_cameras = world_from_rig * self.mount;
        let mut list = vec![
            (v.left, world_from_cameras * self.true_rig.rig_from_left()),
            (v.right, world_from_cameras * self.true_rig.rig_from_right()),
        ];
        let overview =
            super::world::look_at(&Point3::new(1.25, -1.0, 0.95), &Point3::new(0.3, 0.0, 0.2), &Vector3::z());
        if let (Some(e), true) = (v.external, frames) {
            list.push((e, overview));
        }
        list
    }

    /// The arm's joint rates over one control period commanded with `applied`, within its
    /// limits, and the rig's Jacobian they were solved with.
    fn joint_rates(&self, chain: &Chain, applied: &Vector6<f64>) -> (Matrix6xX<f64>, DVector<f64>) {
        let j = &self.scenario.robot.joints;
        let jac = chain.jacobian_local(&self.q, "rig").expect("rig exists");
        let (dq_des, _) = joints::damped_inverse(&jac, applied, j);
        let (dq, _) = joints::limit(&self.q, &dq_des, &self.dq, &chain.limits(), self.scenario.dt, j);
        (jac, dq)
    }

    /// The arm's joints after one control period commanded with `applied` (as `step` moves
    /// them), or the free rig's pose.
    fn joints_after(&self, applied: &Vector6<f64>) -> (Vec<f64>, FreeFlyer) {
        let dt = self.scenario.dt;
        let mut q = self.q.clone();
        let mut flyer = self.flyer;
        match &self.chain {
            Some(c) => {
                let (_, dq) = self.joint_rates(c, applied);
                for (qi, d) in q.iter_mut().zip(dq.iter()) {
                    *qi += d * dt;
                }
            }
            None => flyer.step(applied, dt),
        }
        (q, flyer)
    }

    /// What the next step will most likely render, known before this step's vision runs: with
    /// a command latency of a frame or more, the twist the arm executes over this period was
    /// decided by an earlier frame. None when the next step cannot be foreseen (no latency, or
    /// the run ends). A phase change, a grasp or a release in this step makes the guess wrong;
    /// the next step then sees that its scene differs and renders afresh.
    fn predicted_frame(&self, frames: bool) -> Option<(Scene, ViewList)> {
        if !self.render_ahead {
            return None;
        }
        let v = self.views.as_ref()?;
        let applied = self.pending.front()?;
        if self.step + 1 >= self.steps() {
            return None;
        }
        let (q, flyer) = self.joints_after(applied);
        let world_from_rig = match &self.chain {
            Some(c) => c.forward_index(&q, self.rig_link),
            None => flyer.world_from_frame,
        };
        let t_next = (self.step + 1) as f64 * self.scenario.dt;
        let world_from_cube = self.world_from_cube(t_next, &world_from_rig);
        Some((self.scene(t_next, &world_from_cube, &q), self.view_list(v, &world_from_rig, frames)))
    }

    /// Advances one control period. Returns None when the run is over.
    pub fn step(&mut self, frames: Option<FrameSink>) -> Result<Option<StepRecord>, SimError> {
        if self.step >= self.steps() || self.phase == Phase::Done {
            return Ok(None);
        }
        let sc = self.scenario.clone();
        let dt = sc.dt;
        let t = self.step as f64 * dt;
        // The record carries the phase the step ran in (a step may end it).
        let phase = self.phase;
        let world_from_rig = self.world_from_rig();
        let world_from_cube = self.world_from_cube(t, &world_from_rig);
        let world_from_cameras = world_from_rig * self.mount;
        let world_from_fixture = sc.world_from_fixture(t);
        // The features: the cube's top face, or in the place phases the fixture's seat.
        let placing = self.placing();
        let (world_from_target, target_size) = match (&sc.fixture, world_from_fixture, placing) {
            (Some(f), Some(w), true) => (w, f.size_m),
            _ => (world_from_cube, sc.cube.size_m),
        };
        let goal_px = match (&self.place, placing) {
            (Some(p), true) => p.goal_px,
            _ => self.goal_px,
        };
        let rig_from_cube = world_from_cameras.inverse() * world_from_target;
        let corners = face_corners(target_size);

        // Exact projections, the truth beside the measurement.
        let mut truth = Truth::default();
        let mut truth_row = [nan4(); POINTS];
        let mut depth_true = [0.0; POINTS];
        for (i, c) in corners.iter().enumerate() {
            let p = rig_from_cube * c;
            depth_true[i] = p.z;
            for cam in 0..2 {
                let intr = self.true_rig.camera(cam);
                if let Some(px) =
                    intr.project(&(p - self.true_rig.camera_offset(cam))).filter(|px| intr.contains(px, 0.0))
                {
                    if cam == 0 {
                        truth.left[i] = Some(px);
                    } else {
                        truth.right[i] = Some(px);
                    }
                    truth_row[i][2 * cam] = px.x;
                    truth_row[i][2 * cam + 1] = px.y;
                }
            }
        }

        // Pixels and features: every frame while servoing (and, with --frames, always).
        let looking = matches!(self.phase, Phase::Servo | Phase::Approach | Phase::Place | Phase::Insert);
        let mut measurement = StereoMeasurement::default();
        if looking || frames.is_some() {
            let scene = self.scene(t, &world_from_cube, &self.q);
            let list = self.views.as_ref().map(|v| self.view_list(v, &world_from_rig, frames.is_some()));
            let next = self.predicted_frame(frames.is_some());
            let speculative = self.speculative.take();
            let source = match (&mut self.place, placing) {
                (Some(p), true) => &mut p.source,
                _ => &mut self.source,
            };
            if let (Some(r), Some(v), Some(list)) = (self.renderer.as_deref_mut(), &self.views, list) {
                // This frame: the one submitted at the last step if it was foreseen right.
                let submission = match speculative {
                    Some((s, l, sub)) if s == scene && l == list => sub,
                    Some((_, _, stale)) => {
                        r.collect(stale)?;
                        r.submit(&scene, &list)
                    }
                    None => r.submit(&scene, &list),
                };
                r.collect(submission)?;
                // The next frame renders while this one's pixels are searched. (Kept at once: a
                // submission must be collected, here or when the simulator is dropped.)
                self.speculative = next.map(|(s, l)| {
                    let sub = r.submit(&s, &l);
                    (s, l, sub)
                });
                let (mut left, mut right) = match &self.lens {
                    Some((_, remap)) => {
                        let c = &self.true_rig.left;
                        let mut l = image::GrayImage::new(c.width, c.height);
                        let mut rr = image::GrayImage::new(c.width, c.height);
                        remap.apply(r.pixels(v.left), &mut l);
                        remap.apply(r.pixels(v.right), &mut rr);
                        (l, rr)
                    }
                    None => (r.gray_image(v.left), r.gray_image(v.right)),
                };
                self.noise.apply(&mut left);
                self.noise.apply(&mut right);
                if looking && !sc.faults.frame_dropped(t, dt) {
                    measurement = source.measure(Some(&left), Some(&right), &truth);
                }
                if let Some(sink) = frames {
                    let ext = v.external.filter(|_| true).map(|e| r.rgba_image(e));
                    sink(self.step, &left, &right, ext.as_ref());
                }
            } else if looking && !sc.faults.frame_dropped(t, dt) {
                measurement = source.measure(None, None, &truth);
            }
        }
        let mut measured = [nan4(); POINTS];
        for i in 0..POINTS {
            if let Some(p) = measurement.left[i] {
                measured[i][0] = p.x;
                measured[i][1] = p.y;
            }
            if let Some(p) = measurement.right[i] {
                measured[i][2] = p.x;
                measured[i][3] = p.y;
            }
        }
        let mut err_px: f64 = 0.0;
        for i in 0..POINTS {
            for k in 0..4 {
                err_px = err_px.max((measured[i][k] - goal_px[i][k]).abs());
            }
            for cam in 0..2 {
                let d = ((measured[i][2 * cam] - goal_px[i][2 * cam]).powi(2)
                    + (measured[i][2 * cam + 1] - goal_px[i][2 * cam + 1]).powi(2))
                .sqrt();
                err_px = err_px.max(d);
            }
        }
        if measured.iter().flatten().any(|v| v.is_nan()) {
            err_px = f64::NAN;
        }

        // Control.
        let mut stage = self.phase.as_str();
        let mut cond = f64::NAN;
        let mut depth = [f64::NAN; POINTS];
        let twist = match self.phase {
            Phase::Servo => {
                let obs = self.observation(&measurement, &depth_true);
                let out = self.controller.step(&obs, dt);
                stage = out.stage.as_str();
                cond = out.cond;
                depth = out.depth;
                if note_lost(&mut self.outcome.events, &mut self.lost, out.stage == Stage::Lost, t, "target") {
                    self.outcome.target_lost_s.get_or_insert(t);
                }
                self.track_cube(t, &measurement, &world_from_rig);
                if matches!(sc.task.kind, TaskKind::Grasp | TaskKind::Assemble) && self.chain.is_some() {
                    self.check_settled(t, err_px, world_from_rig);
                }
                out.twist
            }
            Phase::Approach => {
                // While the cube is still in view of both cameras, keep refining its track.
                self.track_cube(t, &measurement, &world_from_rig);
                self.approach_twist(t, &world_from_rig)
            }
            Phase::Lift | Phase::Retreat => self.lift_twist(t, &world_from_rig),
            Phase::Transfer => self.transfer_twist(t, &world_from_rig),
            Phase::Place => {
                let obs = self.observation(&measurement, &depth_true);
                let place = self.place.as_mut().expect("placing");
                let out = place.controller.step(&obs, dt);
                stage = out.stage.as_str();
                cond = out.cond;
                depth = out.depth;
                note_lost(&mut self.outcome.events, &mut place.lost, out.stage == Stage::Lost, t, "fixture");
                track_face(&mut place.track, &self.model_rig, t, &measurement, &world_from_rig);
                self.check_place_settled(t, err_px, world_from_rig);
                out.twist
            }
            Phase::Insert => {
                let place = self.place.as_mut().expect("placing");
                track_face(&mut place.track, &self.model_rig, t, &measurement, &world_from_rig);
                self.insert_twist(t, &world_from_rig)
            }
            Phase::Done => Vector6::zeros(),
        };

        // The command acts after the latency; the arm follows within its limits.
        // The visual servo's twist is held within the Cartesian limits (the approach and lift
        // follow their own speed).
        let j = &sc.robot.joints;
        let twist = if matches!(self.phase, Phase::Servo | Phase::Place | Phase::Transfer) {
            joints::saturate_twist(&twist, j.max_linear_speed, j.max_angular_speed)
        } else {
            twist
        };
        self.pending.push_back(twist);
        let applied = self.pending.pop_front().unwrap_or_default();
        let mut q_row = [f64::NAN; 6];
        let mut dq_row = [f64::NAN; 6];
        let world_from_flange = match (&self.chain, self.flange_link) {
            (Some(c), f) => {
                let (jac, dq) = self.joint_rates(c, &applied);
                q_row.copy_from_slice(&self.q[..6]);
                dq_row.copy_from_slice(&dq.as_slice()[..6]);
                let flange = f.map(|f| c.forward_index(&self.q, f));
                // What the rig actually does, as the encoders report it.
                let executed = &jac * &dq;
                self.executed = Vector6::from_iterator(executed.iter().copied());
                for (qi, d) in self.q.iter_mut().zip(dq.iter()) {
                    *qi += d * dt;
                }
                self.dq = dq;
                flange
            }
            (None, _) => {
                self.flyer.step(&applied, dt);
                self.executed = applied;
                None
            }
        };
        self.step += 1;
        Ok(Some(StepRecord {
            t,
            phase,
            stage,
            q: q_row,
            dq: dq_row,
            world_from_flange,
            world_from_rig: world_from_cameras,
            world_from_cube,
            world_from_fixture,
            measured,
            truth: truth_row,
            depth,
            depth_true,
            err_px,
            cond,
            twist,
        }))
    }

    /// Measured pixels to the controller's normalized coordinates (through its camera model).
    fn observation(&self, m: &StereoMeasurement, depth_true: &[f64; POINTS]) -> Observation {
        let mut obs =
            Observation { true_depth: Some(*depth_true), rig_twist: Some(self.executed), ..Default::default() };
        for i in 0..POINTS {
            obs.left[i] = m.left[i].and_then(|p| self.model_rig.left.normalized_from_pixel(p));
            obs.right[i] = m.right[i].and_then(|p| self.model_rig.right.normalized_from_pixel(p));
        }
        obs
    }

    /// Triangulates the cube's corners (through the camera model) and tracks its centre in world.
    fn track_cube(&mut self, t: f64, m: &StereoMeasurement, world_from_rig: &Isometry3<f64>) {
        track_face(&mut self.cube_track, &self.model_rig, t, m, world_from_rig);
    }

    fn check_settled(&mut self, t: f64, err_px: f64, world_from_rig: Isometry3<f64>) {
        let sc = &self.scenario;
        if err_px <= sc.task.converged_px {
            let since = *self.settled_since.get_or_insert(t);
            if t - since >= sc.task.settle_s {
                // Start the approach from where the vision says the cube is.
                self.approach = Some((t, world_from_rig));
                self.phase = Phase::Approach;
                self.outcome.approach_started_s = Some(t);
                self.outcome.events.push((t, "converged: final approach along the tool axis".into()));
            }
        } else {
            self.settled_since = None;
        }
    }

    /// The cube's pose at time `t` as the vision predicts it: the orientation the converged
    /// servo implies (the rig sits at cube_from_rig_goal), the position from the tracked top-face
    /// centre, extrapolated (without the predictor: where it was last seen).
    fn predicted_cube(&self, world_from_rig_at_convergence: &Isometry3<f64>, t: f64) -> Isometry3<f64> {
        let at = self.prediction_time(&self.cube_track, t);
        predicted_pose(
            world_from_rig_at_convergence,
            &self.cube_from_rig_goal,
            &self.cube_track,
            self.scenario.cube.size_m / 2.0,
            at,
        )
    }

    /// With a predictor, the time asked; without one, the last time the object was seen.
    fn prediction_time(&self, track: &CubeTrack, t: f64) -> f64 {
        if self.scenario.controller.predictor == PredictorKind::None {
            track.samples.back().map(|s| s.0).unwrap_or(t)
        } else {
            t
        }
    }

    /// A Cartesian servo of the rig onto the moving reference: the pre-grasp pose closing along
    /// the tool axis at the approach speed, the cube where its predicted motion puts it.
    fn cartesian_twist(
        &self,
        world_from_rig: &Isometry3<f64>,
        world_from_rig_ref: &Isometry3<f64>,
        ff_world: Vector3<f64>,
    ) -> Vector6<f64> {
        let gain = 4.0;
        let (ep, er) = pose_error(world_from_rig, world_from_rig_ref);
        let v_world = ep * gain + ff_world;
        let w_world = er * gain;
        let r = world_from_rig.rotation.inverse();
        let (v, w) = (r * v_world, r * w_world);
        Vector6::new(v.x, v.y, v.z, w.x, w.y, w.z)
    }

    fn approach_twist(&mut self, t: f64, world_from_rig: &Isometry3<f64>) -> Vector6<f64> {
        let sc = self.scenario.clone();
        let (t0, rig_at_convergence) = self.approach.expect("in approach");
        // Aim where the cube will be when this command acts (after the latency).
        let lead = (sc.latency_frames as f64 + 1.0) * sc.dt;
        let cube_pred = self.predicted_cube(&rig_at_convergence, t + lead);
        let cube_next = self.predicted_cube(&rig_at_convergence, t + lead + sc.dt);
        let standoff = (sc.task.standoff_m - sc.task.approach_speed * (t - t0)).max(0.0);
        let (twist, arrived) = self.closing_twist(
            world_from_rig,
            &cube_pred,
            &cube_next,
            standoff,
            sc.task.approach_speed,
            self.grasp_turn,
        );
        let timeout = t - t0 > sc.task.standoff_m / sc.task.approach_speed + 2.0;
        if standoff == 0.0 && (arrived || timeout) {
            self.close_gripper(t, world_from_rig);
        }
        twist
    }

    /// Closing in along the tool axis on an object (the cube, or the seat) whose motion is
    /// predicted: the tool centre point `standoff` above it, coming down at `speed`. Also says
    /// whether the rig is on its reference (2 mm, 0.5°).
    fn closing_twist(
        &self,
        world_from_rig: &Isometry3<f64>,
        object_pred: &Isometry3<f64>,
        object_next: &Isometry3<f64>,
        standoff: f64,
        speed: f64,
        turn: f64,
    ) -> (Vector6<f64>, bool) {
        let dt = self.scenario.dt;
        let v = (object_next.translation.vector - object_pred.translation.vector) / dt;
        let world_from_rig_ref = object_pred * cube_from_tcp(standoff, turn) * self.rig_from_tcp.inverse();
        let axis = world_from_rig_ref.rotation * (self.rig_from_tcp.rotation * Vector3::z());
        let closing = if standoff > 0.0 { speed } else { 0.0 };
        let twist = self.cartesian_twist(world_from_rig, &world_from_rig_ref, v + axis * closing);
        let (ep, er) = pose_error(world_from_rig, &world_from_rig_ref);
        (twist, ep.norm() < 2e-3 && er.norm() < 0.5f64.to_radians())
    }

    /// Assembly: to the taught place location over the fixture, within the Cartesian limits.
    fn transfer_twist(&mut self, t: f64, world_from_rig: &Isometry3<f64>) -> Vector6<f64> {
        let place = self.place.as_mut().expect("assembling");
        let t0 = *place.transfer_from.get_or_insert(t);
        let target = place.world_from_rig_preplace;
        let (ep, er) = pose_error(world_from_rig, &target);
        if ep.norm() < 2e-3 && er.norm() < 0.3f64.to_radians() {
            self.phase = Phase::Place;
            self.outcome.place_servo_started_s = Some(t);
            self.outcome.events.push((t, "over the fixture: servoing on its seat".into()));
        } else if t - t0 > 8.0 {
            self.phase = Phase::Done;
            self.outcome.events.push((t, "the arm did not reach the place location in 8 s: stopped".into()));
            return Vector6::zeros();
        }
        self.cartesian_twist(world_from_rig, &target, Vector3::zeros())
    }

    fn check_place_settled(&mut self, t: f64, err_px: f64, world_from_rig: Isometry3<f64>) {
        let (converged_px, settle_s) = (self.scenario.task.converged_px, self.scenario.task.settle_s);
        let place = self.place.as_mut().expect("assembling");
        if err_px <= converged_px {
            let since = *place.settled_since.get_or_insert(t);
            if t - since >= settle_s {
                place.insert = Some((t, world_from_rig));
                self.phase = Phase::Insert;
                self.outcome.insert_started_s = Some(t);
                self.outcome
                    .events
                    .push((t, "on the seat's features: putting the cube down along the tool axis".into()));
            }
        } else {
            place.settled_since = None;
        }
    }

    /// Assembly: lowering the cube onto the seat where its predicted motion puts it.
    fn insert_twist(&mut self, t: f64, world_from_rig: &Isometry3<f64>) -> Vector6<f64> {
        let sc = &self.scenario;
        let f = sc.fixture.as_ref().expect("a fixture");
        let place = self.place.as_ref().expect("assembling");
        let (t0, rig_at_convergence) = place.insert.expect("inserting");
        let lead = (sc.latency_frames as f64 + 1.0) * sc.dt;
        let seat = |at: f64| {
            let at = self.prediction_time(&place.track, at);
            predicted_pose(&rig_at_convergence, &place.seat_from_rig_goal, &place.track, -sc.cube.size_m / 2.0, at)
        };
        let (pred, next) = (seat(t + lead), seat(t + lead + sc.dt));
        let standoff = (f.standoff_m - f.insert_speed * (t - t0)).max(0.0);
        let (twist, arrived) = self.closing_twist(world_from_rig, &pred, &next, standoff, f.insert_speed, place.turn);
        let timeout = t - t0 > f.standoff_m / f.insert_speed + 2.0;
        if standoff == 0.0 && (arrived || timeout) {
            self.release(t, world_from_rig);
        }
        twist
    }

    /// Opens the gripper on the seat: the cube comes to rest on it (contact takes up any height
    /// error, the seat's flat top any tilt) and the placement is judged against the truth.
    fn release(&mut self, t: f64, world_from_rig: &Isometry3<f64>) {
        let sc = &self.scenario;
        let f = sc.fixture.as_ref().expect("a fixture");
        let place = self.place.as_mut().expect("assembling");
        let world_from_fixture = sc.world_from_fixture(t).expect("a fixture");
        let seat = world_from_fixture * place.fixture_from_seat;
        let carried = match self.tcp_from_cube {
            Some(tcp_from_cube) => world_from_rig * self.rig_from_tcp * tcp_from_cube,
            None => return,
        };
        let rel = seat.inverse() * carried;
        let x = rel.rotation * Vector3::x();
        let yaw = x.y.atan2(x.x);
        let rest = Isometry3::from_parts(
            Translation3::new(rel.translation.x, rel.translation.y, 0.0),
            UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw),
        );
        let quarter = std::f64::consts::FRAC_PI_2;
        let yaw_error = (yaw - (yaw / quarter).round() * quarter).abs().to_degrees();
        let mm = rel.translation.x.hypot(rel.translation.y) * 1000.0;
        place.fixture_from_cube = Some(place.fixture_from_seat * rest);
        self.tcp_from_cube = None;
        self.outcome.placement_position_error_mm = Some(mm);
        self.outcome.placement_orientation_error_deg = Some(yaw_error);
        self.outcome.place_time_s = Some(t);
        if mm <= f.tolerance_mm && yaw_error <= f.tolerance_deg {
            self.outcome.placed = true;
            self.outcome.events.push((t, format!("placed: {mm:.2} mm, {yaw_error:.2}° from the seat")));
        } else {
            self.outcome.events.push((
                t,
                format!(
                    "placement missed: {mm:.2} mm, {yaw_error:.2}° from the seat (tolerance {} mm, {}°)",
                    f.tolerance_mm, f.tolerance_deg
                ),
            ));
        }
        self.lift_from = Some((t, *world_from_rig));
        self.phase = Phase::Retreat;
    }

    /// Closes the gripper and judges the grasp against the truth.
    fn close_gripper(&mut self, t: f64, world_from_rig: &Isometry3<f64>) {
        let sc = &self.scenario;
        let world_from_tcp = world_from_rig * self.rig_from_tcp;
        let world_from_cube = sc.world_from_cube(t);
        let grasp = world_from_cube
            * Isometry3::from_parts(
                Translation3::identity(),
                UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI),
            );
        let (ep, _) = pose_error(&world_from_tcp, &grasp);
        // Orientation error modulo the cube's quarter-turn symmetry about its vertical axis.
        let rel = grasp.rotation.inverse() * world_from_tcp.rotation;
        let angle = (0..4)
            .map(|k| {
                let turn = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), k as f64 * std::f64::consts::FRAC_PI_2);
                (turn * rel).angle()
            })
            .fold(f64::INFINITY, f64::min);
        let (mm, deg) = (ep.norm() * 1000.0, angle.to_degrees());
        self.outcome.grasp_position_error_mm = Some(mm);
        self.outcome.grasp_orientation_error_deg = Some(deg);
        self.outcome.grasp_time_s = Some(t);
        if mm <= sc.task.grasp_tolerance_mm && deg <= sc.task.grasp_tolerance_deg {
            self.outcome.grasped = true;
            // A parallel gripper centres the cube between its jaws (along the tool's x axis, the
            // closing direction) and squares it to them; the offset along the jaws and in height
            // stays as the grasp left it.
            let mut tcp_from_cube = world_from_tcp.inverse() * world_from_cube;
            tcp_from_cube.translation.vector.x = 0.0;
            tcp_from_cube.rotation = (0..4)
                .map(|k| cube_from_tcp(0.0, k as f64 * std::f64::consts::FRAC_PI_2).inverse().rotation)
                .min_by(|a, b| a.angle_to(&tcp_from_cube.rotation).total_cmp(&b.angle_to(&tcp_from_cube.rotation)))
                .expect("four");
            self.tcp_from_cube = Some(tcp_from_cube);
            self.outcome.events.push((t, format!("grasped: {mm:.2} mm, {deg:.2}° from the grasp pose")));
        } else {
            self.outcome.events.push((
                t,
                format!(
                    "grasp missed: {mm:.2} mm, {deg:.2}° (tolerance {} mm, {}°)",
                    sc.task.grasp_tolerance_mm, sc.task.grasp_tolerance_deg
                ),
            ));
        }
        self.lift_from = Some((t, *world_from_rig));
        self.phase = Phase::Lift;
    }

    fn lift_twist(&mut self, t: f64, world_from_rig: &Isometry3<f64>) -> Vector6<f64> {
        let (t0, start) = self.lift_from.expect("lifting");
        let rise = (self.scenario.task.approach_speed * (t - t0)).min(0.05);
        let mut target = start;
        target.translation.vector.z += rise;
        if t - t0 > 0.05 / self.scenario.task.approach_speed + 0.5 {
            let assemble = self.place.is_some() && self.outcome.grasped;
            match self.phase {
                Phase::Lift if assemble => {
                    self.phase = Phase::Transfer;
                    self.outcome.events.push((t, "lifted: carrying the cube to the fixture".into()));
                }
                Phase::Retreat => {
                    self.phase = Phase::Done;
                    self.outcome.cycle_time_s = Some(t);
                    self.outcome.events.push((t, "clear of the fixture: done".into()));
                }
                _ => {
                    self.phase = Phase::Done;
                    self.outcome.events.push((t, "lifted: done".into()));
                }
            }
        }
        self.cartesian_twist(world_from_rig, &target, Vector3::zeros())
    }
}

impl Drop for Simulator<'_> {
    /// Gives the views back to the renderer, which reuses them for the next run.
    fn drop(&mut self) {
        if let (Some(r), Some(v)) = (self.renderer.as_deref_mut(), &self.views) {
            // A frame foreseen for a step that never came: read it back, freeing its buffers.
            if let Some((_, _, sub)) = self.speculative.take() {
                let _ = r.collect(sub);
            }
            for id in [Some(v.left), Some(v.right), v.external].into_iter().flatten() {
                r.release_view(id);
            }
        }
    }
}

/// Of the four quarter turns of the gripper over an object (the cube looks the same to it every
/// quarter turn), the one whose pose `standoff` above the object leaves the joints furthest from
/// their limits; None when none is reachable.
fn roomiest_turn(
    chain: &Chain,
    world_from_object: &Isometry3<f64>,
    standoff: f64,
    rig_from_tcp: &Isometry3<f64>,
    seed: &[f64],
) -> Option<f64> {
    let limits = chain.limits();
    let mut best = (f64::INFINITY, None);
    for k in 0..4 {
        let turn = k as f64 * std::f64::consts::FRAC_PI_2;
        let pre = world_from_object * cube_from_tcp(standoff, turn) * rig_from_tcp.inverse();
        if let Ok(q) = chain.inverse_kinematics("rig", &pre, seed) {
            let worst = q.iter().zip(&limits).map(|(q, l)| (q / l.upper.max(-l.lower)).abs()).fold(0.0, f64::max);
            if worst < best.0 {
                best = (worst, Some(turn));
            }
        }
    }
    best.1
}

/// The grasp frame in the cube: the tool centre point `standoff` above the cube's centre, its z axis
/// pointing down into the cube, turned by `turn` about the cube's z axis.
fn cube_from_tcp(standoff: f64, turn: f64) -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::new(0.0, 0.0, standoff),
        UnitQuaternion::from_axis_angle(&Vector3::z_axis(), turn)
            * UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI),
    )
}

/// The controller's goal from taught pixels: normalized through the model, depth from disparity.
fn goal_from_pixels(rig: &StereoRig, left: &[Point2<f64>; POINTS], right: &[Point2<f64>; POINTS]) -> Option<Goal> {
    let mut goal = Goal { left: [Vector2::zeros(); POINTS], right: [Vector2::zeros(); POINTS], depth: [0.0; POINTS] };
    for i in 0..POINTS {
        goal.left[i] = rig.left.normalized_from_pixel(left[i])?;
        goal.right[i] = rig.right.normalized_from_pixel(right[i])?;
        goal.depth[i] = rig.triangulate(left[i], right[i]).ok()?.point_in_rig.z;
    }
    Some(goal)
}
