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
    #[error("{what} {path}: {}", crate::io_message(source))]
    Io { what: &'static str, path: PathBuf, source: std::io::Error },
    #[error("cannot draw the plots: {0}")]
    Plots(crate::record::plots::PlotError),
    #[error("no workers: a sweep needs at least one")]
    NoWorkers,
    #[error("nothing to merge: name the shards' folders")]
    NothingToMerge,
    /// A sweep or merge is to replace a folder that holds something else.
    #[error(
        "output folder {} exists and holds something other than a sweep's results: choose another output \
         folder (forcing replaces only a sweep's folder)",
        .0.display()
    )]
    NotSweepResults(PathBuf),
    /// A sweep stopped on an error; what it leaves in `dir`.
    #[error("{source}\nthe sweep stopped; {}", match kept {
        Kept::Earlier => format!("the earlier results in {} are kept as they were", dir.display()),
        Kept::Finished => format!("finished trials are kept: run it again into {} to resume", dir.display()),
    })]
    SweepStopped { source: Box<SweepError>, dir: PathBuf, kept: Kept },
}

/// What a stopped sweep leaves in its folder.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Kept {
    /// A forced sweep: the results the folder held before, untouched.
    Earlier,
    /// The trials finished so far, to resume from.
    Finished,
}

/// What a user can do about an error, for a front end to say in its own terms (the CLI names
/// its flags, Python its keyword arguments). See [`remedy`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[non_exhaustive]
pub enum Remedy {
    /// Name another output folder, or let the job replace this one's results.
    OtherFolderOrReplace,
    /// Name another output folder: replacing is allowed only for a sweep's results.
    OtherFolderSweepOnly,
    /// Name an output folder.
    NameFolder,
    /// Write to another disk.
    OtherDisk,
    /// An override is written KEY=VALUE.
    OverrideSyntax,
    /// The bad value comes from an override.
    FromOverride,
    /// A sweep needs one worker or more.
    Workers,
}

/// The remedy of `error`, or of the first error in its chain of sources that has one.
pub fn remedy(error: &(dyn std::error::Error + 'static)) -> Option<Remedy> {
    use std::io::ErrorKind::{FileTooLarge, QuotaExceeded, StorageFull};
    let mut next = Some(error);
    while let Some(e) = next {
        let found = if let Some(e) = e.downcast_ref::<StagingError>() {
            Some(match e {
                StagingError::NotEmpty(_) => Remedy::OtherFolderOrReplace,
                StagingError::Io { error, .. }
                    if matches!(error.kind(), StorageFull | QuotaExceeded | FileTooLarge) =>
                {
                    Remedy::OtherDisk
                }
                _ => Remedy::NameFolder,
            })
        } else if let Some(e) = e.downcast_ref::<JobError>() {
            match e {
                JobError::NoWorkers => Some(Remedy::Workers),
                JobError::NotSweepResults(_) => Some(Remedy::OtherFolderSweepOnly),
                // A transparent wrapper's source() is its inner error's source: step in here.
                JobError::Folder(inner) => remedy(inner),
                JobError::Sweep(inner) => remedy(inner),
                _ => None,
            }
        } else if let Some(SweepError::Folder(inner)) = e.downcast_ref::<SweepError>() {
            remedy(inner)
        } else if let Some(SweepError::OtherSweep { .. }) = e.downcast_ref::<SweepError>() {
            Some(Remedy::OtherFolderOrReplace)
        } else if let Some(e) = e.downcast_ref::<crate::scenario::ScenarioError>() {
            match e {
                crate::scenario::ScenarioError::BadOverride(_) => Some(Remedy::OverrideSyntax),
                e if e.from_override() => Some(Remedy::FromOverride),
                _ => None,
            }
        } else if let Some(e) = e.downcast_ref::<std::io::Error>() {
            matches!(e.kind(), StorageFull | QuotaExceeded | FileTooLarge).then_some(Remedy::OtherDisk)
        } else {
            None
        };
        if found.is_some() {
            return found;
        }
        next = e.source();
    }
    None
}

pub(crate) fn io(what: &'static str, path: &Path) -> impl FnOnce(std::io::Error) -> JobError {
    let path = path.to_path_buf();
    move |source| JobError::Io { what, path, source }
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
    /// Asked after each step: true stops the job there (a front end's Ctrl-C); what it was
    /// writing is dropped, and an earlier result stays as it was.
    pub stop: Option<&'a (dyn Fn() -> bool + Sync)>,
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
    /// compression: `steps` steps of five images (two eyes, the overview, two depth images), up
    /// to `bytes`, into `folder`.
    LargeFrames { steps: usize, bytes: f64, folder: PathBuf },
}

impl std::fmt::Display for Warning {
    fn fmt(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
        match self {
            Warning::Robot(w) => w.fmt(f),
            Warning::LargeFrames { steps, bytes, folder } => write!(
                f,
                "the frames will take {steps} steps of five images (left, right, the overview and two depth images), \
                 up to {:.1} GB before compression, in {}; \
                 stop with Ctrl-C if that is not what you want (the earlier results, if any, stay as they are)",
                bytes / 1e9,
                folder.display()
            ),
        }
    }
}
