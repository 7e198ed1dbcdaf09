//! The jobs the command line runs, as library calls that write the same folders: a run
//! (`log.csv`, `summary.json`, `plots/`, `frames/`), a comparison of the controllers, and a sweep.
//! The command line and the Python package both call these, so that what one writes the other
//! writes too. Folders are written whole ([`StagedDir`]): never over what a user has unless
//! `force`, never two writers at once.

use std::io::Write;
use std::path::{Path, PathBuf};

use super::driver::{self, RunOptions};
use super::output::Summary;
use super::run::SimError;
use super::scenario::Scenario;
use super::staging::{StagedDir, StagingError};
use super::sweep::{self, Sweep, SweepError};
use crate::render::Renderer;
use crate::servo::{ControllerKind, PredictorKind};

/// Why a job stopped.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum JobError {
    #[error(transparent)]
    Folder(#[from] StagingError),
    #[error(transparent)]
    Sim(#[from] SimError),
    #[error(transparent)]
    Sweep(#[from] SweepError),
    #[error("{what} {path}: {message}")]
    Io { what: &'static str, path: PathBuf, message: String },
    #[error("cannot draw the plots: {0}")]
    Plots(String),
    #[error("{0}")]
    Invalid(String),
}

fn io(what: &'static str, path: &Path) -> impl FnOnce(std::io::Error) -> JobError {
    let path = path.to_path_buf();
    move |e| JobError::Io { what, path, message: crate::io_message(&e) }
}

/// Called after each step of a run with (label, step, total steps).
pub type ProgressHook<'a> = &'a mut dyn FnMut(&str, usize, usize);

/// What a job tells its caller as it goes (all optional).
#[derive(Default)]
pub struct Hooks<'a> {
    /// (label, step, total steps) after each step of a run.
    pub progress: Option<ProgressHook<'a>>,
    /// A warning a user should see before the job starts (e.g. the size of a frames run, a
    /// mesh left out).
    pub warn: Option<&'a mut dyn FnMut(&str)>,
}

/// The first unused `out/<stem>-NNN`.
pub fn numbered_dir(stem: &str) -> Result<PathBuf, JobError> {
    // Scenario and sweep names are checked where they are read; whatever a caller builds, the
    // folder stays one component under out/.
    let stem: String =
        stem.chars().map(|c| if c.is_ascii_alphanumeric() || matches!(c, '-' | '_' | '.') { c } else { '_' }).collect();
    let stem = stem.trim_start_matches('.');
    (1..10_000)
        .map(|k| Path::new("out").join(format!("{stem}-{k:03}")))
        .find(|p| !p.exists())
        .ok_or_else(|| JobError::Invalid("no free output folder name under out/: pass one (--out)".into()))
}

/// What a run writes beyond log.csv, summary.json and plots/.
#[derive(Debug, Clone, Copy, Default)]
pub struct Outputs {
    /// The frames of every step, as a dataset (frames/, depth images, camera_info/, frames.csv,
    /// corners.csv, detections.csv, dataset.json).
    pub frames: bool,
    /// Hold the rig where it starts, without control (`stereo-servo render`): the frames follow
    /// the scenario's scripted motions.
    pub hold: bool,
    /// The run as an animation (`run.gif`) and a still (`montage.png`).
    pub video: bool,
    /// Every frame rendered whole (no areas of interest).
    pub full_frames: bool,
}

/// A frames run that would write more than this (before compression) says so before it starts.
pub const FRAMES_WARNING_BYTES: f64 = 4e9;

/// Runs `scenario` into `out` (default `out/<scenario>-NNN`): `log.csv`, `summary.json`,
/// `plots/`, and what `outputs` asks for (a hold run always writes its frames). Returns the
/// folder, the summary and how the frames were captured.
pub fn run_into(
    scenario: &Scenario,
    renderer: Option<&mut Renderer>,
    out: Option<&Path>,
    force: bool,
    outputs: Outputs,
    hooks: Hooks,
) -> Result<(PathBuf, Summary, super::capture::CaptureStats), JobError> {
    let frames = outputs.frames || outputs.hold;
    let Hooks { mut progress, mut warn } = hooks;
    let target = match out {
        Some(d) => d.to_path_buf(),
        None => numbered_dir(&scenario.name)?,
    };
    let staged = StagedDir::begin(&target, force)?;
    let dir = staged.path().to_path_buf();
    let frames_dir = if frames {
        // Before the run: what frames will write, at most (the PNGs compress, typically 3 to 5
        // times): two gray eye images and one RGBA overview per step.
        let steps = (scenario.duration_s / scenario.dt).round();
        let per_step = 2.0 * (scenario.camera.width as f64 * scenario.camera.height as f64) + 640.0 * 480.0 * 4.0;
        let bytes = steps * per_step;
        if let (true, Some(w)) = (bytes > FRAMES_WARNING_BYTES, warn.as_mut()) {
            w(&format!(
                "--frames will write {steps:.0} steps of three images, up to {:.1} GB before compression, into {}; \
                 stop with Ctrl-C if that is not what you want (the earlier results, if any, stay as they are)",
                bytes / 1e9,
                staged.target().display()
            ));
        }
        let d = dir.join("frames");
        std::fs::create_dir_all(&d).map_err(io("cannot create", &d))?;
        Some(d)
    } else {
        None
    };
    let total = (scenario.duration_s / scenario.dt).round() as usize;
    let label = scenario.name.clone();
    let mut tick = |k: usize, n: usize| {
        if let Some(p) = progress.as_mut() {
            p(&label, k, n)
        }
    };
    // log.csv streams to a temporary file, renamed when the run is complete: an interrupted run
    // leaves no half-written log, and a long run does not hold its log in memory.
    let log_tmp = dir.join("log.csv.tmp");
    let file = std::fs::File::create(&log_tmp).map_err(io("cannot create", &log_tmp))?;
    let mut log = std::io::BufWriter::new(file);
    // Plots need no more than ~20 000 points.
    let keep_every = (total / 20_000).max(1);
    let options = RunOptions {
        frames: frames_dir,
        progress: Some(&mut tick),
        log: Some(&mut log),
        keep_every,
        hold: outputs.hold,
        video: outputs.video.then(|| dir.clone()),
        full_frames: outputs.full_frames,
        warn: warn.as_mut().map(|w| &mut **w as &mut dyn FnMut(&str)),
    };
    let finished = driver::run(scenario, renderer, options)?;
    let file = log.into_inner().map_err(|e| e.into_error()).and_then(|mut f| f.flush().and(f.sync_all()));
    file.map_err(io("cannot write", &log_tmp))?;
    std::fs::rename(&log_tmp, dir.join("log.csv")).map_err(io("cannot write log.csv into", &dir))?;
    driver::write_summary(&dir, &finished.summary).map_err(io("cannot write summary.json into", &dir))?;
    driver::write_plots(&dir, scenario, &finished).map_err(JobError::Plots)?;
    let folder = staged.commit()?;
    Ok((folder, finished.summary, finished.capture))
}

/// The configurations of the comparison: the paper's four (Table 1), the switched law and the
/// paper's strict three-stage law with the paper's predictor, and the stereo and switched laws
/// with the world-track predictor.
pub const CONFIGURATIONS: [(ControllerKind, PredictorKind); 8] = [
    (ControllerKind::Mono, PredictorKind::None),
    (ControllerKind::Stereo, PredictorKind::None),
    (ControllerKind::Mono, PredictorKind::Rls),
    (ControllerKind::Stereo, PredictorKind::Rls),
    (ControllerKind::Switched, PredictorKind::Rls),
    (ControllerKind::SwitchedStrict, PredictorKind::Rls),
    (ControllerKind::Stereo, PredictorKind::World),
    (ControllerKind::Switched, PredictorKind::World),
];

/// Runs `base` with each of [`CONFIGURATIONS`] into `out` (default `out/<scenario>-NNN`): one
/// folder per configuration (`<controller>-<predictor>/`), and `compare.csv` and `compare.json`.
/// Returns the folder and the summaries in the order of [`CONFIGURATIONS`].
pub fn compare_into(
    base: &Scenario,
    mut renderer: Option<&mut Renderer>,
    out: Option<&Path>,
    force: bool,
    hooks: Hooks,
) -> Result<(PathBuf, Vec<Summary>), JobError> {
    let Hooks { mut progress, .. } = hooks;
    let target = match out {
        Some(d) => d.to_path_buf(),
        None => numbered_dir(&base.name)?,
    };
    let staged = StagedDir::begin(&target, force)?;
    let dir = staged.path().to_path_buf();
    let mut rows = Vec::new();
    for (kind, predictor) in CONFIGURATIONS {
        let mut scenario = base.clone();
        scenario.controller.kind = kind;
        scenario.controller.predictor = predictor;
        let label = format!("{} + {}", kind.as_str(), predictor.as_str());
        let mut tick = |k: usize, n: usize| {
            if let Some(p) = progress.as_mut() {
                p(&label, k, n)
            }
        };
        let finished = driver::run(
            &scenario,
            renderer.as_deref_mut(),
            RunOptions { progress: Some(&mut tick), ..RunOptions::default() },
        )?;
        let sub = dir.join(format!("{}-{}", kind.as_str(), predictor.as_str()));
        std::fs::create_dir_all(&sub).map_err(io("cannot create", &sub))?;
        driver::write_outputs(&sub, &finished).map_err(io("cannot write results into", &sub))?;
        driver::write_plots(&sub, &scenario, &finished).map_err(JobError::Plots)?;
        rows.push(finished.summary);
    }
    super::compare::write(&dir, &rows).map_err(io("cannot write the comparison into", &dir))?;
    let folder = staged.commit()?;
    Ok((folder, rows))
}

/// Whether a folder does not exist or holds nothing.
pub fn is_empty_dir(dir: &Path) -> Result<bool, JobError> {
    if !dir.exists() {
        return Ok(true);
    }
    Ok(std::fs::read_dir(dir).map_err(io("cannot read", dir))?.next().is_none())
}

/// Whether two paths are the same place or one lies inside the other, once links, `.` and `..`
/// are resolved (a path that does not exist yet resolves through its nearest existing parent).
pub fn overlaps(a: &Path, b: &Path) -> bool {
    fn real(p: &Path) -> PathBuf {
        let absolute =
            if p.is_absolute() { p.to_path_buf() } else { std::env::current_dir().unwrap_or_default().join(p) };
        let mut rest = Vec::new();
        let mut cur = absolute.as_path();
        loop {
            if let Ok(r) = cur.canonicalize() {
                return rest.iter().rev().fold(r, |acc: PathBuf, c: &std::ffi::OsString| acc.join(c));
            }
            match (cur.parent(), cur.file_name()) {
                (Some(parent), Some(name)) => {
                    rest.push(name.to_os_string());
                    cur = parent;
                }
                _ => return absolute,
            }
        }
    }
    let (a, b) = (real(a), real(b));
    a.starts_with(&b) || b.starts_with(&a)
}

/// What [`sweep_into`] did.
#[derive(Debug, Clone)]
pub struct SweepRun {
    /// The sweep's folder.
    pub dir: PathBuf,
    pub outcome: sweep::Outcome,
}

/// Runs the trials of `spec` (its `shard`) that the folder `out` (default
/// `out/sweep-<name>-NNN`) does not hold yet. A folder of the same sweep resumes; with `force`
/// the sweep starts over in a hidden folder beside it and replaces it whole once finished. A
/// folder of anything else is refused, and so is a sweep file (`spec_path`) inside the folder.
pub fn sweep_into(
    spec: &Sweep,
    spec_path: Option<&Path>,
    out: Option<&Path>,
    options: &sweep::Options,
    force: bool,
    factory: sweep::exec::RendererFactory,
) -> Result<SweepRun, JobError> {
    if options.jobs == 0 {
        return Err(JobError::Invalid("--jobs 0: give at least one worker".into()));
    }
    let dir = match out {
        Some(d) => d.to_path_buf(),
        None => numbered_dir(&format!("sweep-{}", spec.name))?,
    };
    if !is_empty_dir(&dir)? && !sweep::exec::is_sweep_dir(&dir) {
        // --force replaces a sweep's results, never a folder of something else.
        return Err(JobError::Invalid(format!(
            "output folder {} exists and holds something other than a sweep's results: choose another --out \
             (--force replaces only a sweep folder)",
            dir.display()
        )));
    }
    if let (true, Some(p)) = (force, spec_path) {
        if p.is_file() && overlaps(p, &dir) {
            return Err(JobError::Invalid(format!(
                "the sweep file {} lies inside the output folder {}: choose another --out",
                p.display(),
                dir.display()
            )));
        }
    }
    // --force starts a sweep folder over: the new sweep runs in a hidden folder beside it and
    // replaces the earlier results as a whole once it has finished (a forced run that stops or is
    // killed leaves them as they were). Without it, a folder of the same sweep resumes.
    let staged = if force && !is_empty_dir(&dir)? { Some(StagedDir::begin(&dir, true)?) } else { None };
    let work = staged.as_ref().map_or(dir.clone(), |s| s.path().to_path_buf());
    let outcome = sweep::run(spec, &work, options, factory).map_err(|e| {
        JobError::Invalid(match &staged {
            Some(_) => {
                format!("{e}\nthe sweep stopped; the earlier results in {} are kept as they were", dir.display())
            }
            None => format!(
                "{e}\nthe sweep stopped; finished trials are kept: rerun with --out {} to resume",
                dir.display()
            ),
        })
    })?;
    let dir = match staged {
        Some(s) => s.commit()?,
        None => dir,
    };
    Ok(SweepRun { dir, outcome })
}

/// Merges the folders of a sweep's shards into `out` (default `out/sweep-<name>-merged-NNN`),
/// written whole. `out` may not be, hold or lie in an input; a non-empty `out` is replaced only
/// with `force`, and only if it holds a sweep's results.
pub fn merge_into(dirs: &[PathBuf], out: Option<&Path>, force: bool) -> Result<SweepRun, JobError> {
    let first = dirs.first().ok_or_else(|| JobError::Invalid("nothing to merge: name the shards' folders".into()))?;
    let spec = sweep::exec::load_dir(first)?;
    let out = match out {
        Some(d) => d.to_path_buf(),
        None => numbered_dir(&format!("sweep-{}-merged", spec.name))?,
    };
    // However the paths are spelled (./, .., links): the output is none of the inputs, holds none
    // and lies in none.
    if let Some(d) = dirs.iter().find(|d| overlaps(d, &out)) {
        return Err(JobError::Invalid(format!(
            "--out {} and the folder to merge {} are the same or one holds the other: choose a new folder",
            out.display(),
            d.display()
        )));
    }
    if !is_empty_dir(&out)? {
        if !force {
            return Err(StagingError::NotEmpty(out).into());
        }
        if !sweep::exec::is_sweep_dir(&out) {
            return Err(JobError::Invalid(format!(
                "output folder {} holds something other than a sweep's results: choose another --out \
                 (--force replaces only a sweep folder)",
                out.display()
            )));
        }
    }
    // Written beside the output and put in its place once complete: a merge that fails or is
    // killed leaves an earlier result as it was.
    let staged = StagedDir::begin(&out, force)?;
    let outcome = sweep::merge(dirs, staged.path())?;
    Ok(SweepRun { dir: staged.commit()?, outcome })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn overlapping_paths_are_found_however_spelled() {
        let root = std::env::temp_dir().join(format!("stereo-servo-overlaps-{}", std::process::id()));
        std::fs::create_dir_all(root.join("a/b")).unwrap();
        assert!(overlaps(&root.join("a"), &root.join("a/b/c")));
        assert!(overlaps(&root.join("a/./b"), &root.join("a/b/../b")));
        assert!(!overlaps(&root.join("a/b"), &root.join("a/bb")));
        std::fs::remove_dir_all(&root).unwrap();
    }
}
