//! Running a sweep: trials in parallel (one renderer per worker), one file per finished trial
//! (written whole, then renamed), so that a killed sweep resumes where it stopped and shards run
//! on different machines merge into the same result as one run.
//!
//! A sweep's folder holds `sweep.toml` (the sweep file as given), `base-scenario.toml` (its base
//! scenario, resolved), `trials/NNNNNNNN.json` (one per finished trial), and, once every trial is
//! there, `trials.csv`, `cells.csv` and `plots/`.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::Mutex;
use std::time::Instant;

use super::report;
use super::spec::{Shard, Sweep, SweepError};
use super::trial::TrialRecord;
use crate::jobs::simulate::{self as jobs, SimulateOptions};
use crate::record::write_atomic;
use crate::render::{RenderError, Renderer};
use crate::scenario::{Scenario, ScenarioError, SourceKind, TaskKind};
use crate::sim::run::SimError;

/// Progress of a sweep, for a progress bar.
#[derive(Debug, Clone, Copy)]
pub struct Progress {
    pub done: usize,
    pub total: usize,
}

pub struct Options<'a> {
    /// Worker threads, each with its own renderer.
    pub jobs: usize,
    /// Trials each worker steps in lock-step, their frames rendered in one submission (1: one
    /// trial at a time).
    pub batch: usize,
    pub shard: Shard,
    pub progress: Option<&'a (dyn Fn(Progress) + Sync)>,
    /// Asked before each trial: true stops the sweep there (a front end's Ctrl-C); the trials
    /// finished are kept, to resume from.
    pub stop: Option<&'a (dyn Fn() -> bool + Sync)>,
}

impl Default for Options<'_> {
    fn default() -> Self {
        Options { jobs: 1, batch: 1, shard: Shard::default(), progress: None, stop: None }
    }
}

/// Opens a renderer for a worker (called at most once per worker, and only if a trial renders).
pub type RendererFactory<'a> = &'a (dyn Fn() -> Result<Renderer, RenderError> + Sync);

/// What a call of [`execute`] did.
#[derive(Debug, Clone)]
pub struct Outcome {
    /// Trials of this shard.
    pub planned: usize,
    /// Of those, finished before this call (resumed).
    pub already_done: usize,
    /// Run by this call.
    pub ran: usize,
    pub invalid: usize,
    pub wall_s: f64,
    /// Whether the folder now holds every trial of the sweep (then trials.csv, cells.csv and the
    /// plots describe the whole sweep).
    pub complete: bool,
}

fn io_err(path: &Path, what: &str, e: impl std::fmt::Display) -> SweepError {
    SweepError::Io { path: path.to_path_buf(), message: format!("{what}: {e}") }
}

const SWEEP_FILE: &str = "sweep.toml";
const BASE_FILE: &str = "base-scenario.toml";
const TRIALS_DIR: &str = "trials";

fn trial_path(dir: &Path, id: usize) -> PathBuf {
    dir.join(TRIALS_DIR).join(format!("{id:08}.json"))
}

/// Whether `dir` holds (part of) a sweep.
pub fn is_sweep_dir(dir: &Path) -> bool {
    dir.join(SWEEP_FILE).is_file()
}

/// Makes `dir` a folder of this sweep, or checks that it already is one.
fn prepare(sweep: &Sweep, dir: &Path) -> Result<(), SweepError> {
    std::fs::create_dir_all(dir.join(TRIALS_DIR)).map_err(|e| SweepError::Write {
        path: dir.to_path_buf(),
        what: "cannot create the sweep folder",
        source: e,
    })?;
    let (spec, base) = (dir.join(SWEEP_FILE), dir.join(BASE_FILE));
    if spec.exists() {
        let same = |p: &Path, text: &str| std::fs::read_to_string(p).map(|t| t == text).unwrap_or(false);
        if !same(&spec, &sweep.text) || !same(&base, &sweep.base_resolved) {
            return Err(SweepError::OtherSweep { dir: dir.to_path_buf() });
        }
        return Ok(());
    }
    write_atomic(&spec, sweep.text.as_bytes()).map_err(|e| SweepError::Write {
        path: spec.to_path_buf(),
        what: "cannot write",
        source: e,
    })?;
    write_atomic(&base, sweep.base_resolved.as_bytes()).map_err(|e| SweepError::Write {
        path: base.to_path_buf(),
        what: "cannot write",
        source: e,
    })?;
    Ok(())
}

