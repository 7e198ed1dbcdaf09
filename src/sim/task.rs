//! The task: what the arm does with what the cameras measure, as a state machine. Each phase
//! is a variant that carries its own data; a phase's step returns the command and, when the
//! phase ends, the next phase (a return value: [`Task::control`] is the one place that changes
//! the phase). The cube and an assembly's seat are two instances of one [`VisualServo`]; the
//! grasp and the insertion are one [`Closing`] motion.

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3, Vector6};

use super::plan::{cube_from_tcp, CornerPixels, Plan, ServoTarget};
use super::run::SimError;
use super::scenario::{Scenario, SourceKind, TaskKind};
use super::track::CubeTrack;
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
    pub goal_px: CornerPixels,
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
    pub place_goal_px: Option<CornerPixels>,
}

/// A closing motion along the tool axis (the grasp's approach, the insertion), from the pose
/// where the servo converged.
#[derive(Debug, Clone, Copy)]
pub struct Closing {
    pub t0: f64,
    pub world_from_rig_at_convergence: Isometry3<f64>,
}

/// A straight rise from where the gripper closed or opened.
#[derive(Debug, Clone, Copy)]
pub struct Rise {
    pub t0: f64,
    pub start: Isometry3<f64>,
}

/// The phases with their data.
#[derive(Debug, Clone, Copy)]
enum State {
    Servo { settled_since: Option<f64> },
    Approach(Closing),
    Lift(Rise),
    Transfer { since: Option<f64> },
    Place { settled_since: Option<f64> },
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
    /// The face, as events name it ("target", "fixture").
    what: &'static str,
    pub target: ServoTarget,
    controller: Ibvs,
    pub source: Box<dyn FeatureSource>,
    pub track: CubeTrack,
    lost: bool,
}

impl VisualServo {
    fn new(what: &'static str, target: ServoTarget, sc: &Scenario, plan: &Plan, seed: u64) -> Result<Self, SimError> {
        let mut controller_cfg = sc.controller;
        controller_cfg.latency_frames = sc.latency_frames;
        let controller = Ibvs::new(controller_cfg, plan.model_rig, target.goal).map_err(SimError::Invalid)?;
        let source: Box<dyn FeatureSource> = match sc.vision.source {
            SourceKind::Pixels => {
                Box::new(PixelPipeline::new(plan.model_rig, sc.vision.detector, sc.vision.row_tolerance_px))
            }
            SourceKind::Ideal => Box::new(IdealSource::new(sc.vision.ideal_noise_px, seed).map_err(SimError::Invalid)?),
        };
        Ok(VisualServo { what, target, controller, source, track: CubeTrack::default(), lost: false })
    }

    /// One step of the servo on `m`; records a change between tracking and lost as an event and
    /// says whether the face was lost at this step.
    fn servo(&mut self, cx: &Context, m: &StereoMeasurement, events: &mut Vec<(f64, String)>) -> (Command, bool) {
        let obs = observation(cx, m);
        let out = self.controller.step(&obs, cx.sc.dt);
        let now_lost = out.stage == Stage::Lost;
        let was_lost = std::mem::replace(&mut self.lost, now_lost);
        let what = self.what;
        if now_lost && !was_lost {
            events.push((cx.t, format!("{what} lost: the arm stops")));
        } else if was_lost && !now_lost {
            events.push((cx.t, format!("{what} found again: servoing resumes")));
        }
        self.track.observe(&cx.plan.model_rig, cx.t, m, &cx.world_from_rig);
        let command = Command { twist: out.twist, stage: out.stage.as_str(), cond: out.cond, depth: out.depth };
        (command, now_lost && !was_lost)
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
    pub t: f64,
    /// The rig where the controller believes it is (the robot description's `rig` frame).
    pub world_from_rig: Isometry3<f64>,
    /// The rig's twist over the last period, and the true depths (for the oracle depth policy).
    pub executed: Vector6<f64>,
    pub depth_true: [f64; POINTS],
    /// Largest distance of a measured feature from its goal (NaN with a feature missing).
    pub err_px: f64,
    /// Whether the body has a gripper (a free rig only servos).
    pub can_grasp: bool,
}

/// Measured pixels to the controller's normalized coordinates (through its camera model).
fn observation(cx: &Context, m: &StereoMeasurement) -> Observation {
    let mut obs = Observation { true_depth: Some(cx.depth_true), rig_twist: Some(cx.executed), ..Default::default() };
    for i in 0..POINTS {
        obs.left[i] = m.left[i].and_then(|p| cx.plan.model_rig.left.normalized_from_pixel(p));
        obs.right[i] = m.right[i].and_then(|p| cx.plan.model_rig.right.normalized_from_pixel(p));
    }
    obs
}

fn pose_error(current: &Isometry3<f64>, target: &Isometry3<f64>) -> (Vector3<f64>, Vector3<f64>) {
    (
        target.translation.vector - current.translation.vector,
        (target.rotation * current.rotation.inverse()).scaled_axis(),
    )
}

/// The task of a run.
pub struct Task {
    state: State,
    cube: VisualServo,
    seat: Option<VisualServo>,
    /// The cube in the gripper (tool centre point frame), once grasped.
    tcp_from_cube: Option<Isometry3<f64>>,
    /// The cube on the seat (fixture frame), once released.
    fixture_from_cube: Option<Isometry3<f64>>,
    pub outcome: RunOutcome,
}

impl Task {
    pub fn new(sc: &Scenario, plan: &Plan) -> Result<Task, SimError> {
        let cube = VisualServo::new("target", plan.cube.clone(), sc, plan, sc.seed)?;
        let seat = match &plan.seat {
            Some(s) => Some(VisualServo::new("fixture", s.target.clone(), sc, plan, sc.seed ^ 0xf1c7)?),
            None => None,
        };
        let outcome = RunOutcome {
            goal_px: plan.cube.goal_px,
            place_goal_px: plan.seat.as_ref().map(|s| s.target.goal_px),
            ..Default::default()
        };
        Ok(Task {
            state: State::Servo { settled_since: None },
            cube,
            seat,
            tcp_from_cube: None,
            fixture_from_cube: None,
            outcome,
        })
    }

