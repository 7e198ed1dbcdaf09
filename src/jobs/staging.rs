//! Output folders written as a whole: a run writes into a hidden folder beside its target and,
//! once complete, takes the target's place in one rename. `--force` therefore replaces a folder's
//! results as a whole (nothing of an earlier run survives beside the new one), and a run that is
//! killed leaves the old results, never a mix that looks complete. A lock beside the target
//! refuses a second run writing the same folder at once.

use std::path::{Path, PathBuf};

use crate::servo::{ControllerKind, PredictorKind};

/// Why an output folder cannot be written.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum StagingError {
    #[error(
        "output folder {0} exists and is not empty: choose another output folder, or force the job to replace its contents"
    )]
    NotEmpty(PathBuf),
    #[error("output folder {dir} is being written by another run (process {pid}, lock {lock}): wait for it to finish, or choose another output folder")]
    Locked { dir: PathBuf, pid: u32, lock: PathBuf },
    #[error("output folder {dir} is, holds or lies in {input}, which this job reads: choose another output folder")]
    HoldsInput { dir: PathBuf, input: PathBuf },
    #[error(
        "output folder {dir} holds '{entry}', which is none of this program's results: replacing the folder would \
         delete it; move it out of the folder, or choose another output folder"
    )]
    NotResults { dir: PathBuf, entry: String },
    #[error("every output folder name out/<name>-001 to -9999 is taken: name an output folder")]
    NoFreeName,
    #[error("{what} {path}: {}", crate::io_message(error))]
    Io { what: &'static str, path: PathBuf, error: std::io::Error },
}

fn io(what: &'static str, path: &Path) -> impl FnOnce(std::io::Error) -> StagingError {
    let path = path.to_path_buf();
    move |error| StagingError::Io { what, path, error }
}

/// The names a job of this program writes at the top of its folder: a run's (and its dataset's
/// and animation's), a comparison's (one folder per configuration, `<controller>-<predictor>`),
/// an evaluation's and a sweep's. A folder that holds anything else is not this program's
/// results, and forcing a job into it is refused: that would delete a user's file.
const RESULT_NAMES: &[&str] = &[
    "log.csv",
    "summary.json",
    "plots",
    "frames",
    "camera_info",
    "frames.csv",
    "corners.csv",
    "detections.csv",
    "dataset.json",
    "run.gif",
    "montage.png",
    "compare.csv",
    "compare.json",
    "eval.json",
    "eval.csv",
    "bins.csv",
    "error_vs_distance.png",
    "error_vs_view_angle.png",
    "error_vs_noise.png",
    "sweep.toml",
    "base-scenario.toml",
    "trials",
    "trials.csv",
    "cells.csv",
];

/// Whether `name` is one a job of this program writes at the top of its folder.
fn is_result_name(name: &str) -> bool {
    let configuration = ControllerKind::ALL
        .iter()
        .any(|c| PredictorKind::ALL.iter().any(|p| name == format!("{}-{}", c.as_str(), p.as_str())));
    RESULT_NAMES.contains(&name) || configuration
}

