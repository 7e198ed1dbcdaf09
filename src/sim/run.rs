//! The closed loop: world → renderer → vision → controller → joints → world, one fixed control
//! period at a time. A step reads as the loop it is: the poses of the rig and the cube, the exact
//! projections (the truth), the capture, the measurement, the task's command, the body's motion,
//! and the record. What is fixed for the run is in [`super::plan`], the arm or free rig in
//! [`super::body`], rendering in [`super::capture`], the phases in [`super::task`].

use nalgebra::{Isometry3, Vector3, Vector6};

use super::body::{Body, Posture};
use super::capture::{Capture, CaptureStats, Exact, Frame, RendererRef, SubFrameStats, TimedFrame};
pub use super::error::SimError;
use super::plan::{CornerPixels, Plan};
use super::task::{Context, SeenAt, Task};
pub use super::task::{Phase, RunOutcome};
use super::world::{cube_object, face_corners, square_corners, table_object, target_object, Table};
use crate::camera::Timing;
use crate::render::{Renderer, Scene};
use crate::scenario::{Scenario, SourceKind};
use crate::servo::{joints, POINTS};
use crate::vision::{FeatureSource, ImageWindow, StereoMeasurement};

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
    pub world_from_true_rig: Isometry3<f64>,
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
    /// Feature error (the largest distance of a measured feature from its goal, px), NaN when a feature is missing.
    pub err_px: f64,
    pub cond: f64,
    pub twist: Vector6<f64>,
}

/// The frames a run renders, if asked: (step, left, right, external).
/// What receives each step's frame (its step and its images), when frames are written.
pub type FrameSink<'a> = &'a mut dyn FnMut(usize, &Frame);

/// Where a step's features come from.
enum Features {
    /// The run's own feature source, on the step's rendered frame.
    Measured,
    /// Features measured by the caller (see [`Simulator::step_given`]).
    Given(Box<StereoMeasurement>),
}

/// What commands a step's twist.
enum Command {
    /// The task: its phase's controller or motion, and the phases advance.
    Task,
    /// A twist given by the caller (see [`Simulator::step_commanded`]); the phases hold.
    Twist(Vector6<f64>),
}

/// One run of a scenario: its plan, the body that carries the cameras, the cameras, and the task.
pub struct Simulator<'r> {
    pub scenario: Scenario,
    plan: Plan,
    body: Body,
    capture: Capture<'r>,
    task: Task,
    table: Table,
    step: usize,
    /// The frame [`Simulator::frame_now`] captured for a step, used by that step.
    held: Option<(usize, Frame)>,
    /// The exposure of the next frame, s: `camera.exposure_s`, or what auto exposure chose.
    exposure_s: f64,
    /// The checks on features handed in ([`Simulator::step_given`]).
    given: super::given::Checks,
    /// The last full handed-in measurement of the servo phase, and the exact corners then: what
    /// a missed grasp is explained by.
    given_at_servo: Option<(CornerPixels, CornerPixels)>,
}

impl Simulator<'static> {
    /// [`Simulator::new`] with a renderer of its own (a simulator that lives by itself, e.g.
    /// behind a binding to another language).
    pub fn owning(scenario: Scenario, renderer: Option<Renderer>, external_view: bool) -> Result<Self, SimError> {
        Self::with_renderer(scenario, renderer.map(|r| RendererRef::Owned(Box::new(r))), external_view)
    }

    /// [`Simulator::new`] on a renderer shared with other simulations (stepped in lock-step on
    /// one thread, their frames batched: see [`Simulator::prepare_frame`]).
    pub fn sharing(
        scenario: Scenario,
        renderer: std::sync::Arc<std::sync::Mutex<Renderer>>,
        external_view: bool,
    ) -> Result<Self, SimError> {
        Self::with_renderer(scenario, Some(RendererRef::Shared(renderer)), external_view)
    }
}

