//! The task: what the arm does with what the cameras measure, as a state machine. Each phase
//! is a variant that carries its own data; a phase's step returns the command and, when the
//! phase ends, the next phase (a return value: [`Task::control`] is the one place that changes
//! the phase). The cube and an assembly's seat are two instances of one [`VisualServo`]; the
//! grasp and the insertion are one [`Closing`] motion.

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3, Vector6};
use serde::{Deserialize, Serialize};

pub use super::closing::{Closing, Profile, Rise};
use super::error::SimError;
use super::event::{Event, Eye, Face};
use super::plan::{cube_from_tcp, CornerPixels, Plan, SeatPlan, ServoTarget};
use crate::scenario::{Scenario, SourceKind, TaskKind};
use crate::servo::track::{CubeTrack, MotionModel};
use crate::servo::{Controller, Ibvs, Observation, PredictorKind, Stage, POINTS};
use crate::vision::{FeatureSource, IdealSource, PixelPipeline, StereoMeasurement};

/// Phase of the task, as log.csv names it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Phase {
    /// Visual servo on the cube.
    Servo,
    /// Closing in on the cube along the tool axis.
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

    /// Whether the cameras work on the fixture's seat rather than the cube.
    pub fn on_seat(&self) -> bool {
        matches!(self, Phase::Transfer | Phase::Place | Phase::Insert)
    }

    /// Whether the step measures features (a visual servo, or a closing motion refining its track).
    pub fn looking(&self) -> bool {
        matches!(self, Phase::Servo | Phase::Approach | Phase::Place | Phase::Insert)
    }
}

/// What a task achieved: the grasp and, for an assembly, the placement, with their times.
/// summary.json holds these keys as they are.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct TaskResult {
    pub grasped: bool,
    pub grasp_position_error_mm: Option<f64>,
    pub grasp_orientation_error_deg: Option<f64>,
    pub grasp_time_s: Option<f64>,
    pub approach_started_s: Option<f64>,
    /// When the target was first lost.
    pub target_lost_s: Option<f64>,
    /// Assembly: the cube sits on the seat within the fixture's tolerances (false otherwise).
    pub placed: bool,
    /// Assembly: where the cube came to rest on the seat (horizontal distance of its centre from
    /// the seat's centre, and its turn about the vertical modulo a quarter turn).
    pub placement_position_error_mm: Option<f64>,
    pub placement_orientation_error_deg: Option<f64>,
    pub place_servo_started_s: Option<f64>,
    pub insert_started_s: Option<f64>,
    /// Assembly: when the gripper opened on the seat, and when the arm was clear of it (the
    /// cycle time, from the start).
    pub place_time_s: Option<f64>,
    pub cycle_time_s: Option<f64>,
}

/// Events and results of a run.
#[derive(Debug, Clone, Default)]
pub struct RunOutcome {
    pub renderer: String,
    pub result: TaskResult,
    /// Since when the target is lost (None while it is tracked).
    pub lost_since: Option<f64>,
    /// What happened, with the time it happened at.
    pub events: Vec<(f64, Event)>,
    /// The desired features in pixels (ul, vl, ur, vr) per corner.
    pub goal_px: CornerPixels,
    /// The place servo's desired features (the fixture's seat) in pixels.
    pub place_goal_px: Option<CornerPixels>,
    /// The largest row gap stereo matching accepts anywhere (the detector's share plus the
    /// calibration's epipolar error), pixels.
    pub row_tolerance_px: f64,
    /// How a timed camera's frames were made (None for an instantaneous one).
    pub subframes: Option<super::capture::SubFrameStats>,
}

/// The phases with their data.
#[derive(Debug, Clone, Copy)]
enum State {
    /// `calm`: consecutive frames at or below `task.converged_px`; `tracked`: frames since the
    /// error first stayed there for `task.settle_s` (the tracking hold).
    Servo {
        calm: usize,
        tracked: Option<usize>,
    },
    Approach(Closing),
    Lift(Rise),
    Transfer {
        k0: usize,
    },
    Place {
        calm: usize,
    },
    Insert(Closing),
    Retreat(Rise),
    Done,
}

