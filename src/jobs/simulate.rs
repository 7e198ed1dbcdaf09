//! Runs a scenario to the end and writes its outputs into a folder.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::Instant;

use crate::record::dataset::DatasetWriter;
use crate::record::summary::{self, Summary};
use crate::render::Renderer;
use crate::scenario::Scenario;
use crate::sim::capture::CaptureStats;
use crate::sim::run::{FrameSink, RunOutcome, SimError, Simulator, StepRecord};

/// The result of a finished run.
pub struct Finished {
    pub records: Vec<StepRecord>,
    pub outcome: RunOutcome,
    pub summary: Summary,
    /// How the frames were captured (areas of interest, render ahead).
    pub capture: CaptureStats,
}

/// Options of a run.
pub struct SimulateOptions<'a> {
    /// Write left, right and external PNGs of every frame into this folder.
    pub frames: Option<PathBuf>,
    /// Called after each step with (step, total).
    pub progress: Option<&'a mut dyn FnMut(usize, usize)>,
    /// Stream log.csv here as the run goes (header first), instead of keeping it all in memory.
    pub log: Option<&'a mut dyn std::io::Write>,
    /// Keep every k-th step in `Finished::records` (1: all; 0: none). The metrics always see all.
    pub keep_every: usize,
    /// Hold the rig where it starts (no control): the frames follow the scenario's scripted
    /// motions only (`stereo-servo render`).
    pub hold: bool,
    /// Write the run as an animation (`run.gif`) and a still (`montage.png`) into this folder.
    pub video: Option<PathBuf>,
    /// Render every frame whole (no areas of interest: see [`Simulator::set_areas_of_interest`]).
    pub full_frames: bool,
    /// Called before the first step with each warning of the run's plan (a mesh left out
    /// under `robot.allow_missing_meshes`).
    pub warn: Option<&'a mut dyn FnMut(&super::job::Warning)>,
    /// Asked after each step: true ends the run there with [`SimError::Stopped`] (a front end's
    /// Ctrl-C).
    pub stop: Option<&'a (dyn Fn() -> bool + Sync)>,
}

impl Default for SimulateOptions<'_> {
    fn default() -> Self {
        SimulateOptions {
            frames: None,
            progress: None,
            log: None,
            keep_every: 1,
            hold: false,
            video: None,
            full_frames: false,
            warn: None,
            stop: None,
        }
    }
}

/// An I/O error while writing `what`, as the run reports it.
fn cannot_write(what: &'static str) -> impl FnOnce(std::io::Error) -> SimError {
    move |source| SimError::Write { what, source }
}