/// The state of a run before its next step: the poses, and the exact projections of the face
/// the cameras work on (the cube's top face; the fixture's seat in the place phases).
#[derive(Debug, Clone)]
pub struct Snapshot {
    /// The step about to run, and its time (s).
    pub step: usize,
    pub t: f64,
    pub phase: Phase,
    /// The true cameras' rig frame (what log.csv writes as `rig_*`).
    pub world_from_true_rig: Isometry3<f64>,
    pub world_from_cube: Isometry3<f64>,
    pub world_from_fixture: Option<Isometry3<f64>>,
    /// The face the cameras work on: "cube" (its top face) or "seat" (the fixture's), its
    /// object's pose and edge, and the side of the square whose corners are the features as a
    /// fraction of the face's (a tag's black square, else 1): the features are
    /// `world::square_corners(target_size, target_fraction)` in that frame.
    pub target: &'static str,
    pub world_from_target: Isometry3<f64>,
    pub target_size: f64,
    pub target_fraction: f64,
    /// The true cameras' optical frames (left, right).
    pub world_from_cameras: [Isometry3<f64>; 2],
    /// Exact pixels (NaN outside an image or behind a camera) and depths in the true rig frame.
    pub exact: Exact,
    /// When the rows of this step's frame are exposed.
    pub timing: Timing,
}

impl<'r> Simulator<'r> {
    /// Prepares a run. `renderer` is needed unless the scenario uses the ideal feature source.
    pub fn new(scenario: Scenario, renderer: Option<&'r mut Renderer>, external_view: bool) -> Result<Self, SimError> {
        Self::with_renderer(scenario, renderer.map(RendererRef::Lent), external_view)
    }

    fn with_renderer(
        scenario: Scenario,
        renderer: Option<RendererRef<'r>>,
        external_view: bool,
    ) -> Result<Self, SimError> {
        // (`[randomize]` drawn here too, for those who make a simulator themselves.)
        let scenario = scenario.randomized().map_err(|e| SimError::Invalid(e.to_string()))?;
        let plan = Plan::new(&scenario)?;
        let task = Task::new(&scenario, &plan)?;
        let body = Body::new(&plan, &scenario);
        let images = scenario.vision.source == SourceKind::Pixels;
        let capture =
            Capture::new(&scenario, plan.true_rig, plan.model_rig_from_true_rig, renderer, images, external_view)?;
        let mut task = task;
        task.outcome.renderer = capture.renderer_name();
        let exposure_s = scenario.camera.exposure_s;
        Ok(Simulator {
            scenario,
            plan,
            body,
            capture,
            task,
            table: Table::default(),
            step: 0,
            held: None,
            exposure_s,
            given: Default::default(),
            given_at_servo: None,
        })
    }

    pub fn phase(&self) -> Phase {
        self.task.phase()
    }

    /// Events and results so far.
    pub fn outcome(&self) -> &RunOutcome {
        &self.task.outcome
    }

    /// What the run fixed before its first step.
    pub fn plan(&self) -> &Plan {
        &self.plan
    }

    /// From now on, every frame also renders both eyes in colour ([`Frame::color`]: the lens
    /// applied, without the sensor's noise; the gray images stay what the vision sees).
    pub fn enable_color(&mut self) -> Result<(), SimError> {
        self.held = None;
        self.capture.enable_color()
    }

    /// Whether frames carry colour images of the eyes ([`Simulator::enable_color`]).
    pub fn color_enabled(&self) -> bool {
        self.capture.color_enabled()
    }

    /// Whether each step submits the next frame before its own vision and control run (on by
    /// default). The results are the same either way; off, each frame renders only when its step
    /// needs it, which is slower wherever the renderer works beside the CPU (a GPU, or
    /// lavapipe's threads).
    pub fn set_render_ahead(&mut self, on: bool) {
        self.capture.set_render_ahead(on);
    }

    /// Whether frames render only the areas of interest (on by default): while the feature
    /// source tracks and says which windows of the images it will read, only those windows
    /// are rendered (with the same camera and projection, and the noise the whole image has
    /// there), and the source measures from them; acquisition, a lost face, written frames,
    /// colour, the overview and a distorted lens render the whole images. On lavapipe the
    /// results are byte-identical either way; off, every frame renders whole (for a renderer
    /// whose windows differ from its whole images in the last bits).
    pub fn set_areas_of_interest(&mut self, on: bool) {
        self.capture.set_areas_of_interest(on);
    }