/// The first unused `out/<stem>-NNN`.
pub fn numbered_dir(stem: &str) -> Result<PathBuf, StagingError> {
    // Scenario and sweep names are checked where they are read; whatever a caller builds, the
    // folder stays one component under out/.
    let stem: String =
        stem.chars().map(|c| if c.is_ascii_alphanumeric() || matches!(c, '-' | '_' | '.') { c } else { '_' }).collect();
    let stem = stem.trim_start_matches('.');
    (1..10_000)
        .map(|k| Path::new("out").join(format!("{stem}-{k:03}")))
        .find(|p| !p.exists())
        .ok_or(StagingError::NoFreeName)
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

/// `<parent>/.<name>.<what>`: hidden siblings of the target, on its file system.
fn sibling(target: &Path, what: &str) -> PathBuf {
    let name = target.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_else(|| "out".into());
    target.with_file_name(format!(".{name}.{what}"))
}

/// Whether a process is alive (Linux and other systems with /proc; elsewhere assumed alive).
fn alive(pid: u32) -> bool {
    if !Path::new("/proc/self").exists() {
        return true;
    }
    Path::new(&format!("/proc/{pid}")).exists()
}

/// A folder claimed for writing: a lock file beside it (`.<name>.lock`, holding the process id)
/// that a second writer is refused by. A lock whose process is gone is taken over. Released on
/// drop.
#[derive(Debug)]
pub struct FolderLock {
    target: PathBuf,
    lock: PathBuf,
    /// The process id of a lock taken over from a process that is gone.
    stale: Option<u32>,
}

impl FolderLock {
    /// Claims `target` (which need not exist yet; its parent is created). However the path is
    /// spelled (`./out/../out/run`, a link to it), the same folder takes the same lock.
    pub fn take(target: &Path) -> Result<FolderLock, StagingError> {
        let parent = match target.parent().filter(|p| !p.as_os_str().is_empty()) {
            Some(p) => p.to_path_buf(),
            None => PathBuf::from("."),
        };
        std::fs::create_dir_all(&parent).map_err(io("cannot create output folder", &parent))?;
        let parent = parent.canonicalize().map_err(io("cannot resolve folder", &parent))?;
        let name = target.file_name().filter(|n| *n != "." && *n != "..").ok_or_else(|| StagingError::Io {
            what: "not a folder name",
            path: target.to_path_buf(),
            error: std::io::Error::from(std::io::ErrorKind::InvalidInput),
        })?;
        let mut target = parent.join(name);
        if let Ok(real) = target.canonicalize() {
            target = real;
        }
        let lock = sibling(&target, "lock");
        let pid = std::process::id();
        let mut stale = None;
        loop {
            match std::fs::OpenOptions::new().write(true).create_new(true).open(&lock) {
                Ok(mut f) => {
                    use std::io::Write;
                    f.write_all(pid.to_string().as_bytes()).map_err(io("cannot write lock", &lock))?;
                    break;
                }
                Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => {
                    let holder = std::fs::read_to_string(&lock).ok().and_then(|s| s.trim().parse::<u32>().ok());
                    match holder {
                        Some(other) if other != pid && alive(other) => {
                            return Err(StagingError::Locked { dir: target, pid: other, lock })
                        }
                        // A stale lock (its process is gone) or an unreadable one: taken over.
                        _ => {
                            stale = holder;
                            std::fs::remove_file(&lock).map_err(io("cannot remove the stale lock", &lock))?;
                        }
                    }
                }
                Err(e) => return Err(io("cannot create lock", &lock)(e)),
            }
        }
        Ok(FolderLock { target, lock, stale })
    }

    /// The folder claimed, its path resolved.
    pub fn target(&self) -> &Path {
        &self.target
    }
}

impl Drop for FolderLock {
    fn drop(&mut self) {
        let _ = std::fs::remove_file(&self.lock);
    }
}

/// An output folder being written: [`StagedDir::path`] is where to write, [`StagedDir::commit`]
/// puts it in place. Dropped without a commit, it removes what it wrote and leaves the target
/// as it was.
#[derive(Debug)]
pub struct StagedDir {
    target: PathBuf,
    partial: PathBuf,
    committed: bool,
    // Dropped after the fields above are used in `drop`: the lock is held until the end.
    _lock: FolderLock,
}

impl StagedDir {
    /// Takes the lock of `target` and prepares an empty folder to write into. Refused when the
    /// target is, holds or lies in one of the job's `inputs` (with or without `force`); when it
    /// holds something and `force` is off, or with `force` when it holds anything that is not
    /// this program's results; or when a live process holds its lock (a lock left by a process
    /// that is gone is taken over, and its partial folder removed).
    pub fn begin(target: &Path, force: bool, inputs: &[PathBuf]) -> Result<StagedDir, StagingError> {
        if let Some(input) = inputs.iter().find(|i| overlaps(i, target)) {
            return Err(StagingError::HoldsInput { dir: target.to_path_buf(), input: input.clone() });
        }
        let lock = FolderLock::take(target)?;
        let target = lock.target.clone();
        if let Some(other) = lock.stale {
            let _ = std::fs::remove_dir_all(sibling(&target, &format!("partial-{other}")));
        }
        let pid = std::process::id();
        let staged =
            StagedDir { partial: sibling(&target, &format!("partial-{pid}")), target, committed: false, _lock: lock };
        if staged.target.exists() {
            let non_empty =
                std::fs::read_dir(&staged.target).map_err(io("cannot read", &staged.target))?.next().is_some();
            if non_empty && !force {
                return Err(StagingError::NotEmpty(staged.target.clone()));
            }
            if non_empty {
                for entry in std::fs::read_dir(&staged.target).map_err(io("cannot read", &staged.target))? {
                    let name = entry.map_err(io("cannot read", &staged.target))?.file_name();
                    let name = name.to_string_lossy();
                    if !is_result_name(&name) {
                        return Err(StagingError::NotResults { dir: staged.target.clone(), entry: name.into_owned() });
                    }
                }
            }
        }
        if staged.partial.exists() {
            std::fs::remove_dir_all(&staged.partial).map_err(io("cannot clear", &staged.partial))?;
        }
        std::fs::create_dir_all(&staged.partial).map_err(io("cannot create output folder", &staged.partial))?;
        Ok(staged)
    }

    /// Where the run writes.
    pub fn path(&self) -> &Path {
        &self.partial
    }

    /// The folder it will become.
    pub fn target(&self) -> &Path {
        &self.target
    }

    /// Puts the written folder in the target's place: the old contents move aside, the new
    /// folder is renamed in, the old contents are removed. Returns the target.
    pub fn commit(mut self) -> Result<PathBuf, StagingError> {
        let old = sibling(&self.target, &format!("old-{}", std::process::id()));
        if self.target.exists() {
            std::fs::rename(&self.target, &old).map_err(io("cannot move the earlier results aside", &self.target))?;
        }
        std::fs::rename(&self.partial, &self.target).map_err(io("cannot put the results in place", &self.target))?;
        self.committed = true;
        if old.exists() {
            std::fs::remove_dir_all(&old).map_err(io("cannot remove the earlier results", &old))?;
        }
        Ok(self.target.clone())
    }
}

impl Drop for StagedDir {
    fn drop(&mut self) {
        if !self.committed {
            let _ = std::fs::remove_dir_all(&self.partial);
        }
    }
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