/// Runs `scenario` to its end.
pub fn simulate(
    scenario: &Scenario,
    renderer: Option<&mut Renderer>,
    mut options: SimulateOptions,
) -> Result<Finished, SimError> {
    let started = Instant::now();
    // Its `[randomize]` keys drawn from its seed: what the run, its records and its summary see.
    let randomized = scenario.randomized().map_err(|e| SimError::Invalid(e.to_string()))?;
    let scenario = &randomized;
    let images = options.frames.is_some() || options.video.is_some();
    let mut sim = Simulator::new(scenario.clone(), renderer, images)?;
    if let Some(w) = options.warn.as_mut() {
        sim.plan().warnings.iter().for_each(|m| w(&super::job::Warning::Robot(m.clone())));
    }
    sim.set_areas_of_interest(!options.full_frames);
    let total = sim.steps();
    let mut records = Vec::with_capacity(total.checked_div(options.keep_every).map_or(0, |n| n + 1));
    let mut metrics = summary::MetricsAccumulator::for_scenario(scenario);
    let mut frame_error: Option<std::io::Error> = None;
    if let Some(log) = options.log.as_mut() {
        writeln!(log, "{}", crate::record::log::csv_header()).map_err(cannot_write("log.csv"))?;
    }
    // With frames, the run's folder becomes a dataset (the frames' folder is `<run>/frames`).
    let mut dataset = match options.frames.as_ref().and_then(|f| f.parent()) {
        Some(root) => Some(
            DatasetWriter::begin(root, &sim.plan().true_rig, &sim.plan().model_rig, scenario.camera.timing(), true)
                .map_err(cannot_write("the dataset"))?,
        ),
        None => None,
    };
    let hold = options.hold;
    let step = move |sim: &mut Simulator, frames: Option<FrameSink>| {
        if hold {
            sim.step_commanded(nalgebra::Vector6::zeros(), None, frames)
        } else {
            sim.step(frames)
        }
    };
    let mut video = match &options.video {
        Some(dir) => Some(
            crate::record::video::VideoWriter::begin(&dir.join("run.gif"), scenario.dt)
                .map_err(cannot_write("run.gif"))?,
        ),
        None => None,
    };
    loop {
        let before = dataset.as_ref().map(|_| (sim.snapshot(), sim.scene_now()));
        let goal = sim.goal_px();
        let mut kept = None;
        let record = if images {
            let dir = options.frames.clone();
            // The eyes are copied only for the steps the animation keeps.
            let keep = video.as_ref().is_some_and(|v| v.wants(metrics.steps(), sim.phase().as_str()));
            let mut sink = |k: usize, f: &crate::sim::capture::Frame| {
                let (l, r, e) = (&f.left, &f.right, f.external.as_ref());
                if keep {
                    kept = Some((l.clone(), r.clone(), e.cloned()));
                }
                let Some(dir) = &dir else { return };
                let save = || -> std::io::Result<()> {
                    use crate::record::save_png;
                    let name = |eye: &str| dir.join(format!("{eye}_{k:05}.png"));
                    // A sensor deeper than 8 bits: the frames hold its digital numbers (16-bit PNG).
                    match &f.deep {
                        Some(d) => {
                            save_png(&name("left"), &d.left)?;
                            save_png(&name("right"), &d.right)?;
                        }
                        None => {
                            save_png(&name("left"), l)?;
                            save_png(&name("right"), r)?;
                        }
                    }
                    if let Some(e) = e {
                        save_png(&name("external"), e)?;
                    }
                    Ok(())
                };
                if let Err(err) = save() {
                    frame_error.get_or_insert(err);
                }
            };
            step(&mut sim, Some(&mut sink))?
        } else {
            step(&mut sim, None)?
        };
        let Some(record) = record else { break };
        if let (Some(v), Some((l, r, Some(e)))) = (video.as_mut(), kept.take()) {
            v.push(metrics.steps(), (&l, &r), &e, &record, &goal).map_err(cannot_write("run.gif"))?;
        }
        if let (Some(d), Some((snap, scene))) = (dataset.as_mut(), before) {
            d.frame(snap.step, &snap, &scene, &record).map_err(cannot_write("the dataset"))?;
        }
        metrics.push(&record);
        let k = metrics.steps();
        if let Some(log) = options.log.as_mut() {
            writeln!(log, "{}", crate::record::log::csv_row(&record)).map_err(cannot_write("log.csv"))?;
        }
        if options.keep_every > 0 && (k - 1).is_multiple_of(options.keep_every) {
            records.push(record);
        }
        if let Some(p) = options.progress.as_mut() {
            p(k, total);
        }
        if options.stop.is_some_and(|stop| stop()) {
            return Err(SimError::Stopped);
        }
        if let Some(e) = frame_error.take() {
            return Err(SimError::Frames(e));
        }
    }
    let outcome = sim.outcome().clone();
    if let (Some(v), Some(dir)) = (video, &options.video) {
        v.finish(&dir.join("montage.png")).map_err(cannot_write("montage.png"))?;
    }
    if let Some(d) = dataset {
        d.finish(scenario, &outcome.renderer).map_err(cannot_write("the dataset"))?;
    }
    let summary =
        Summary::new(scenario, &outcome, &metrics.metrics(), metrics.steps(), started.elapsed().as_secs_f64());
    Ok(Finished { records, outcome, summary, capture: sim.capture_stats() })
}

/// Runs stepped in lock-step on one renderer: each round renders the next frame of every run
/// in one submission (the renderer batching), then steps each run while those frames render.
/// Each run's results are what it gives alone (the same log and metrics; only its wall-clock
/// times differ). Runs come and go: a sweep's worker keeps its batch full.
pub struct Batch {
    renderer: std::sync::Arc<std::sync::Mutex<Renderer>>,
    runs: Vec<BatchRun>,
}

struct BatchRun {
    id: usize,
    scenario: Scenario,
    sim: Simulator<'static>,
    metrics: summary::MetricsAccumulator,
    started: Instant,
}