    /// How the frames so far were captured (how many as areas of interest, how many foreseen
    /// by the render ahead, pixels per camera).
    pub fn capture_stats(&self) -> CaptureStats {
        self.capture.stats
    }

    /// Closes the loop on `source` instead of the built-in detector for the cube (an
    /// assembly's seat keeps its own). A source that reads pixels needs the renderer.
    pub fn set_feature_source(&mut self, source: Box<dyn FeatureSource>) -> Result<(), SimError> {
        if source.needs_images() && !self.capture.renders() {
            return Err(SimError::Invalid(
                "a feature source that reads pixels needs rendered frames: a renderer, and vision.source = \"pixels\""
                    .into(),
            ));
        }
        self.task.set_cube_source(source);
        Ok(())
    }

    pub fn steps(&self) -> usize {
        (self.scenario.duration_s / self.scenario.dt).round() as usize
    }

    /// Whether the run is over (its duration, or the task done).
    pub fn done(&self) -> bool {
        self.step >= self.steps() || self.task.phase() == Phase::Done
    }

    /// The poses and exact projections before the next step.
    pub fn snapshot(&self) -> Snapshot {
        let (sc, plan, phase) = (&self.scenario, &self.plan, self.task.phase());
        let t = self.step as f64 * sc.dt;
        // Poses: the rig where the robot says it is, the cameras where they really are.
        let world_from_model_rig = self.body.world_from_model_rig();
        let world_from_cube = self.task.world_from_cube(sc, plan, t, &world_from_model_rig);
        let world_from_true_rig = self.capture.world_from_true_rig(&world_from_model_rig);
        let world_from_fixture = sc.world_from_fixture(t);
        // Truth: the exact projections of the face the cameras work on (the cube, or the seat).
        let (target, world_from_target, target_size, target_fraction) =
            match (&sc.fixture, world_from_fixture, phase.on_seat()) {
                (Some(f), Some(w), true) => ("seat", w, f.size_m, 1.0),
                _ => ("cube", world_from_cube, sc.cube.size_m, sc.cube.feature_fraction()),
            };
        let corners = square_corners(target_size, target_fraction);
        let timing = self.timing();
        let exact = if timing.is_instant() {
            self.capture.exact(t, &world_from_true_rig, &world_from_target, &corners)
        } else {
            let on_seat = target == "seat";
            let poses_at = |at: f64| {
                let (rig, cube) = self.poses_before(t - at);
                let target = if on_seat { sc.world_from_fixture(at).unwrap_or(cube) } else { cube };
                (rig, target)
            };
            self.capture.exact_timed(&timing, t, &poses_at, &corners)
        };
        let rig = &self.plan.true_rig;
        Snapshot {
            step: self.step,
            t,
            phase,
            world_from_true_rig,
            world_from_cube,
            world_from_fixture,
            target,
            world_from_target,
            target_size,
            target_fraction,
            world_from_cameras: [world_from_true_rig * rig.rig_from_left(), world_from_true_rig * rig.rig_from_right()],
            exact,
            timing,
        }
    }

    /// When the rows of the next frame are exposed: the scenario's shutter and readout, and the
    /// exposure auto exposure chose (or `camera.exposure_s`).
    pub fn timing(&self) -> Timing {
        let c = &self.scenario.camera;
        Timing::new(c.shutter, self.exposure_s, c.readout_s, c.height)
    }

    /// The true rig and the cube `back` seconds before the next step (on the body's path over
    /// the last two periods).
    fn poses_before(&self, back: f64) -> (Isometry3<f64>, Isometry3<f64>) {
        let sc = &self.scenario;
        let t = self.step as f64 * sc.dt - back;
        let model = self.body.posture_before(back).world_from_model_rig;
        let cube = self.task.world_from_cube(sc, &self.plan, t, &model);
        (self.capture.world_from_true_rig(&model), cube)
    }