/// The finished trials in a sweep folder, by id (left-over temporary files are removed).
pub fn load_records(dir: &Path) -> Result<BTreeMap<usize, TrialRecord>, SweepError> {
    let trials = dir.join(TRIALS_DIR);
    let mut out = BTreeMap::new();
    let entries = std::fs::read_dir(&trials).map_err(|e| io_err(&trials, "cannot read", e))?;
    for entry in entries {
        let path = entry.map_err(|e| io_err(&trials, "cannot read", e))?.path();
        let name = path.file_name().and_then(|n| n.to_str()).unwrap_or_default().to_string();
        if name.ends_with(".tmp") {
            // A trial interrupted while its file was being written: it is run again.
            let _ = std::fs::remove_file(&path);
            continue;
        }
        let Some(id) = name.strip_suffix(".json").and_then(|n| n.parse::<usize>().ok()) else { continue };
        let text = crate::files::read_text(&path, "a trial record", MAX_RECORD_BYTES)
            .map_err(|e| io_err(&path, "cannot read (delete it to run the trial again)", e))?;
        let record: TrialRecord = serde_json::from_str(&text)
            .map_err(|e| io_err(&path, "is not a trial record (delete it to run the trial again)", e))?;
        if record.trial != id {
            return Err(io_err(&path, "holds another trial", format!("trial {}", record.trial)));
        }
        out.insert(id, record);
    }
    Ok(out)
}

/// How a trial record differs from the trial the sweep plans under its id.
#[derive(Debug, thiserror::Error)]
enum Disagreement {
    #[error("trial {id} is beyond the sweep's {total} trials")]
    Beyond { id: usize, total: usize },
    #[error(
        "cell {}, repeat {}, seed {} where the plan has cell {}, repeat {}, seed {}",
        found.0, found.1, found.2, planned.0, planned.1, planned.2
    )]
    Place { found: (usize, usize, u64), planned: (usize, usize, u64) },
    #[error("its parameter values {found:?} are not the plan's {planned:?}")]
    Values { found: Vec<super::spec::Value>, planned: Vec<super::spec::Value> },
}

/// Whether a trial record is the one the sweep plans under its id.
fn plan_agrees(sweep: &Sweep, id: usize, record: &TrialRecord) -> Result<(), Disagreement> {
    if id >= sweep.total_trials() {
        return Err(Disagreement::Beyond { id, total: sweep.total_trials() });
    }
    let plan = sweep.trial(id);
    let (found, planned) = ((record.cell, record.repeat, record.seed), (plan.cell, plan.repeat, plan.seed));
    if found != planned {
        return Err(Disagreement::Place { found, planned });
    }
    if record.values != plan.values {
        return Err(Disagreement::Values { found: record.values.clone(), planned: plan.values });
    }
    Ok(())
}

/// A trial's record before it runs (status "ok", not yet successful), and its scenario (an
/// error when its values make none).
fn new_record(sweep: &Sweep, id: usize) -> (TrialRecord, Result<Scenario, ScenarioError>) {
    let plan = sweep.trial(id);
    let base = sweep.base_scenario();
    let record = TrialRecord {
        trial: id,
        cell: plan.cell,
        repeat: plan.repeat,
        seed: plan.seed,
        values: plan.values.clone(),
        status: "ok".into(),
        controller: base.controller.kind.as_str().into(),
        predictor: base.controller.predictor.as_str().into(),
        success: false,
        summary: None,
        wall_time_s: 0.0,
    };
    (record, plan.scenario)
}