impl State {
    fn phase(&self) -> Phase {
        match self {
            State::Servo { .. } => Phase::Servo,
            State::Approach(_) => Phase::Approach,
            State::Lift(_) => Phase::Lift,
            State::Transfer { .. } => Phase::Transfer,
            State::Place { .. } => Phase::Place,
            State::Insert(_) => Phase::Insert,
            State::Retreat(_) => Phase::Retreat,
            State::Done => Phase::Done,
        }
    }
}

/// A visual servo on one marked face: its target and goal, its own controller and feature
/// source, and the world track of the face.
pub struct VisualServo {
    /// The face, as events name it.
    what: Face,
    pub target: ServoTarget,
    controller: Ibvs,
    pub source: Box<dyn FeatureSource>,
    pub track: CubeTrack,
    lost: bool,
    vision: VisionLog,
}

/// Why vision missed what it missed, as events: one when an image's failure or a corner pair's
/// rejection begins or changes its kind (not one per frame; the event quotes the first frame's
/// figures), at most `MAX_VISION_EVENTS` a servo.
#[derive(Default)]
struct VisionLog {
    /// The kind of the left and the right image's failure, then of each corner pair's rejection.
    reasons: [Option<String>; 6],
    events: usize,
}

/// A failure's kind: its variant's name (`RowMismatch`), without the figures.
fn kind(debug: String) -> String {
    debug.split([' ', '{', '(']).next().unwrap_or_default().to_string()
}

const MAX_VISION_EVENTS: usize = 20;

impl VisionLog {
    fn note(&mut self, t: f64, what: Face, m: &StereoMeasurement, events: &mut Vec<(f64, Event)>) {
        let image =
            |f: &Option<crate::vision::DetectionFailure>| f.as_ref().map(|e| (kind(format!("{e:?}")), e.to_string()));
        let pair =
            |r: &Option<crate::vision::MatchFailure>| r.as_ref().map(|e| (kind(format!("{e:?}")), e.to_string()));
        let now = [
            image(&m.left_failure),
            image(&m.right_failure),
            pair(&m.rejected[0]),
            pair(&m.rejected[1]),
            pair(&m.rejected[2]),
            pair(&m.rejected[3]),
        ];
        for (k, (reason, before)) in now.iter().zip(&self.reasons).enumerate() {
            let Some((_, reason)) = reason.as_ref().filter(|(kind, _)| Some(kind) != before.as_ref()) else { continue };
            self.events += 1;
            if self.events > MAX_VISION_EVENTS {
                break;
            }
            let reason = reason.clone();
            let event = match k {
                0 => Event::NoCorners { face: what, eye: Eye::Left, reason },
                1 => Event::NoCorners { face: what, eye: Eye::Right, reason },
                i => Event::CornerDropped { face: what, corner: i - 2, reason },
            };
            events.push((t, event));
            if self.events == MAX_VISION_EVENTS {
                events.push((t, Event::VisionEventsCapped { face: what }));
            }
        }
        self.reasons = now.map(|r| r.map(|(kind, _)| kind));
    }
}

impl VisualServo {
    fn new(what: Face, target: ServoTarget, sc: &Scenario, plan: &Plan, seed: u64) -> Result<Self, SimError> {
        let mut controller_cfg = sc.controller;
        controller_cfg.latency_frames = sc.latency_frames;
        controller_cfg.switching.turn_rate_limit = sc.robot.joints.max_angular_speed;
        let controller = Ibvs::new(controller_cfg, plan.model_rig, target.goal)?;
        let source: Box<dyn FeatureSource> = match sc.vision.source {
            SourceKind::Pixels => Box::new(
                PixelPipeline::new(plan.model_rig, sc.vision.detector, plan.row_tolerance.clone())
                    .with_tag(sc.cube.tag()),
            ),
            SourceKind::Ideal => Box::new(IdealSource::new(sc.vision.ideal_noise_px, seed)?),
        };
        Ok(VisualServo {
            what,
            target,
            controller,
            source,
            track: CubeTrack::new(sc.tracker),
            lost: false,
            vision: VisionLog::default(),
        })
    }