    /// How the timed frames so far were made (sub-frames, the bound's cuts); all zero for an
    /// instantaneous camera.
    pub fn subframe_stats(&self) -> SubFrameStats {
        self.capture.timed
    }

    /// Renders the next step's frame from sub-frames through its exposure (see
    /// [`Capture::frame_timed`]): as many as the fastest image motion of the cube's corners
    /// over the frame's span asks for.
    fn render_timed(
        &mut self,
        with_external: bool,
        asked: [Option<crate::camera::PixelRect>; 2],
    ) -> Result<Option<Frame>, SimError> {
        let sc = &self.scenario;
        let t = self.step as f64 * sc.dt;
        let timing = self.timing();
        let (a, b) = timing.span(t);
        let times: Vec<f64> = (0..=8).map(|k| a + (b - a) * k as f64 / 8.0).collect();
        let poses_at = |at: f64| self.poses_before(t - at);
        let speed = self.capture.image_speed(&times, &poses_at, sc.cube.size_m);
        let subframes = timing.subframes(t, speed, sc.camera.subframe_step_px, sc.camera.max_subframes);
        let instants = (0..subframes.len())
            .map(|j| {
                let at = subframes.time(j);
                let posture = self.body.posture_before(t - at);
                let cube = self.task.world_from_cube(sc, &self.plan, at, &posture.world_from_model_rig);
                (
                    scene(sc, &self.plan, &self.table, at, &cube, &self.body, Some(&posture)),
                    posture.world_from_model_rig,
                )
            })
            .collect();
        let timed = TimedFrame { subframes: &subframes, instants, speed_px_s: speed, exposure_s: timing.exposure };
        let frame = self.capture.frame_timed(self.step as u64, timed, with_external, asked)?;
        self.task.outcome.subframes = Some(self.capture.timed);
        Ok(frame)
    }

    /// When this step's measurement was seen: each measured corner at the middle of its row's
    /// exposure (by the row it was measured on), unless the camera is instantaneous or the
    /// scenario ignores capture times.
    fn seen_at(&self, t: f64, measured: &CornerPixels, world_from_model_rig: &Isometry3<f64>) -> SeenAt {
        let sc = &self.scenario;
        let timing = self.timing();
        let mut seen = SeenAt::now(t, *world_from_model_rig);
        if timing.is_instant() || sc.vision.ignore_capture_time {
            return seen;
        }
        let (mut sum, mut n) = (0.0, 0.0);
        for (i, row) in measured.iter().enumerate() {
            for cam in 0..2 {
                let v = row[2 * cam + 1];
                if v.is_finite() {
                    let age = t - timing.seen_at(v, t);
                    seen.age[cam][i] = age;
                    sum += age;
                    n += 1.0;
                }
            }
        }
        if n > 0.0 {
            let age = sum / n;
            seen.t = t - age;
            seen.world_from_model_rig = self.body.posture_before(age).world_from_model_rig;
        }
        seen
    }

    /// The scene the next step renders (the table, the cube, the fixture, the occluders in
    /// force, the arm where it is).
    pub fn scene_now(&self) -> Scene {
        let sc = &self.scenario;
        let t = self.step as f64 * sc.dt;
        let world_from_cube = self.task.world_from_cube(sc, &self.plan, t, &self.body.world_from_model_rig());
        scene(sc, &self.plan, &self.table, t, &world_from_cube, &self.body, None)
    }

    /// The frame the next step sees (noise included; the overview too when `with_external` and
    /// the simulator was made with the external view), rendered now and kept for that step,
    /// which then does not render it again. None without rendered views, or when the run is over.
    pub fn frame_now(&mut self, with_external: bool) -> Result<Option<&Frame>, SimError> {
        if self.done() {
            return Ok(None);
        }
        // `render` hands back the held frame when it still fits, so nothing renders twice.
        let world_from_rig = self.body.world_from_model_rig();
        let frame = self.render(&world_from_rig, with_external, [None, None])?;
        self.held = frame.map(|f| (self.step, f));
        Ok(self.held.as_ref().map(|(_, f)| f))
    }

