//! What every job shares: its error, the hooks it reports through, what a run writes, and the
//! folders it writes into.

use std::path::{Path, PathBuf};

pub use super::staging::numbered_dir;
use super::staging::StagingError;
use super::sweep::spec::SweepError;
use crate::sim::SimError;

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
    Plots(crate::record::plots::PlotError),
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
    pub warn: Option<&'a mut dyn FnMut(&Warning)>,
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

/// What a job tells its user before it starts, and goes on.
#[derive(Debug, Clone, PartialEq)]
#[non_exhaustive]
pub enum Warning {
    /// What reading the robot description let pass (a mesh left out, a texture not drawn).
    Robot(crate::robot::Warning),
    /// A run whose frames will take more than [`super::FRAMES_WARNING_BYTES`] before
    /// compression: `steps` steps of three images, up to `bytes`, into `folder`.
    LargeFrames { steps: usize, bytes: f64, folder: PathBuf },
}

impl std::fmt::Display for Warning {
    fn fmt(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
        match self {
            Warning::Robot(w) => w.fmt(f),
            Warning::LargeFrames { steps, bytes, folder } => write!(
                f,
                "the frames will take {steps} steps of three images, up to {:.1} GB before compression, in {}; \
                 stop with Ctrl-C if that is not what you want (the earlier results, if any, stay as they are)",
                bytes / 1e9,
                folder.display()
            ),
        }
    }
}