    pub fn phase(&self) -> Phase {
        self.state.phase()
    }

    /// The cube's servo measures with `source` from now on.
    pub fn set_cube_source(&mut self, source: Box<dyn FeatureSource>) {
        self.cube.source = source;
    }

    /// The servo whose face the cameras work on now (the seat in the place phases).
    pub fn servo_mut(&mut self) -> &mut VisualServo {
        match (&mut self.seat, self.state.phase().on_seat()) {
            (Some(s), true) => s,
            _ => &mut self.cube,
        }
    }

    pub fn goal_px(&self) -> CornerPixels {
        match (&self.seat, self.state.phase().on_seat()) {
            (Some(s), true) => s.target.goal_px,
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
    /// limits.
    pub fn control(&mut self, cx: &Context, m: &StereoMeasurement) -> (Command, bool) {
        let (command, next) = match self.state {
            State::Servo { mut settled_since } => {
                let (command, newly_lost) = self.cube.servo(cx, m, &mut self.outcome.events);
                if newly_lost {
                    self.outcome.target_lost_s.get_or_insert(cx.t);
                }
                let settles = matches!(cx.sc.task.kind, TaskKind::Grasp | TaskKind::Assemble) && cx.can_grasp;
                let next = if settles {
                    settle(cx, &mut settled_since).map(State::Approach).or(Some(State::Servo { settled_since }))
                } else {
                    None
                };
                (command, next)
            }
            State::Approach(closing) => {
                // While the cube is still in view of both cameras, keep refining its track.
                self.cube.track.observe(&cx.plan.model_rig, cx.t, m, &cx.world_from_rig);
                let task = &cx.sc.task;
                let (twist, done) = closing_twist(
                    cx,
                    &self.cube,
                    &closing,
                    cx.sc.cube.size_m / 2.0,
                    task.standoff_m,
                    task.approach_speed,
                );
                let next = done.then_some(State::Lift(Rise { t0: cx.t, start: cx.world_from_rig }));
                (Command::motion(twist, Phase::Approach), next)
            }
            State::Lift(rise) | State::Retreat(rise) => {
                let task = &cx.sc.task;
                let risen = cx.t - rise.t0 > task.lift_m / task.approach_speed + task.lift_hold_s;
                let next = risen.then(|| match self.state {
                    State::Lift(_) if self.seat.is_some() && self.outcome.grasped => State::Transfer { since: None },
                    _ => State::Done,
                });
                let mut target = rise.start;
                target.translation.vector.z += (task.approach_speed * (cx.t - rise.t0)).min(task.lift_m);
                (Command::motion(cartesian_twist(cx, &target, Vector3::zeros()), self.phase()), next)
            }
            State::Transfer { since } => {
                let t0 = since.unwrap_or(cx.t);
                let f = cx.sc.fixture.as_ref().expect("an assembly has a fixture");
                let target = cx.plan.seat.as_ref().expect("an assembly has a seat").world_from_rig_preplace;
                let (ep, er) = pose_error(&cx.world_from_rig, &target);
                let next = if ep.norm() < f.transfer_tolerance_mm / 1000.0
                    && er.norm() < f.transfer_tolerance_deg.to_radians()
                {
                    State::Place { settled_since: None }
                } else if cx.t - t0 > f.transfer_timeout_s {
                    State::Done
                } else {
                    State::Transfer { since: Some(t0) }
                };
                let twist = match next {
                    State::Done => Vector6::zeros(),
                    _ => cartesian_twist(cx, &target, Vector3::zeros()),
                };
                (Command::motion(twist, Phase::Transfer), Some(next))
            }
            State::Place { mut settled_since } => {
                let seat = self.seat.as_mut().expect("placing");
                let (command, _) = seat.servo(cx, m, &mut self.outcome.events);
                let next = settle(cx, &mut settled_since).map(State::Insert).or(Some(State::Place { settled_since }));
                (command, next)
            }
            State::Insert(closing) => {
                let seat = self.seat.as_mut().expect("inserting");
                seat.track.observe(&cx.plan.model_rig, cx.t, m, &cx.world_from_rig);
                let f = cx.sc.fixture.as_ref().expect("an assembly has a fixture");
                let (twist, done) =
                    closing_twist(cx, seat, &closing, -cx.sc.cube.size_m / 2.0, f.standoff_m, f.insert_speed);
                let next = done.then_some(State::Retreat(Rise { t0: cx.t, start: cx.world_from_rig }));
                (Command::motion(twist, Phase::Insert), next)
            }
            State::Done => (Command::motion(Vector6::zeros(), Phase::Done), None),
        };
        if let Some(next) = next {
            self.enter(cx, next);
        }
        // The visual servo's twist is held within the Cartesian limits (the closing motions and
        // the lift follow their own speed). Decided on the phase the step ends in.
        (command, matches!(self.phase(), Phase::Servo | Phase::Place | Phase::Transfer))
    }

    /// Enters `next`: what a phase change records and judges (the grasp, the placement).
    fn enter(&mut self, cx: &Context, next: State) {
        let t = cx.t;
        let events = &mut self.outcome.events;
        match (self.state, next) {
            (State::Servo { .. }, State::Approach(_)) => {
                self.outcome.approach_started_s = Some(t);
                events.push((t, "converged: final approach along the tool axis".into()));
            }
            (State::Approach(_), State::Lift(_)) => self.close_gripper(cx),
            (State::Lift(_), State::Transfer { .. }) => {
                events.push((t, "lifted: carrying the cube to the fixture".into()));
            }
            (State::Lift(_), State::Done) => events.push((t, "lifted: done".into())),
            (State::Transfer { .. }, State::Place { .. }) => {
                self.outcome.place_servo_started_s = Some(t);
                events.push((t, "over the fixture: servoing on its seat".into()));
            }
            (State::Transfer { .. }, State::Done) => {
                let s = cx.sc.fixture.as_ref().map_or(0.0, |f| f.transfer_timeout_s);
                events.push((t, format!("the arm did not reach the place location in {s} s: stopped")));
            }
            (State::Place { .. }, State::Insert(_)) => {
                self.outcome.insert_started_s = Some(t);
                events.push((t, "on the seat's features: putting the cube down along the tool axis".into()));
            }
            (State::Insert(_), State::Retreat(_)) => self.release(cx),
            (State::Retreat(_), State::Done) => {
                self.outcome.cycle_time_s = Some(t);
                events.push((t, "clear of the fixture: done".into()));
            }
            _ => {}
        }
        self.state = next;
    }

    /// Closes the gripper and judges the grasp against the truth.
    fn close_gripper(&mut self, cx: &Context) {
        let (sc, t) = (cx.sc, cx.t);
        let world_from_tcp = cx.world_from_rig * cx.plan.rig_from_tcp;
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
        o.grasp_position_error_mm = Some(mm);
        o.grasp_orientation_error_deg = Some(deg);
        o.grasp_time_s = Some(t);
        if mm <= sc.task.grasp_tolerance_mm && deg <= sc.task.grasp_tolerance_deg {
            o.grasped = true;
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
            o.events.push((t, format!("grasped: {mm:.2} mm, {deg:.2}° from the grasp pose")));
        } else {
            o.events.push((
                t,
                format!(
                    "grasp missed: {mm:.2} mm, {deg:.2}° (tolerance {} mm, {}°)",
                    sc.task.grasp_tolerance_mm, sc.task.grasp_tolerance_deg
                ),
            ));
        }
    }

    /// Opens the gripper on the seat: the cube comes to rest on it (contact takes up any height
    /// error, the seat's flat top any tilt) and the placement is judged against the truth.
    fn release(&mut self, cx: &Context) {
        let (sc, t) = (cx.sc, cx.t);
        let f = sc.fixture.as_ref().expect("a fixture");
        let seat_plan = cx.plan.seat.as_ref().expect("an assembly has a seat");
        let world_from_fixture = sc.world_from_fixture(t).expect("a fixture");
        let seat = world_from_fixture * seat_plan.fixture_from_seat;
        let Some(tcp_from_cube) = self.tcp_from_cube else { return };
        let carried = cx.world_from_rig * cx.plan.rig_from_tcp * tcp_from_cube;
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
        o.placement_position_error_mm = Some(mm);
        o.placement_orientation_error_deg = Some(yaw_error);
        o.place_time_s = Some(t);
        if mm <= f.tolerance_mm && yaw_error <= f.tolerance_deg {
            o.placed = true;
            o.events.push((t, format!("placed: {mm:.2} mm, {yaw_error:.2}° from the seat")));
        } else {
            o.events.push((
                t,
                format!(
                    "placement missed: {mm:.2} mm, {yaw_error:.2}° from the seat (tolerance {} mm, {}°)",
                    f.tolerance_mm, f.tolerance_deg
                ),
            ));
        }
    }
}

/// The settle check of a visual servo: the error has stayed at or below `task.converged_px`
/// for `task.settle_s`. Returns the closing motion to start from here when it has.
fn settle(cx: &Context, settled_since: &mut Option<f64>) -> Option<Closing> {
    let task = &cx.sc.task;
    if cx.err_px <= task.converged_px {
        let since = *settled_since.get_or_insert(cx.t);
        if cx.t - since >= task.settle_s {
            // Start the closing motion from where the vision says the face is.
            return Some(Closing { t0: cx.t, world_from_rig_at_convergence: cx.world_from_rig });
        }
    } else {
        *settled_since = None;
    }
    None
}

/// A Cartesian servo of the rig onto a reference pose moving at `ff_world` (m/s, world frame).
fn cartesian_twist(cx: &Context, world_from_rig_ref: &Isometry3<f64>, ff_world: Vector3<f64>) -> Vector6<f64> {
    let gain = cx.sc.task.cartesian_gain;
    let (ep, er) = pose_error(&cx.world_from_rig, world_from_rig_ref);
    let v_world = ep * gain + ff_world;
    let w_world = er * gain;
    let r = cx.world_from_rig.rotation.inverse();
    let (v, w) = (r * v_world, r * w_world);
    Vector6::new(v.x, v.y, v.z, w.x, w.y, w.z)
}

/// The closing motion on `servo`'s face (the cube, or the seat): the tool centre point comes
/// down along the tool axis at `speed` from `standoff_m` above the object, which is where its
/// predicted motion puts it when the command acts. Also says whether the motion is over.
fn closing_twist(
    cx: &Context,
    servo: &VisualServo,
    closing: &Closing,
    top_above_origin: f64,
    standoff_m: f64,
    speed: f64,
) -> (Vector6<f64>, bool) {
    let (sc, t) = (cx.sc, cx.t);
    let dt = sc.dt;
    // Aim where the object will be when this command acts (after the latency).
    let lead = (sc.latency_frames as f64 + 1.0) * dt;
    let pred = servo.predicted(cx, closing, top_above_origin, t + lead);
    let next = servo.predicted(cx, closing, top_above_origin, t + lead + dt);
    let standoff = (standoff_m - speed * (t - closing.t0)).max(0.0);
    let v = (next.translation.vector - pred.translation.vector) / dt;
    let rig_from_tcp = cx.plan.rig_from_tcp;
    let world_from_rig_ref = pred * cube_from_tcp(standoff, servo.target.turn) * rig_from_tcp.inverse();
    let axis = world_from_rig_ref.rotation * (rig_from_tcp.rotation * Vector3::z());
    let closing_speed = if standoff > 0.0 { speed } else { 0.0 };
    let twist = cartesian_twist(cx, &world_from_rig_ref, v + axis * closing_speed);
    let (ep, er) = pose_error(&cx.world_from_rig, &world_from_rig_ref);
    let arrived =
        ep.norm() < sc.task.arrival_tolerance_mm / 1000.0 && er.norm() < sc.task.arrival_tolerance_deg.to_radians();
    let timeout = t - closing.t0 > standoff_m / speed + sc.task.closing_timeout_s;
    (twist, standoff == 0.0 && (arrived || timeout))
}