impl Batch {
    pub fn new(mut renderer: Renderer) -> Batch {
        renderer.set_batching(true);
        Batch { renderer: std::sync::Arc::new(std::sync::Mutex::new(renderer)), runs: Vec::new() }
    }

    /// Runs in the batch.
    pub fn len(&self) -> usize {
        self.runs.len()
    }

    pub fn is_empty(&self) -> bool {
        self.runs.is_empty()
    }

    /// Adds a run of `scenario`, known by `id`; an error when it cannot start.
    pub fn add(&mut self, id: usize, scenario: &Scenario) -> Result<(), SimError> {
        let scenario = &scenario.randomized().map_err(|e| SimError::Invalid(e.to_string()))?;
        let sim = Simulator::sharing(scenario.clone(), self.renderer.clone(), false)?;
        let metrics = summary::MetricsAccumulator::for_scenario(scenario);
        self.runs.push(BatchRun { id, scenario: scenario.clone(), sim, metrics, started: Instant::now() });
        Ok(())
    }

    /// One step of every run; returns the runs that ended (their ids and results), which
    /// leave the batch.
    pub fn step(&mut self) -> Vec<(usize, Result<Finished, SimError>)> {
        let mut failed: Vec<Option<SimError>> = self.runs.iter_mut().map(|r| r.sim.prepare_frame().err()).collect();
        self.renderer.lock().unwrap_or_else(|e| e.into_inner()).flush();
        let mut ended = vec![false; self.runs.len()];
        for (k, run) in self.runs.iter_mut().enumerate() {
            if failed[k].is_some() {
                continue;
            }
            match run.sim.step(None) {
                Ok(Some(record)) => run.metrics.push(&record),
                Ok(None) => ended[k] = true,
                Err(e) => failed[k] = Some(e),
            }
        }
        let mut out = Vec::new();
        for k in (0..self.runs.len()).rev() {
            if let Some(e) = failed[k].take() {
                out.push((self.runs.remove(k).id, Err(e)));
            } else if ended[k] {
                let run = self.runs.remove(k);
                let outcome = run.sim.outcome().clone();
                let (m, steps) = (run.metrics.metrics(), run.metrics.steps());
                let summary = Summary::new(&run.scenario, &outcome, &m, steps, run.started.elapsed().as_secs_f64());
                let capture = run.sim.capture_stats();
                out.push((run.id, Ok(Finished { records: Vec::new(), outcome, summary, capture })));
            }
        }
        out.reverse();
        out
    }

    /// Ends the runs left and gives the renderer back (batching off).
    pub fn into_renderer(self) -> Renderer {
        let Batch { renderer, runs } = self;
        drop(runs);
        let mut r = match std::sync::Arc::try_unwrap(renderer) {
            Ok(m) => m.into_inner().unwrap_or_else(|e| e.into_inner()),
            Err(_) => unreachable!("the runs, the only other holders, were dropped"),
        };
        r.set_batching(false);
        r
    }
}

/// Writes log.csv (from the kept records: all of them with the default options) and
/// summary.json into `dir` (which must exist).
pub fn write_outputs(dir: &Path, finished: &Finished) -> std::io::Result<()> {
    crate::record::write_atomic(&dir.join("log.csv"), crate::record::log::csv(&finished.records).as_bytes())?;
    write_summary(dir, &finished.summary)
}

/// Writes summary.json into `dir`.
pub fn write_summary(dir: &Path, summary: &Summary) -> std::io::Result<()> {
    crate::record::write_json(&dir.join("summary.json"), summary)
}

/// Writes the figures of a run into `dir/plots`.
pub fn write_plots(dir: &Path, scenario: &Scenario, finished: &Finished) -> crate::record::plots::PlotResult {
    // The velocity limit line: a built-in arm's, where every joint has the same.
    let limit = match (scenario.robot.platform, crate::robot::urdf::built_in(&scenario.robot.urdf)) {
        (crate::scenario::Platform::Arm, Some(Ok(loaded))) => {
            let v: Vec<f64> = loaded.chain.limits().iter().map(|l| l.velocity).collect();
            v.iter().all(|x| *x == v[0]).then_some(v[0])
        }
        _ => None,
    };
    crate::record::plots::write(
        &dir.join("plots"),
        &finished.records,
        &finished.outcome,
        (scenario.camera.width, scenario.camera.height),
        limit,
    )
}
