//! Robustness studies: many trials of one scenario over grids and random draws of its
//! parameters, in parallel on one machine and sharded over many (see `spec` for how trials and
//! seeds are numbered, `exec` for the folder a sweep writes and how it resumes).

pub mod exec;
pub mod report;
pub mod spec;
mod trial;

pub use exec::{execute, merge_shards, Options, Outcome, Progress, RendererFactory};
pub use spec::{BadShard, Shard, Sweep, SweepError, Value};
pub use trial::TrialRecord;

use std::path::{Path, PathBuf};

use super::job::{is_empty_dir, numbered_dir, JobError, Kept};
use super::staging::{check_against_inputs, StagedDir, StagingError};

/// Refuses to write over `out` unless it is empty, or `force` is on and it holds a sweep's
/// results.
pub(crate) fn refuse_other_results(out: &Path, force: bool) -> Result<(), JobError> {
    if !is_empty_dir(out)? {
        if !force {
            return Err(StagingError::NotEmpty(out.to_path_buf()).into());
        }
        if !exec::is_sweep_dir(out) {
            return Err(JobError::NotSweepResults(out.to_path_buf()));
        }
    }
    Ok(())
}

/// What [`sweep()`] and [`merge`](super::merge) did.
#[derive(Debug, Clone)]
pub struct SweepRun {
    /// The sweep's folder.
    pub dir: PathBuf,
    pub outcome: Outcome,
}

/// Runs the trials of `spec` (its `shard`) that the folder `out` (default
/// `out/sweep-<name>-NNN`) does not hold yet. A folder of the same sweep resumes; with `force`
/// the sweep starts over in a hidden folder beside it and replaces it whole once finished. A
/// folder of anything else is refused, and so is a sweep file (`spec_path`) inside the folder.
pub fn sweep(
    spec: &Sweep,
    spec_path: Option<&Path>,
    out: Option<&Path>,
    options: &Options,
    force: bool,
    factory: RendererFactory,
) -> Result<SweepRun, JobError> {
    if options.jobs == 0 {
        return Err(JobError::NoWorkers);
    }
    // Every file the sweep reads: the sweep file, the base scenario's, and what its cells name
    // (robot descriptions, calibrations, images).
    let inputs: Vec<PathBuf> = spec_path
        .filter(|p| p.is_file())
        .map(Path::to_path_buf)
        .into_iter()
        .chain(spec.inputs().iter().cloned())
        .collect();
    let dir = match out {
        Some(d) => {
            check_against_inputs(d, &inputs)?;
            if !is_empty_dir(d)? && !exec::is_sweep_dir(d) {
                // --force replaces a sweep's results, never a folder of something else.
                return Err(JobError::NotSweepResults(d.to_path_buf()));
            }
            d.to_path_buf()
        }
        // Taken at once (created empty): two sweeps started together never share a number.
        None => numbered_dir(&format!("sweep-{}", spec.name))?,
    };
    // --force starts a sweep folder over: the new sweep runs in a hidden folder beside it and
    // replaces the earlier results as a whole once it has finished (a forced run that stops or is
    // killed leaves them as they were). Without it, a folder of the same sweep resumes.
    let staged = if force && !is_empty_dir(&dir)? { Some(StagedDir::begin(&dir, true, &inputs)?) } else { None };
    let work = staged.as_ref().map_or(dir.clone(), |s| s.path().to_path_buf());
    let outcome = exec::execute(spec, &work, options, factory).map_err(|source| match source {
        // Refused before any trial: nothing to keep or resume.
        SweepError::OtherSweep { .. } | SweepError::Folder(_) => JobError::Sweep(source),
        source => JobError::SweepStopped {
            source: Box::new(source),
            dir: dir.clone(),
            kept: if staged.is_some() { Kept::Earlier } else { Kept::Finished },
        },
    })?;
    let dir = match staged {
        Some(s) => s.commit()?,
        None => dir,
    };
    Ok(SweepRun { dir, outcome })
}
