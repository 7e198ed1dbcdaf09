//! The jobs the command line runs, one file a command, as library calls that write the same
//! folders: [`run`] and [`render`] (`log.csv`, `summary.json`, `plots/`, `frames/`),
//! [`compare`] (the controllers side by side), [`sweep`] and [`merge`] (robustness studies),
//! and [`eval`] (a detector scored against a dataset). Each is built on [`simulate`], one
//! scenario run to its end in memory. The command line and the Python package both call these,
//! so that what one writes the other writes too. Folders are written whole
//! ([`staging::StagedDir`]): never over what a user has unless `force`, never two writers at once.

use std::path::{Path, PathBuf};

pub mod compare;
pub mod eval;
mod merge;
mod run;
mod simulate;
pub mod staging;
pub mod sweep;

pub use compare::{compare, CONFIGURATIONS};
pub use merge::merge;
pub use run::{render, run, FRAMES_WARNING_BYTES};
pub use simulate::{simulate, write_outputs, write_plots, write_summary, Batch, Finished, SimulateOptions};
pub use sweep::{sweep, SweepRun};

use crate::sim::SimError;
pub use staging::overlaps;
use staging::StagingError;
use sweep::SweepError;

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
    #[error(transparent)]
    Eval(#[from] eval::EvalError),
    #[error("{what} {path}: {message}")]
    Io { what: &'static str, path: PathBuf, message: String },
    #[error("cannot draw the plots: {0}")]
    Plots(String),
    #[error("{0}")]
    Invalid(String),
}

pub(crate) fn io(what: &'static str, path: &Path) -> impl FnOnce(std::io::Error) -> JobError {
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

/// Whether a folder does not exist or holds nothing.
pub fn is_empty_dir(dir: &Path) -> Result<bool, JobError> {
    if !dir.exists() {
        return Ok(true);
    }
    Ok(std::fs::read_dir(dir).map_err(io("cannot read", dir))?.next().is_none())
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