    /// Renders the current step's scene (only the areas `asked`, where both are given and
    /// areas of interest are on), and submits the next one's when render-ahead is on.
    fn render(
        &mut self,
        world_from_rig: &Isometry3<f64>,
        with_external: bool,
        asked: [Option<crate::camera::PixelRect>; 2],
    ) -> Result<Option<Frame>, SimError> {
        if let Some((k, f)) = self.held.take() {
            // A held window serves a step that reads no more than it.
            let windows_fit = match (f.windows, asked) {
                (None, _) => true,
                (Some(w), [Some(a), Some(b)]) => w[0].contains(&a) && w[1].contains(&b),
                (Some(_), _) => false,
            };
            if k == self.step
                && windows_fit
                && (f.external.is_some() || !with_external)
                && (f.color.is_some() || !self.capture.color_enabled())
            {
                return Ok(Some(f));
            }
        }
        if !self.timing().is_instant() {
            return self.render_timed(with_external, asked);
        }
        let sc = &self.scenario;
        let t = self.step as f64 * sc.dt;
        let world_from_cube = self.task.world_from_cube(sc, &self.plan, t, world_from_rig);
        let scene = scene(sc, &self.plan, &self.table, t, &world_from_cube, &self.body, None);
        let next = if self.capture.renders_ahead() { self.next_frame() } else { None };
        self.capture.frame(self.step as u64, scene, world_from_rig, next, with_external, asked)
    }

    /// Advances one control period: poses → truth → capture → measure → task → body → record.
    /// Returns None when the run is over.
    pub fn step(&mut self, frames: Option<FrameSink>) -> Result<Option<StepRecord>, SimError> {
        self.advance(frames, Features::Measured, Command::Task)
    }

    /// [`Simulator::step`] on features measured elsewhere (a detector of the caller's own, run
    /// on [`Simulator::frame_now`]'s images) instead of the run's feature source: they are what
    /// the controller sees this step (a frame the scenario drops is still dropped). Nothing is
    /// rendered for the step unless `frames` asks for it.
    pub fn step_given(
        &mut self,
        measurement: StereoMeasurement,
        frames: Option<FrameSink>,
    ) -> Result<Option<StepRecord>, SimError> {
        self.advance(frames, Features::Given(Box::new(measurement)), Command::Task)
    }

    /// One control period with the rig's twist given (rig frame, m/s and rad/s) instead of the
    /// task's controller: the features are still measured (by the run's source, or `given`) and
    /// recorded, and the twist is held within the arm's speed limits and joints' limits like any
    /// command; the task's phases do not advance (the caller judges success).
    pub fn step_commanded(
        &mut self,
        twist: Vector6<f64>,
        given: Option<StereoMeasurement>,
        frames: Option<FrameSink>,
    ) -> Result<Option<StepRecord>, SimError> {
        if twist.iter().any(|v| !v.is_finite()) {
            return Err(SimError::Invalid(format!("the commanded twist {:?} must be finite", twist.as_slice())));
        }
        let features = match given {
            Some(m) => Features::Given(Box::new(m)),
            None => Features::Measured,
        };
        self.advance(frames, features, Command::Twist(twist))
    }

    /// What the checks on handed-in features judge by: the controller's cameras (its belief, as
    /// everything it does), the speed limits, the cube's peak speed.
    fn given_limits(&self) -> super::given::Limits {
        let sc = &self.scenario;
        let cam = sc.controller_camera();
        super::given::Limits {
            width: cam.width,
            height: cam.height,
            fx: cam.fx,
            cx: cam.cx,
            cy: cam.cy,
            baseline_m: sc.controller_baseline(),
            dt: sc.dt,
            max_linear: sc.robot.joints.max_linear_speed,
            max_angular: sc.robot.joints.max_angular_speed,
            cube_speed: sc.cube.motion.peak_speed(),
        }
    }