    /// One step of the servo on `m`; records a change between tracking and lost as an event and
    /// says whether the face was lost at this step.
    fn servo(&mut self, cx: &Context, m: &StereoMeasurement, events: &mut Vec<(f64, Event)>) -> (Command, bool) {
        self.vision.note(cx.t, self.what, m, events);
        let obs = observation(cx, m, &self.track);
        let out = self.controller.step(&obs, cx.sc.dt);
        let now_lost = out.stage == Stage::Lost;
        let was_lost = std::mem::replace(&mut self.lost, now_lost);
        let what = self.what;
        if now_lost && !was_lost {
            events.push((cx.t, Event::Lost { face: what }));
        } else if was_lost && !now_lost {
            events.push((cx.t, Event::Found { face: what }));
        }
        self.track.observe(&cx.plan.model_rig, cx.seen.t, m, &cx.seen.world_from_model_rig, None);
        let command = Command { twist: out.twist, stage: out.stage.as_str(), cond: out.cond, depth: out.depth };
        (command, now_lost && !was_lost)
    }

    /// The face's world orientation as the converged servo implies it, and half its edge.
    fn face(&self, closing: &Closing, size: f64) -> (UnitQuaternion<f64>, f64) {
        let world_from_object = closing.world_from_rig_at_convergence * self.target.object_from_rig_goal.inverse();
        (world_from_object.rotation, size / 2.0)
    }

    /// The face's pose at time `at` as the vision predicts it (without a predictor: where it
    /// was last seen).
    fn predicted(&self, cx: &Context, closing: &Closing, top_above_origin: f64, at: f64) -> Isometry3<f64> {
        let at =
            if cx.sc.controller.predictor == PredictorKind::None { self.track.last_seen().unwrap_or(at) } else { at };
        self.track.predicted_pose(
            &closing.world_from_rig_at_convergence,
            &self.target.object_from_rig_goal,
            top_above_origin,
            at,
        )
    }
}

/// What a step of the task commands, with what log.csv records of it.
#[derive(Debug, Clone, Copy)]
pub struct Command {
    /// The rig twist (rig frame).
    pub twist: Vector6<f64>,
    pub stage: &'static str,
    pub cond: f64,
    pub depth: [f64; POINTS],
}

impl Command {
    fn motion(twist: Vector6<f64>, phase: Phase) -> Command {
        Command { twist, stage: phase.as_str(), cond: f64::NAN, depth: [f64::NAN; POINTS] }
    }
}

/// What a step of the task knows of the world.
pub struct Context<'a> {
    pub sc: &'a Scenario,
    pub plan: &'a Plan,
    /// The step and its time (`step · dt`).
    pub step: usize,
    pub t: f64,
    /// The rig where the controller believes it is (the robot description's `rig` frame).
    pub world_from_model_rig: Isometry3<f64>,
    /// Where the rig will be when this step's command starts to act, after the latency: the
    /// commands already on their way applied to `world_from_rig`.
    pub rig_at_effect: Isometry3<f64>,
    /// The rig's twist over the last period, and the true depths (for the oracle depth policy).
    pub executed: Vector6<f64>,
    /// How far the rig can turn about its optical axis before a joint limit ([`Observation`]).
    pub turn_room: Option<[f64; 2]>,
    pub depth_true: [f64; POINTS],
    /// Largest distance of a measured feature from its goal (NaN with a feature missing).
    pub err_px: f64,
    /// Whether the body has a gripper (a free rig only servos).
    pub can_grasp: bool,
    /// When the measurement was seen, as the loop knows it from the camera's timing.
    pub seen: SeenAt,
}

/// When a step's measurement was seen: each measured corner's age (the step's time less the
/// middle of its row's exposure; 0 for an instantaneous camera, or with
/// `vision.ignore_capture_time`), and the face's time and the modelled rig then (the world
/// track's sample: the mean over the measured corners).
#[derive(Debug, Clone, Copy)]
pub struct SeenAt {
    pub age: [[f64; POINTS]; 2],
    pub t: f64,
    pub world_from_model_rig: Isometry3<f64>,
}

impl SeenAt {
    /// Seen at the step itself (an instantaneous camera), with the rig at `world_from_model_rig`.
    pub fn now(t: f64, world_from_model_rig: Isometry3<f64>) -> SeenAt {
        SeenAt { age: [[0.0; POINTS]; 2], t, world_from_model_rig }
    }
}