/// Fills a trial's record from its run. A broken renderer is not an outcome of the trial: the
/// sweep stops, to resume later.
fn finish_record(
    record: &mut TrialRecord,
    sc: &Scenario,
    result: Result<jobs::Finished, SimError>,
) -> Result<(), SweepError> {
    record.controller = sc.controller.kind.as_str().into();
    record.predictor = sc.controller.predictor.as_str().into();
    match result {
        Ok(finished) => {
            let m = finished.summary;
            record.success = match sc.task.kind {
                TaskKind::Grasp => m.result.grasped,
                TaskKind::Track => m.metrics.converged,
                TaskKind::Assemble => m.result.placed,
            };
            record.summary = Some(m);
        }
        Err(SimError::Render(e)) => return Err(SweepError::Render(e)),
        // Stopped as asked: no record, so that a resumed sweep runs the trial again.
        Err(SimError::Stopped) => return Err(SweepError::Stopped),
        Err(e) => record.status = format!("invalid: {e}"),
    }
    Ok(())
}

/// Runs one trial.
fn run_trial(
    sweep: &Sweep,
    id: usize,
    renderer: &mut Option<Renderer>,
    factory: RendererFactory,
    stop: Option<&(dyn Fn() -> bool + Sync)>,
) -> Result<TrialRecord, SweepError> {
    let started = Instant::now();
    let (mut record, scenario) = new_record(sweep, id);
    match &scenario {
        Err(e) => record.status = format!("invalid: {e}"),
        Ok(sc) => {
            if sc.vision.source == SourceKind::Pixels && renderer.is_none() {
                *renderer = Some(factory()?);
            }
            let r = if sc.vision.source == SourceKind::Pixels { renderer.as_mut() } else { None };
            let result = jobs::simulate(sc, r, SimulateOptions { keep_every: 0, stop, ..SimulateOptions::default() });
            finish_record(&mut record, sc, result)?;
        }
    }
    record.wall_time_s = started.elapsed().as_secs_f64();
    Ok(record)
}

/// A worker's trials in lock-step, `size` at a time on its one renderer ([`jobs::Batch`]):
/// takes trial ids from `next` until it returns None, and hands each finished record to
/// `done`. Trials that render nothing, or whose values make no scenario, run at once.
fn run_batched(
    sweep: &Sweep,
    size: usize,
    factory: RendererFactory,
    next: &mut dyn FnMut() -> Option<usize>,
    done: &mut dyn FnMut(TrialRecord) -> Result<(), SweepError>,
) -> Result<(), SweepError> {
    let mut batch: Option<jobs::Batch> = None;
    let mut waiting: BTreeMap<usize, (TrialRecord, Scenario, Instant)> = BTreeMap::new();
    let mut exhausted = false;
    loop {
        while !exhausted && waiting.len() < size {
            let Some(id) = next() else {
                exhausted = true;
                break;
            };
            let started = Instant::now();
            let (mut record, scenario) = new_record(sweep, id);
            match scenario {
                Ok(sc) if sc.vision.source == SourceKind::Pixels => {
                    if batch.is_none() {
                        batch = Some(jobs::Batch::new(factory()?));
                    }
                    #[expect(clippy::expect_used, reason = "the batch is made just above when there was none")]
                    let b = batch.as_mut().expect("made above");
                    match b.add(id, &sc) {
                        Ok(()) => {
                            waiting.insert(id, (record, sc, started));
                        }
                        Err(e) => {
                            finish_record(&mut record, &sc, Err(e))?;
                            record.wall_time_s = started.elapsed().as_secs_f64();
                            done(record)?;
                        }
                    }
                }
                Ok(sc) => {
                    let result =
                        jobs::simulate(&sc, None, SimulateOptions { keep_every: 0, ..SimulateOptions::default() });
                    finish_record(&mut record, &sc, result)?;
                    record.wall_time_s = started.elapsed().as_secs_f64();
                    done(record)?;
                }
                Err(e) => {
                    record.status = format!("invalid: {e}");
                    done(record)?;
                }
            }
        }
        let Some(b) = batch.as_mut().filter(|b| !b.is_empty()) else {
            if exhausted {
                return Ok(());
            }
            continue;
        };
        for (id, result) in b.step() {
            #[expect(clippy::expect_used, reason = "every trial of the batch was put in `waiting` when it was added")]
            let (mut record, sc, started) = waiting.remove(&id).expect("a trial of the batch");
            finish_record(&mut record, &sc, result)?;
            record.wall_time_s = started.elapsed().as_secs_f64();
            done(record)?;
        }
    }
}