    /// The goal pixels of the face the cameras work on now ((ul, vl, ur, vr) per corner).
    pub fn goal_px(&self) -> CornerPixels {
        self.task.goal_px()
    }

    /// Ends the run and gives back the renderer it owned ([`Simulator::owning`]), for the next.
    pub fn into_renderer(self) -> Option<Renderer> {
        let Simulator { capture, .. } = self;
        capture.into_owned_renderer()
    }

    fn advance(
        &mut self,
        frames: Option<FrameSink>,
        features: Features,
        command: Command,
    ) -> Result<Option<StepRecord>, SimError> {
        if self.done() {
            return Ok(None);
        }
        let Snapshot { t, phase, world_from_true_rig, world_from_cube, world_from_fixture, exact, .. } =
            self.snapshot();
        let world_from_model_rig = self.body.world_from_model_rig();
        // Capture and measure: every frame while looking (and, with --frames, always); with
        // features given, only what `frames` asks for.
        let mut measurement = StereoMeasurement::default();
        // Read before `features` is consumed: the servo's last handed-in measurement is kept.
        let handed_in = matches!(features, Features::Given(_));
        let renders = match &features {
            Features::Given(_) => frames.is_some(),
            Features::Measured => phase.looking() || frames.is_some(),
        };
        let measures = self.measures(phase, t);
        // Only the areas the feature source will read, when it can tell and nothing else needs
        // the whole images.
        let asked = match (&features, &frames, measures) {
            (Features::Measured, None, true) => self.task.servo_mut().source.areas_of_interest(),
            _ => [None, None],
        };
        let mut frame = if renders { self.render(&world_from_model_rig, frames.is_some(), asked)? } else { None };
        match features {
            Features::Given(m) if measures => {
                let limits = self.given_limits();
                measurement = self.given.check(*m, self.step, &limits);
            }
            Features::Given(_) => {}
            Features::Measured if measures => {
                let source = &mut self.task.servo_mut().source;
                let from_windows = match &frame {
                    Some(Frame { left, right, windows: Some([wl, wr]), deep, .. }) => source.measure_windows(
                        ImageWindow { image: left, rect: *wl, deep: deep.as_ref().map(|d| d.eye(0)) },
                        ImageWindow { image: right, rect: *wr, deep: deep.as_ref().map(|d| d.eye(1)) },
                        &exact.truth,
                    ),
                    _ => None,
                };
                measurement = match from_windows {
                    Some(m) => m,
                    None => {
                        // The windows were not enough (the tracker lost the face): the whole
                        // images of the same frame.
                        if frame.as_ref().is_some_and(|f| f.windows.is_some()) {
                            frame = self.render(&world_from_model_rig, false, [None, None])?;
                        }
                        let source = &mut self.task.servo_mut().source;
                        match &frame {
                            Some(f @ Frame { deep: Some(d), .. }) => source.measure_deep(
                                Some(&f.left),
                                Some(&f.right),
                                [Some(d.eye(0)), Some(d.eye(1))],
                                &exact.truth,
                            ),
                            Some(f) => source.measure(Some(&f.left), Some(&f.right), &exact.truth),
                            None => source.measure(None, None, &exact.truth),
                        }
                    }
                };
            }
            Features::Measured => {}
        }
        if let (Some(sink), Some(f)) = (frames, &frame) {
            sink(self.step, f);
        }
        self.held = None;
        let (sc, plan) = (&self.scenario, &self.plan);
        let measured = measured_row(&measurement);
        let err_px = feature_error(&measured, &self.task.goal_px());
        let seen = self.seen_at(t, &measured, &world_from_model_rig);
        // Auto exposure: the next frame's exposure from this one's digital numbers.
        if let (Some(ae), Some(f)) = (sc.camera.auto_exposure(), &frame) {
            self.exposure_s = auto_exposure(ae, &sc.camera.sensor, self.exposure_s, f, &measurement.left);
        }
        // Task: the command of the phase, and the next phase.
        let cx = Context {
            sc,
            plan,
            step: self.step,
            t,
            world_from_model_rig,
            rig_at_effect: self.body.rig_at_effect(),
            executed: self.body.executed(),
            turn_room: self.body.turn_room(),
            depth_true: exact.depth,
            err_px,
            can_grasp: self.body.can_grasp(),
            seen,
        };
        let (stage, depth, cond, twist, saturate) = match command {
            // A twist from outside (a learned controller): the task's phases do not advance.
            Command::Twist(twist) => ("external", [f64::NAN; POINTS], f64::NAN, twist, true),
            Command::Task => {
                let before = self.task.outcome.events.len();
                let (c, saturate) = self.task.control(&cx, &measurement);
                // A missed grasp after a servo on handed-in features says what was wrong with them.
                let missed = self.task.outcome.events[before..]
                    .iter()
                    .any(|(_, e)| matches!(e, super::event::Event::GraspMissed { .. }));
                if let (true, Some((measured, truth))) = (missed, self.given_at_servo) {
                    if let Some(reason) = super::given::diagnose(&measured, &truth) {
                        self.task.outcome.events.push((t, super::event::Event::MissedBecause { reason }));
                    }
                }
                (c.stage, c.depth, c.cond, c.twist, saturate)
            }
        };
        if handed_in && phase == Phase::Servo && measured.iter().all(|r| r.iter().all(|v| v.is_finite())) {
            self.given_at_servo = Some((measured, exact.px));
        }
        let j = &sc.robot.joints;
        let twist =
            if saturate { joints::saturate_twist(&twist, j.max_linear_speed, j.max_angular_speed) } else { twist };
        // Body: the command acts after the latency; the arm follows within its limits.
        let moved = self.body.advance(twist);
        self.step += 1;
        Ok(Some(StepRecord {
            t,
            phase,
            stage,
            q: moved.q,
            dq: moved.dq,
            world_from_flange: moved.world_from_flange,
            world_from_true_rig,
            world_from_cube,
            world_from_fixture,
            measured,
            truth: exact.px,
            depth,
            depth_true: exact.depth,
            err_px,
            cond,
            twist,
        }))
    }

