//! The merge job (`stereo-servo merge`): the folders of a sweep's shards as one sweep's folder.

use std::path::{Path, PathBuf};

use super::job::JobError;
use super::staging::{check_against_inputs, Out, StagedDir};
use super::sweep::{self, SweepRun};

/// Merges the folders of a sweep's shards into `out` (default `out/sweep-<name>-merged-NNN`),
/// written whole. `out` may not be, hold or lie in an input; a non-empty `out` is replaced only
/// with `force`, and only if it holds a sweep's results.
pub fn merge(dirs: &[PathBuf], out: Option<&Path>, force: bool) -> Result<SweepRun, JobError> {
    let first = dirs.first().ok_or(JobError::NothingToMerge)?;
    let spec = sweep::exec::load_dir(first)?;
    if let Some(out) = out {
        check_against_inputs(out, dirs)?;
        sweep::refuse_other_results(out, force)?;
    }
    // Written beside the output and put in its place once complete: a merge that fails or is
    // killed leaves an earlier result as it was.
    let stem = format!("sweep-{}-merged", spec.name);
    let staged = StagedDir::begin_out(Out::new(out, &stem), force, dirs)?;
    let outcome = sweep::merge_shards(dirs, staged.path())?;
    Ok(SweepRun { dir: staged.commit()?, outcome })
}