/// Measured pixels to the controller's normalized coordinates (through its camera model).
fn observation(cx: &Context, m: &StereoMeasurement, track: &CubeTrack) -> Observation {
    let mut obs = Observation {
        true_depth: Some(cx.depth_true),
        rig_twist: Some(cx.executed),
        turn_room: cx.turn_room,
        target_velocity: target_velocity(cx, track),
        age: cx.seen.age,
        ..Default::default()
    };
    for i in 0..POINTS {
        obs.left[i] = m.left[i].and_then(|p| cx.plan.model_rig.left.normalized_from_pixel(p));
        obs.right[i] = m.right[i].and_then(|p| cx.plan.model_rig.right.normalized_from_pixel(p));
    }
    obs
}

/// The target's velocity in the rig frame over the period this step's command acts (its middle),
/// from the world track's model; none before the model has enough history.
fn target_velocity(cx: &Context, track: &CubeTrack) -> Option<Vector3<f64>> {
    let fit = track.fit()?;
    if fit.model == MotionModel::Constant && track.samples() < 3 {
        return None;
    }
    let at = cx.t + (cx.sc.latency_frames as f64 + 0.5) * cx.sc.dt;
    Some(cx.rig_at_effect.rotation.inverse() * fit.velocity(at))
}

fn pose_error(current: &Isometry3<f64>, target: &Isometry3<f64>) -> (Vector3<f64>, Vector3<f64>) {
    (
        target.translation.vector - current.translation.vector,
        (target.rotation * current.rotation.inverse()).scaled_axis(),
    )
}

/// Why the transfer, place, insert and release phases have an assembly: the only way into them
/// is from the lift, and only when the task has one.
const ASSEMBLY: &str = "the place phases are entered only from the lift of a task with an assembly";

/// An assembly's second half: the servo on the fixture's seat and the seat's plan (with the
/// fixture), together, so that a task either has all of them or none.
struct Assembly {
    servo: VisualServo,
    seat: SeatPlan,
}

/// The task of a run.
pub struct Task {
    state: State,
    cube: VisualServo,
    assembly: Option<Assembly>,
    /// The cube in the gripper (tool centre point frame), once grasped.
    tcp_from_cube: Option<Isometry3<f64>>,
    /// The cube on the seat (fixture frame), once released.
    fixture_from_cube: Option<Isometry3<f64>>,
    pub outcome: RunOutcome,
}

impl Task {
    pub fn new(sc: &Scenario, plan: &Plan) -> Result<Task, SimError> {
        let cube = VisualServo::new(Face::Target, plan.cube.clone(), sc, plan, sc.seed)?;
        let assembly = match &plan.seat {
            Some(s) => Some(Assembly {
                servo: VisualServo::new(Face::Fixture, s.target.clone(), sc, plan, sc.seed ^ 0xf1c7)?,
                seat: s.clone(),
            }),
            None => None,
        };
        let outcome = RunOutcome {
            goal_px: plan.cube.goal_px,
            place_goal_px: plan.seat.as_ref().map(|s| s.target.goal_px),
            row_tolerance_px: plan.row_tolerance.max(),
            ..Default::default()
        };
        Ok(Task {
            state: State::Servo { calm: 0, tracked: None },
            cube,
            assembly,
            tcp_from_cube: None,
            fixture_from_cube: None,
            outcome,
        })
    }

    pub fn phase(&self) -> Phase {
        self.state.phase()
    }