/// Runs the trials of `options.shard` that `dir` does not hold yet, then writes the results.
pub fn execute(sweep: &Sweep, dir: &Path, options: &Options, factory: RendererFactory) -> Result<Outcome, SweepError> {
    let started = Instant::now();
    // One writer at a time: a second sweep into the same folder is refused while this one runs.
    let _lock = crate::jobs::staging::FolderLock::take(dir)?;
    prepare(sweep, dir)?;
    let done = load_records(dir)?;
    let planned: Vec<usize> = sweep.shard(options.shard).collect();
    let todo: Vec<usize> = planned.iter().copied().filter(|id| !done.contains_key(id)).collect();
    let already_done = planned.len() - todo.len();
    let next = AtomicUsize::new(0);
    let finished = AtomicUsize::new(already_done);
    let invalid = AtomicUsize::new(0);
    let stop = AtomicBool::new(false);
    let first_error: Mutex<Option<SweepError>> = Mutex::new(None);
    if let Some(p) = options.progress {
        p(Progress { done: already_done, total: planned.len() });
    }
    let workers = options.jobs.clamp(1, todo.len().max(1));
    std::thread::scope(|scope| {
        for _ in 0..workers {
            scope.spawn(|| {
                let mut next_id = || {
                    if options.stop.is_some_and(|asked| asked()) && !stop.swap(true, Ordering::Relaxed) {
                        first_error.lock().unwrap_or_else(|p| p.into_inner()).get_or_insert(SweepError::Stopped);
                    }
                    if stop.load(Ordering::Relaxed) {
                        return None;
                    }
                    todo.get(next.fetch_add(1, Ordering::Relaxed)).copied()
                };
                let mut done = |record: TrialRecord| -> Result<(), SweepError> {
                    if record.status != "ok" {
                        invalid.fetch_add(1, Ordering::Relaxed);
                    }
                    let path = trial_path(dir, record.trial);
                    crate::record::write_json(&path, &record).map_err(|e| SweepError::Write {
                        path: path.to_path_buf(),
                        what: "cannot write",
                        source: e,
                    })?;
                    let n = finished.fetch_add(1, Ordering::Relaxed) + 1;
                    if let Some(p) = options.progress {
                        p(Progress { done: n, total: planned.len() });
                    }
                    Ok(())
                };
                let result = if options.batch > 1 {
                    run_batched(sweep, options.batch, factory, &mut next_id, &mut done)
                } else {
                    let mut renderer = None;
                    let mut go = || -> Result<(), SweepError> {
                        while let Some(id) = next_id() {
                            done(run_trial(sweep, id, &mut renderer, factory, options.stop)?)?;
                        }
                        Ok(())
                    };
                    go()
                };
                if let Err(e) = result {
                    stop.store(true, Ordering::Relaxed);
                    first_error.lock().unwrap_or_else(|poisoned| poisoned.into_inner()).get_or_insert(e);
                }
            });
        }
    });
    if let Some(e) = first_error.into_inner().unwrap_or_else(|poisoned| poisoned.into_inner()) {
        return Err(e);
    }
    let records = load_records(dir)?;
    let complete = records.len() == sweep.total_trials();
    report::write(sweep, dir, &records, complete)?;
    Ok(Outcome {
        planned: planned.len(),
        already_done,
        ran: todo.len(),
        invalid: invalid.into_inner(),
        wall_s: started.elapsed().as_secs_f64(),
        complete,
    })
}

/// A trial record is some kilobytes; past this, it is not one.
const MAX_RECORD_BYTES: u64 = 1 << 20;

