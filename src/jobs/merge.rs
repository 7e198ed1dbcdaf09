//! The merge job (`stereo-servo merge`): the folders of a sweep's shards as one sweep's folder.

use std::path::{Path, PathBuf};

use super::job::{is_empty_dir, numbered_dir, JobError};
use super::staging::overlaps;
use super::staging::{StagedDir, StagingError};
use super::sweep::{self, SweepRun};

/// Merges the folders of a sweep's shards into `out` (default `out/sweep-<name>-merged-NNN`),
/// written whole. `out` may not be, hold or lie in an input; a non-empty `out` is replaced only
/// with `force`, and only if it holds a sweep's results.
pub fn merge(dirs: &[PathBuf], out: Option<&Path>, force: bool) -> Result<SweepRun, JobError> {
    let first = dirs.first().ok_or(JobError::NothingToMerge)?;
    let spec = sweep::exec::load_dir(first)?;
    let out = match out {
        Some(d) => d.to_path_buf(),
        None => numbered_dir(&format!("sweep-{}-merged", spec.name))?,
    };
    // However the paths are spelled (./, .., links): the output is none of the inputs, holds none
    // and lies in none.
    if let Some(d) = dirs.iter().find(|d| overlaps(d, &out)) {
        return Err(StagingError::HoldsInput { dir: out, input: d.clone() }.into());
    }
    if !is_empty_dir(&out)? {
        if !force {
            return Err(StagingError::NotEmpty(out).into());
        }
        if !sweep::exec::is_sweep_dir(&out) {
            return Err(JobError::NotSweepResults(out));
        }
    }
    // Written beside the output and put in its place once complete: a merge that fails or is
    // killed leaves an earlier result as it was.
    let staged = StagedDir::begin(&out, force, dirs)?;
    let outcome = sweep::merge_shards(dirs, staged.path())?;
    Ok(SweepRun { dir: staged.commit()?, outcome })
}