    /// The assembly, in the phases only an assembly enters (see [`ASSEMBLY`]).
    #[expect(
        clippy::expect_used,
        reason = "the place phases are entered only from the lift of a task with an assembly"
    )]
    fn assembly(&self) -> &Assembly {
        self.assembly.as_ref().expect(ASSEMBLY)
    }

    /// The cube's servo measures with `source` from now on.
    pub fn set_cube_source(&mut self, source: Box<dyn FeatureSource>) {
        self.cube.source = source;
    }

    /// The servo whose face the cameras work on now (the seat in the place phases).
    pub fn servo_mut(&mut self) -> &mut VisualServo {
        match (&mut self.assembly, self.state.phase().on_seat()) {
            (Some(a), true) => &mut a.servo,
            _ => &mut self.cube,
        }
    }

    pub fn goal_px(&self) -> CornerPixels {
        match (&self.assembly, self.state.phase().on_seat()) {
            (Some(a), true) => a.servo.target.goal_px,
            _ => self.cube.target.goal_px,
        }
    }

    /// Where the cube is at `t` with the rig at `world_from_rig`: on its scripted path, in the
    /// gripper, or on the seat.
    pub fn world_from_cube(
        &self,
        sc: &Scenario,
        plan: &Plan,
        t: f64,
        world_from_rig: &Isometry3<f64>,
    ) -> Isometry3<f64> {
        if let (Some(f), Some(fixture_from_cube)) = (sc.world_from_fixture(t), self.fixture_from_cube) {
            return f * fixture_from_cube;
        }
        match self.tcp_from_cube {
            Some(tcp_from_cube) => world_from_rig * plan.rig_from_tcp * tcp_from_cube,
            None => sc.world_from_cube(t),
        }
    }

    /// One step of the task on the measurement `m`: the command, and the phase changed when the
    /// phase's step says it ends. Also says whether the twist is to be held within the Cartesian
    /// limits (the visual servo's and the transfer's; the closing motions and the lift follow
    /// their own profiles).
    pub fn control(&mut self, cx: &Context, m: &StereoMeasurement) -> (Command, bool) {
        let sc = cx.sc;
        let (command, next) = match self.state {
            State::Servo { calm, tracked } => self.servo_on_cube(cx, m, calm, tracked),
            State::Approach(closing) => {
                // While the cube's face is in view, keep refining its track (on part of the
                // face too: its orientation is known from the converged servo).
                let face = self.cube.face(&closing, sc.cube.size_m);
                // Images the loop rejected (handed-in features that cannot be the face) are
                // events here too; the detector's own failures while the face outgrows the
                // view are the approach's normal course and are not listed.
                if [&m.left_failure, &m.right_failure]
                    .iter()
                    .any(|f| matches!(f, Some(crate::vision::DetectionFailure::Rejected { .. })))
                {
                    self.cube.vision.note(cx.t, self.cube.what, m, &mut self.outcome.events);
                }
                self.cube.track.observe(&cx.plan.model_rig, cx.seen.t, m, &cx.seen.world_from_model_rig, Some(face));
                let (twist, done) = closing_twist(cx, &self.cube, &closing, sc.cube.size_m / 2.0);
                let next = done.then_some(State::Lift(Rise { k0: cx.step, start: cx.world_from_model_rig }));
                (Command::motion(twist, Phase::Approach), next)
            }
            State::Lift(rise) | State::Retreat(rise) => self.rise(cx, &rise),
            State::Transfer { k0 } => transfer(cx, k0, &self.assembly().seat),
            State::Place { calm } => {
                let events = &mut self.outcome.events;
                #[expect(
                    clippy::expect_used,
                    reason = "the place phases are entered only from the lift of a task with an assembly"
                )]
                let a = self.assembly.as_mut().expect(ASSEMBLY);
                let (command, _) = a.servo.servo(cx, m, events);
                let calm = calm_frames(calm, cx.err_px, sc.task.converged_px, a.servo.lost);
                let next = if calm >= frames(cx, sc.task.settle_s).max(1) {
                    let f = &a.seat.fixture;
                    State::Insert(closing(cx, f.standoff_m, f.insert_speed))
                } else {
                    State::Place { calm }
                };
                (command, Some(next))
            }
            State::Insert(closing) => {
                #[expect(
                    clippy::expect_used,
                    reason = "the place phases are entered only from the lift of a task with an assembly"
                )]
                let a = self.assembly.as_mut().expect(ASSEMBLY);
                let face = a.servo.face(&closing, a.seat.fixture.size_m);
                a.servo.track.observe(&cx.plan.model_rig, cx.seen.t, m, &cx.seen.world_from_model_rig, Some(face));
                let (twist, done) = closing_twist(cx, &a.servo, &closing, -sc.cube.size_m / 2.0);
                let next = done.then_some(State::Retreat(Rise { k0: cx.step, start: cx.world_from_model_rig }));
                (Command::motion(twist, Phase::Insert), next)
            }
            State::Done => (Command::motion(Vector6::zeros(), Phase::Done), None),
        };
        let servoing = matches!(self.state, State::Servo { .. } | State::Place { .. } | State::Transfer { .. });
        if let Some(next) = next {
            self.enter(cx, next);
        }
        (command, servoing)
    }

    /// The servo phase: the visual servo on the cube, the settle and the tracking hold.
    fn servo_on_cube(
        &mut self,
        cx: &Context,
        m: &StereoMeasurement,
        calm: usize,
        tracked: Option<usize>,
    ) -> (Command, Option<State>) {
        let sc = cx.sc;
        let (command, newly_lost) = self.cube.servo(cx, m, &mut self.outcome.events);
        if newly_lost {
            self.outcome.result.target_lost_s.get_or_insert(cx.t);
        }
        self.outcome.lost_since = match (self.cube.lost, self.outcome.lost_since) {
            (true, None) => Some(cx.t),
            (true, since) => since,
            (false, _) => None,
        };
        let calm = calm_frames(calm, cx.err_px, sc.task.converged_px, self.cube.lost);
        let settled = calm >= frames(cx, sc.task.settle_s).max(1);
        // The tracking hold: counted from the first time the error settled; a lost target
        // starts it over, a frame without features (that the predictor bridges) does not count.
        let tracked = match tracked {
            _ if self.cube.lost => None,
            Some(n) if cx.err_px.is_nan() => Some(n),
            Some(n) => Some(n + 1),
            None if settled => Some(0),
            None => None,
        };
        let grasps = matches!(sc.task.kind, TaskKind::Grasp | TaskKind::Assemble) && cx.can_grasp;
        let next = match tracked {
            Some(n) if grasps && settled && n >= frames(cx, sc.task.track_s) => {
                State::Approach(closing(cx, sc.task.standoff_m, sc.task.approach_speed))
            }
            _ => State::Servo { calm, tracked },
        };
        (command, Some(next))
    }

    /// The rise after the grasp (then on to the fixture, or done) or after the release (done).
    fn rise(&self, cx: &Context, rise: &Rise) -> (Command, Option<State>) {
        let (task, dt) = (&cx.sc.task, cx.sc.dt);
        let n = cx.step - rise.k0;
        let risen = n >= frames(cx, task.lift_m / task.approach_speed + task.lift_hold_s);
        let next = risen.then(|| match self.state {
            State::Lift(_) if self.assembly.is_some() && self.outcome.result.grasped => {
                State::Transfer { k0: cx.step + 1 }
            }
            _ => State::Done,
        });
        // The rise where this command acts (after the latency), and one frame on.
        let at = |n: usize| {
            let mut target = rise.start;
            target.translation.vector.z += (task.approach_speed * n as f64 * dt).min(task.lift_m);
            target
        };
        let l = cx.sc.latency_frames;
        let (target, ahead) = (at(n + l), at(n + l + 1));
        let ff = (ahead.translation.vector - target.translation.vector) / dt;
        (Command::motion(cartesian_twist(cx, &target, ff), self.phase()), next)
    }

    /// Enters `next`: what a phase change records and judges (the grasp, the placement).
    fn enter(&mut self, cx: &Context, next: State) {
        let t = cx.t;
        let events = &mut self.outcome.events;
        match (self.state, next) {
            (State::Servo { .. }, State::Approach(_)) => {
                self.outcome.result.approach_started_s = Some(t);
                events.push((t, Event::Converged));
            }
            (State::Approach(_), State::Lift(_)) => {
                if let Some(f) = self.cube.track.fit() {
                    let seen = self.cube.track.last_seen().unwrap_or(f64::NAN);
                    events.push((t, Event::CubeTrack { model: f.describe(), last_seen_s: seen }));
                }
                self.close_gripper(cx)
            }
            (State::Lift(_), State::Transfer { .. }) => {
                events.push((t, Event::LiftedToFixture));
            }
            (State::Lift(_), State::Done) => events.push((t, Event::Lifted)),
            (State::Transfer { .. }, State::Place { .. }) => {
                self.outcome.result.place_servo_started_s = Some(t);
                events.push((t, Event::OverFixture));
            }
            (State::Transfer { .. }, State::Done) => {
                let timeout_s = self.assembly().seat.fixture.transfer_timeout_s;
                self.outcome.events.push((t, Event::TransferTimedOut { timeout_s }));
            }
            (State::Place { .. }, State::Insert(_)) => {
                self.outcome.result.insert_started_s = Some(t);
                events.push((t, Event::OnSeat));
            }
            (State::Insert(_), State::Retreat(_)) => self.release(cx),
            (State::Retreat(_), State::Done) => {
                self.outcome.result.cycle_time_s = Some(t);
                events.push((t, Event::Clear));
            }
            _ => {}
        }
        self.state = next;
    }

    /// Closes the gripper and judges the grasp against the truth.
    fn close_gripper(&mut self, cx: &Context) {
        let (sc, t) = (cx.sc, cx.t);
        let world_from_tcp = cx.world_from_model_rig * cx.plan.rig_from_tcp;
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
        let o = &mut self.outcome;
        o.result.grasp_position_error_mm = Some(mm);
        o.result.grasp_orientation_error_deg = Some(deg);
        o.result.grasp_time_s = Some(t);
        if mm <= sc.task.grasp_tolerance_mm && deg <= sc.task.grasp_tolerance_deg {
            o.result.grasped = true;
            // A parallel gripper centres the cube between its jaws (along the tool's x axis, the
            // closing direction) and squares it to them; the offset along the jaws and in height
            // stays as the grasp left it.
            let mut tcp_from_cube = world_from_tcp.inverse() * world_from_cube;
            tcp_from_cube.translation.vector.x = 0.0;
            #[expect(clippy::expect_used, reason = "min_by over the four quarter turns always has one")]
            let squared = (0..4)
                .map(|k| cube_from_tcp(0.0, k as f64 * std::f64::consts::FRAC_PI_2).inverse().rotation)
                .min_by(|a, b| a.angle_to(&tcp_from_cube.rotation).total_cmp(&b.angle_to(&tcp_from_cube.rotation)))
                .expect("four");
            tcp_from_cube.rotation = squared;
            self.tcp_from_cube = Some(tcp_from_cube);
            o.events.push((t, Event::Grasped { position_error_mm: mm, orientation_error_deg: deg }));
        } else {
            let (tolerance_mm, tolerance_deg) = (sc.task.grasp_tolerance_mm, sc.task.grasp_tolerance_deg);
            let missed =
                Event::GraspMissed { position_error_mm: mm, orientation_error_deg: deg, tolerance_mm, tolerance_deg };
            o.events.push((t, missed));
        }
    }

    /// Opens the gripper on the seat: the cube comes to rest on it (contact takes up any height
    /// error, the seat's flat top any tilt) and the placement is judged against the truth.
    fn release(&mut self, cx: &Context) {
        let t = cx.t;
        #[expect(
            clippy::expect_used,
            reason = "the release is entered only from the insertion of a task with an assembly"
        )]
        let seat_plan = &self.assembly.as_ref().expect(ASSEMBLY).seat;
        let f = &seat_plan.fixture;
        let seat = f.world_from_fixture(t) * seat_plan.fixture_from_seat;
        let Some(tcp_from_cube) = self.tcp_from_cube else { return };
        let carried = cx.world_from_model_rig * cx.plan.rig_from_tcp * tcp_from_cube;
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
        self.fixture_from_cube = Some(seat_plan.fixture_from_seat * rest);
        self.tcp_from_cube = None;
        let o = &mut self.outcome;
        o.result.placement_position_error_mm = Some(mm);
        o.result.placement_orientation_error_deg = Some(yaw_error);
        o.result.place_time_s = Some(t);
        if mm <= f.tolerance_mm && yaw_error <= f.tolerance_deg {
            o.result.placed = true;
            o.events.push((t, Event::Placed { position_error_mm: mm, orientation_error_deg: yaw_error }));
        } else {
            let missed = Event::PlacementMissed {
                position_error_mm: mm,
                orientation_error_deg: yaw_error,
                tolerance_mm: f.tolerance_mm,
                tolerance_deg: f.tolerance_deg,
            };
            o.events.push((t, missed));
        }
    }
}