    /// Whether a step at time `t` in `phase` measures features (it looks, and its frame is not
    /// dropped).
    fn measures(&self, phase: Phase, t: f64) -> bool {
        let sc = &self.scenario;
        phase.looking() && !sc.faults.frame_dropped(t, sc.dt)
    }

    /// Renders the frame the next [`Simulator::step`] (without frames to write) will see, as
    /// that step would (the areas of interest its feature source asks for), and keeps it for
    /// that step; nothing when that step renders nothing. A program stepping many simulations
    /// on one batching renderer ([`Renderer::set_batching`]) calls this on each, flushes, and
    /// then steps each: their next frames render together while the steps run. The results
    /// are the same as stepping alone.
    pub fn prepare_frame(&mut self) -> Result<(), SimError> {
        let phase = self.task.phase();
        if self.done() || !phase.looking() {
            return Ok(());
        }
        let t = self.step as f64 * self.scenario.dt;
        let asked =
            if self.measures(phase, t) { self.task.servo_mut().source.areas_of_interest() } else { [None, None] };
        let world_from_rig = self.body.world_from_model_rig();
        let frame = self.render(&world_from_rig, false, asked)?;
        self.held = frame.map(|f| (self.step, f));
        Ok(())
    }

    /// What the next step will most likely render, known before this step's vision runs: with
    /// a command latency of a frame or more, the twist the arm executes over this period was
    /// decided by an earlier frame. None when the next step cannot be foreseen (no latency, or
    /// the run ends). A phase change, a grasp or a release in this step makes the guess wrong;
    /// the next step then sees that its scene differs and renders afresh.
    fn next_frame(&self) -> Option<(Scene, Isometry3<f64>)> {
        if self.step + 1 >= self.steps() {
            return None;
        }
        let posture = self.body.peek()?;
        let t_next = (self.step + 1) as f64 * self.scenario.dt;
        let world_from_cube =
            self.task.world_from_cube(&self.scenario, &self.plan, t_next, &posture.world_from_model_rig);
        let scene =
            scene(&self.scenario, &self.plan, &self.table, t_next, &world_from_cube, &self.body, Some(&posture));
        Some((scene, posture.world_from_model_rig))
    }
}