/// Reads a sweep back from its folder (the stored sweep file, on its stored base scenario).
pub fn load_dir(dir: &Path) -> Result<Sweep, SweepError> {
    let read = |name: &str| {
        let p = dir.join(name);
        crate::files::read_text(&p, "a sweep's stored file", 1 << 20).map_err(|e| {
            io_err(
                &p,
                "cannot read (is this a sweep's output folder? it holds sweep.toml, base-scenario.toml, trials/)",
                e,
            )
        })
    };
    let (text, base) = (read(SWEEP_FILE)?, read(BASE_FILE)?);
    let mut sweep = Sweep::parse_on_base(&text, &dir.join(SWEEP_FILE).display().to_string(), &base)?;
    // The identity of the sweep is what its folder says, as written by the run that started it.
    sweep.base_resolved = base;
    Ok(sweep)
}

/// Merges the folders of a sweep's shards into `out`: the same trials.csv, cells.csv and plots as
/// one unsharded run. Every trial must be in one of the folders (the same trial in two must have
/// the same result).
pub fn merge_shards(dirs: &[PathBuf], out: &Path) -> Result<Outcome, SweepError> {
    let started = Instant::now();
    let first = dirs.first().ok_or_else(|| io_err(out, "nothing to merge", "name the shards' folders"))?;
    let _lock = crate::jobs::staging::FolderLock::take(out)?;
    let sweep = load_dir(first)?;
    let mut all: BTreeMap<usize, (TrialRecord, &Path)> = BTreeMap::new();
    for dir in dirs {
        let other = load_dir(dir)?;
        if other.text != sweep.text || other.base_resolved != sweep.base_resolved {
            return Err(io_err(
                dir,
                "holds another sweep",
                format!("its sweep.toml or base-scenario.toml differs from {}'s", first.display()),
            ));
        }
        for (id, record) in load_records(dir)? {
            // A record the sweep does not define (an id out of range, or a cell, repeat, seed or
            // values other than the plan's) is refused, never merged.
            if let Err(why) = plan_agrees(&sweep, id, &record) {
                return Err(io_err(&trial_path(dir, id), "is not a trial of this sweep", why));
            }
            if let Some((seen, where_)) = all.get(&id) {
                if !seen.same_result(&record) {
                    return Err(io_err(
                        dir,
                        "disagrees with another shard",
                        format!(
                            "trial {id} has another result in {} (different builds or renderers?)",
                            where_.display()
                        ),
                    ));
                }
                continue;
            }
            all.insert(id, (record, dir.as_path()));
        }
    }
    let missing: Vec<usize> = (0..sweep.total_trials()).filter(|id| !all.contains_key(id)).collect();
    if !missing.is_empty() {
        let first: Vec<String> = missing.iter().take(8).map(|i| i.to_string()).collect();
        // About the shards, in the folders' names the user gave (not the hidden folder the
        // merge writes into).
        let folders: Vec<String> = dirs.iter().map(|d| d.display().to_string()).collect();
        return Err(SweepError::Incomplete {
            message: format!(
                "cannot merge {} yet: {} of {} trials are in none of them (trials {}{}): finish the shards that \
                 hold them (running a shard again into its own folder resumes it)",
                folders.join(", "),
                missing.len(),
                sweep.total_trials(),
                first.join(", "),
                if missing.len() > 8 { ", …" } else { "" }
            ),
        });
    }
    prepare(&sweep, out)?;
    let records: BTreeMap<usize, TrialRecord> = all.into_iter().map(|(id, (r, _))| (id, r)).collect();
    for (id, record) in &records {
        let path = trial_path(out, *id);
        crate::record::write_json(&path, record).map_err(|e| SweepError::Write {
            path: path.to_path_buf(),
            what: "cannot write",
            source: e,
        })?;
    }
    report::write(&sweep, out, &records, true)?;
    let invalid = records.values().filter(|r| r.status != "ok").count();
    Ok(Outcome {
        planned: records.len(),
        already_done: records.len(),
        ran: 0,
        invalid,
        wall_s: started.elapsed().as_secs_f64(),
        complete: true,
    })
}