/// A closing motion over `standoff_m` at `speed` from where the rig is now.
fn closing(cx: &Context, standoff_m: f64, speed: f64) -> Closing {
    let profile = Profile::new(standoff_m, speed, cx.sc.task.closing_accel, cx.sc.dt);
    Closing { k0: cx.step, world_from_rig_at_convergence: cx.world_from_model_rig, profile }
}

/// Frames the error has stayed at or below `converged_px`: a frame above it starts the count
/// over; a frame without features (NaN) neither counts nor starts it over while the servo
/// bridges it, and starts it over once the target is lost.
fn calm_frames(calm: usize, err_px: f64, converged_px: f64, lost: bool) -> usize {
    match err_px {
        e if e <= converged_px => calm + 1,
        e if e.is_nan() && !lost => calm,
        _ => 0,
    }
}

/// A duration as a count of control periods.
fn frames(cx: &Context, seconds: f64) -> usize {
    (seconds / cx.sc.dt).round() as usize
}

/// The transfer (assembly): to the taught place location over the fixture, until the rig is
/// there (on to the place servo) or `fixture.transfer_timeout_s` has passed (the run stops).
fn transfer(cx: &Context, k0: usize, seat: &SeatPlan) -> (Command, Option<State>) {
    let f = &seat.fixture;
    let target = seat.world_from_rig_preplace;
    let (ep, er) = pose_error(&cx.world_from_model_rig, &target);
    let next = if ep.norm() < f.transfer_tolerance_mm / 1000.0 && er.norm() < f.transfer_tolerance_deg.to_radians() {
        Some(State::Place { calm: 0 })
    } else if cx.step.saturating_sub(k0) >= frames(cx, f.transfer_timeout_s) {
        Some(State::Done)
    } else {
        None
    };
    let twist = match next {
        Some(State::Done) => Vector6::zeros(),
        _ => cartesian_twist(cx, &target, Vector3::zeros()),
    };
    (Command::motion(twist, Phase::Transfer), next)
}