/// The scene at time `t`: the table, the cube, the fixture, the occluders in force, the arm
/// (at `posture`, or where it is).
fn scene(
    sc: &Scenario,
    plan: &Plan,
    table: &Table,
    t: f64,
    world_from_cube: &Isometry3<f64>,
    body: &Body,
    posture: Option<&Posture>,
) -> Scene {
    let mut scene = Scene::default();
    sc.scene.apply(&mut scene);
    match &plan.table_with_image {
        Some(t) => scene.objects.push(t.clone()),
        None => scene.objects.push(table_object(table)),
    }
    scene.objects.push(target_object(*world_from_cube, sc.cube.size_m, sc.cube.tag()));
    scene.objects.extend(plan.clutter.iter().map(|d| d.object(t)));
    if let (Some(f), Some(pose)) = (&sc.fixture, sc.world_from_fixture(t)) {
        scene.objects.push(cube_object(pose, f.size_m));
    }
    let size = sc.cube.size_m;
    for o in sc.faults.occluders.iter().filter(|o| t >= o.start_s && t < o.start_s + o.duration_s) {
        let c = face_corners(size)[o.corner];
        let above = world_from_cube * Isometry3::translation(c.x, c.y, c.z + 0.012);
        scene.objects.push(crate::render::SceneObject {
            world_from_object: above,
            shape: crate::render::Shape::Box { size: Vector3::new(o.size_m, o.size_m, 0.004) },
            rgba: [0.18, 0.18, 0.2, 1.0],
            material: crate::render::Material::Plain,
        });
    }
    body.draw(&mut scene, posture);
    scene
}

/// A measurement as log.csv records it: (ul, vl, ur, vr) per corner, NaN where missing.
fn measured_row(m: &StereoMeasurement) -> CornerPixels {
    let mut measured = [[f64::NAN; 4]; POINTS];
    for (row, (l, r)) in measured.iter_mut().zip(m.left.iter().zip(&m.right)) {
        if let Some(p) = l {
            row[0] = p.x;
            row[1] = p.y;
        }
        if let Some(p) = r {
            row[2] = p.x;
            row[3] = p.y;
        }
    }
    measured
}

/// The feature error of a frame: the largest distance in pixels between a measured feature
/// and its goal, over the corners and both images; NaN when no feature was measured (a corner
/// missing in one image, or in both, leaves the others to judge).
/// The exposure after a frame taken with `exposure_s`: scaled so that the face the detector
/// found in the left image (the mean of its inner part) reads `target_dn` above the black
/// level, or without a face the brightest percent of the image; by at most a factor of 2 a frame,
/// within the auto exposure's bounds.
fn auto_exposure(
    ae: &crate::scenario::AutoExposure,
    sensor: &crate::camera::sensor::SensorConfig,
    exposure_s: f64,
    frame: &Frame,
    left: &[Option<nalgebra::Point2<f64>>; 4],
) -> f64 {
    let Some(metered) = frame.metered_dn(left) else { return exposure_s };
    let black = sensor.black_level_dn;
    let ratio = ((ae.target_dn - black) / (metered - black).max(1.0)).clamp(0.5, 2.0);
    (exposure_s * ratio).clamp(ae.min_exposure_s, ae.max_exposure_s)
}

pub fn feature_error(measured: &CornerPixels, goal_px: &CornerPixels) -> f64 {
    let mut err_px = f64::NAN;
    for i in 0..POINTS {
        for cam in 0..2 {
            let (u, v) = (measured[i][2 * cam], measured[i][2 * cam + 1]);
            if u.is_finite() && v.is_finite() {
                let d = (u - goal_px[i][2 * cam]).hypot(v - goal_px[i][2 * cam + 1]);
                err_px = if err_px.is_nan() { d } else { err_px.max(d) };
            }
        }
    }
    err_px
}