/// A Cartesian servo of the rig onto a reference pose moving at `ff_world` (m/s, world frame):
/// both taken where the command acts, against the rig predicted for then (like with like).
fn cartesian_twist(cx: &Context, world_from_rig_ref: &Isometry3<f64>, ff_world: Vector3<f64>) -> Vector6<f64> {
    let gain = cx.sc.task.cartesian_gain;
    let (ep, er) = pose_error(&cx.rig_at_effect, world_from_rig_ref);
    let v_world = ep * gain + ff_world;
    let w_world = er * gain;
    let r = cx.rig_at_effect.rotation.inverse();
    let (v, w) = (r * v_world, r * w_world);
    Vector6::new(v.x, v.y, v.z, w.x, w.y, w.z)
}

/// The closing motion on `servo`'s face (the cube, or the seat): the tool centre point comes
/// down the tool axis along `closing.profile`, over the object where its predicted motion puts
/// it. The reference is taken at the time the command acts and compared with the rig predicted
/// for then. The motion is over when the profile has run out (a count of frames) and the rig is
/// on its reference, or `task.closing_timeout_s` later.
fn closing_twist(cx: &Context, servo: &VisualServo, closing: &Closing, top_above_origin: f64) -> (Vector6<f64>, bool) {
    let (sc, dt) = (cx.sc, cx.sc.dt);
    let n = cx.step - closing.k0;
    let rig_from_tcp = cx.plan.rig_from_tcp;
    let reference = |m: usize| {
        let at = (closing.k0 + m) as f64 * dt;
        let object = servo.predicted(cx, closing, top_above_origin, at);
        object * cube_from_tcp(closing.profile.remaining(m), servo.target.turn) * rig_from_tcp.inverse()
    };
    let l = sc.latency_frames;
    let (acting, ahead) = (reference(n + l), reference(n + l + 1));
    let twist = cartesian_twist(cx, &acting, (ahead.translation.vector - acting.translation.vector) / dt);
    let (ep, er) = pose_error(&cx.world_from_model_rig, &reference(n));
    let arrived =
        ep.norm() < sc.task.arrival_tolerance_mm / 1000.0 && er.norm() < sc.task.arrival_tolerance_deg.to_radians();
    let over = closing.profile.steps;
    let timeout = over + (sc.task.closing_timeout_s / dt).round() as usize;
    (twist, n >= timeout || (n >= over && arrived))
}
