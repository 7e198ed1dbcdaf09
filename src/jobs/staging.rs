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
    #[error("output folder {dir} is being written by another run ({}lock {lock}): wait for it to finish, or choose another output folder",
        pid.map(|p| format!("process {p}, ")).unwrap_or_default())]
    Locked { dir: PathBuf, pid: Option<u32>, lock: PathBuf },
    #[error("output folder {dir} {why}: choose another output folder")]
    Unreplaceable { dir: PathBuf, why: String },
    #[error("cannot put the results in place at {dir} ({error}): they are in {results}{}; move them out before another \
        job writes this folder", match earlier { Some(e) => format!(", and the earlier results in {}", e.display()), None => String::new() })]
    NotPlaced { dir: PathBuf, results: PathBuf, earlier: Option<PathBuf>, error: std::io::Error },
    #[error("output folder {dir} is, holds or lies in {input}, which this job reads: choose another output folder")]
    HoldsInput { dir: PathBuf, input: PathBuf },
    #[error(
        "output folder {dir} holds '{entry}', which is none of this program's results: replacing the folder would \
         delete it; move it out of the folder, or choose another output folder"
    )]
    NotResults { dir: PathBuf, entry: String },
    #[error(
        "output folder {0} holds none of the files a job of this program writes (summary.json, dataset.json, \
         compare.json, eval.json, sweep.toml), so it is not this program's results: replacing it could delete a \
         user's files; choose another output folder"
    )]
    NoResultFile(PathBuf),
    #[error(
        "output folder {dir} names no folder of its own (it is '.', '..' or a root, which a job cannot replace): \
         name a folder, e.g. {}", dir.join("results").display()
    )]
    NoFolderName { dir: PathBuf },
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

/// The first unused `out/<stem>-NNN`, created empty (the caller's: see [`Out::Numbered`], which
/// removes it again when the job fails to start).
pub fn numbered_dir(stem: &str) -> Result<PathBuf, StagingError> {
    // Scenario and sweep names are checked where they are read; whatever a caller builds, the
    // folder stays one component under out/.
    let stem: String =
        stem.chars().map(|c| if c.is_ascii_alphanumeric() || matches!(c, '-' | '_' | '.') { c } else { '_' }).collect();
    let stem = stem.trim_start_matches('.');
    let out = Path::new("out");
    std::fs::create_dir_all(out).map_err(io("cannot create output folder", out))?;
    for k in 1..10_000 {
        let p = out.join(format!("{stem}-{k:03}"));
        // Created here, at once: of two jobs started together, one gets each number.
        match std::fs::create_dir(&p) {
            Ok(()) => return Ok(p),
            Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => continue,
            Err(e) => return Err(io("cannot create output folder", &p)(e)),
        }
    }
    Err(StagingError::NoFreeName)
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

/// The hidden siblings of a target: `<parent>/.<name>.<what>`, on its file system. A name too
/// long to take the suffixes within a file name's 255 bytes is shortened, and a hash of the
/// whole name keeps two long names apart.
fn sibling_stem(target: &Path) -> String {
    let name = target.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_else(|| "out".into());
    // The longest suffix is ".partial-4294967295" (19 bytes).
    if name.len() + 1 + 20 <= 255 {
        return format!(".{name}");
    }
    let mut cut = 200;
    while !name.is_char_boundary(cut) {
        cut -= 1;
    }
    let hash = name.bytes().fold(0xcbf2_9ce4_8422_2325u64, |h, b| (h ^ b as u64).wrapping_mul(0x0100_0000_01b3));
    format!(".{}~{hash:016x}", &name[..cut])
}

fn sibling(target: &Path, what: &str) -> PathBuf {
    target.with_file_name(format!("{}.{what}", sibling_stem(target)))
}

/// Whether two open files are one (the same device and inode).
#[cfg(unix)]
fn same_file(a: &std::fs::Metadata, b: &std::fs::Metadata) -> bool {
    use std::os::unix::fs::MetadataExt;
    (a.dev(), a.ino()) == (b.dev(), b.ino())
}
#[cfg(not(unix))]
fn same_file(_: &std::fs::Metadata, _: &std::fs::Metadata) -> bool {
    true
}

/// A folder claimed for writing: an exclusive lock (`flock`) on a file beside it
/// (`.<name>.lock`, which holds the process id for the message a second writer gets). The
/// system releases the lock when its process ends, however it ends, so a lock is never stale and
/// nothing is ever taken over: a second writer is refused exactly while the first is alive.
/// While the lock is held, whatever a killed writer left beside the folder is cleared (its
/// partial folder) or put back (earlier results moved aside by a commit that did not finish).
/// Released, and its file removed, on drop.
#[derive(Debug)]
pub struct FolderLock {
    target: PathBuf,
    lock: PathBuf,
    // Held open: closing it releases the lock.
    _file: std::fs::File,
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
        let name = target
            .file_name()
            .filter(|n| *n != "." && *n != "..")
            .ok_or_else(|| StagingError::NoFolderName { dir: target.to_path_buf() })?;
        let mut target = parent.join(name);
        if let Ok(real) = target.canonicalize() {
            target = real;
        }
        let lock = sibling(&target, "lock");
        let file = loop {
            let file = std::fs::OpenOptions::new()
                .read(true)
                .write(true)
                .create(true)
                .truncate(false)
                .open(&lock)
                .map_err(io("cannot create lock", &lock))?;
            match file.try_lock() {
                Ok(()) => {}
                Err(std::fs::TryLockError::WouldBlock) => {
                    // The holder writes its id once it holds the lock: it may not be there yet.
                    let holder = std::fs::read_to_string(&lock).ok().and_then(|s| s.trim().parse::<u32>().ok());
                    return Err(StagingError::Locked { dir: target, pid: holder, lock });
                }
                Err(std::fs::TryLockError::Error(e)) => return Err(io("cannot lock", &lock)(e)),
            }
            // A holder removes the file before it lets go: a lock on a file no longer at the
            // path (or on one another writer has put there since) claims nothing; try again.
            let held = file.metadata().map_err(io("cannot read lock", &lock))?;
            match std::fs::metadata(&lock) {
                Ok(at_path) if same_file(&held, &at_path) => break file,
                _ => continue,
            }
        };
        {
            use std::io::Write;
            let mut f = &file;
            let pid = std::process::id().to_string();
            f.set_len(0).and_then(|_| f.write_all(pid.as_bytes())).map_err(io("cannot write lock", &lock))?;
        }
        let held = FolderLock { target, lock, _file: file };
        held.clear_leftovers()?;
        Ok(held)
    }

    /// What killed writers left beside the folder (none of them can be alive: this process holds
    /// the lock): partial folders are removed; earlier results moved aside by a commit that was
    /// cut between its two renames are put back in the target's place when it is gone, and
    /// removed when the new results made it.
    fn clear_leftovers(&self) -> Result<(), StagingError> {
        let stem = sibling_stem(&self.target);
        let (partial, old) = (format!("{stem}.partial-"), format!("{stem}.old-"));
        let parent = self.target.parent().unwrap_or(Path::new("."));
        let entries = std::fs::read_dir(parent).map_err(io("cannot read", parent))?;
        let mut leftovers: Vec<(bool, PathBuf)> = Vec::new();
        for entry in entries {
            let name = entry.map_err(io("cannot read", parent))?.file_name();
            let name = name.to_string_lossy();
            // The lock file of a partial folder (a forced sweep locks the folder it writes):
            // no one holds it while this lock is held.
            if let Some(pid) = name.strip_prefix('.').and_then(|n| n.strip_prefix(&partial)) {
                if pid.strip_suffix(".lock").is_some_and(|p| p.parse::<u32>().is_ok()) {
                    let path = parent.join(name.as_ref());
                    std::fs::remove_file(&path).map_err(io("cannot remove what an interrupted run left", &path))?;
                }
                continue;
            }
            let (is_old, pid) = match (name.strip_prefix(&partial), name.strip_prefix(&old)) {
                (Some(pid), _) => (false, pid),
                (_, Some(pid)) => (true, pid),
                _ => continue,
            };
            if pid.parse::<u32>().is_ok() {
                leftovers.push((is_old, parent.join(name.as_ref())));
            }
        }
        // Earlier results first: one of them may go back in place.
        leftovers.sort_by_key(|(is_old, _)| !is_old);
        for (is_old, path) in leftovers {
            let exists = std::fs::symlink_metadata(&self.target).is_ok();
            if is_old && !exists {
                std::fs::rename(&path, &self.target).map_err(io("cannot put back the earlier results", &path))?;
            } else {
                std::fs::remove_dir_all(&path).map_err(io("cannot remove what an interrupted run left", &path))?;
            }
        }
        Ok(())
    }

    /// The folder claimed, its path resolved.
    pub fn target(&self) -> &Path {
        &self.target
    }
}

impl Drop for FolderLock {
    fn drop(&mut self) {
        // Removed while still held (the file closes after): see `take`.
        let _ = std::fs::remove_file(&self.lock);
    }
}

/// Why `target` could not be replaced once the work is done, found before it starts: a link to
/// nothing, a file, a mount point (a rename cannot move it).
fn unreplaceable(target: &Path) -> Option<String> {
    let meta = std::fs::symlink_metadata(target).ok()?;
    if meta.file_type().is_symlink() {
        return Some(match std::fs::metadata(target) {
            Err(_) => "is a link to nothing".into(),
            Ok(m) if !m.is_dir() => "is a link to something that is not a folder".into(),
            Ok(_) => return None,
        });
    }
    if !meta.is_dir() {
        return Some("is a file, not a folder".into());
    }
    #[cfg(unix)]
    {
        use std::os::unix::fs::MetadataExt;
        let parent = target.parent().map(|p| if p.as_os_str().is_empty() { Path::new(".") } else { p });
        if let Some(parent) = parent.and_then(|p| std::fs::metadata(p).ok()) {
            if parent.dev() != meta.dev() {
                return Some(
                    "is a mount point, which cannot be replaced as a whole: write into a folder inside it".into(),
                );
            }
        }
    }
    None
}

/// The files whose presence makes a folder the results of a job of this program (a run's, a
/// dataset's, a comparison's, an evaluation's, a sweep's). A folder whose names are all result
/// names but that holds none of these is refused as well: it may be a user's `plots/`.
const SIGNATURE_FILES: &[&str] = &["summary.json", "dataset.json", "compare.json", "eval.json", "sweep.toml"];

/// An output folder being written: [`StagedDir::path`] is where to write, [`StagedDir::commit`]
/// puts it in place. Dropped without a commit, it removes what it wrote and leaves the target
/// as it was.
#[derive(Debug)]
pub struct StagedDir {
    target: PathBuf,
    partial: PathBuf,
    committed: bool,
    /// The target was created empty for this job (a numbered folder): removed when it fails.
    reserved: bool,
    // Dropped after the fields above are used in `drop`: the lock is held until the end.
    _lock: FolderLock,
}

/// An output folder as a job is given it: a path, or a numbered folder `out/<stem>-NNN` to take.
#[derive(Debug, Clone, Copy)]
pub enum Out<'a> {
    Named(&'a Path),
    Numbered(&'a str),
}

impl<'a> Out<'a> {
    /// `out` if given, else `out/<stem>-NNN`.
    pub fn new(out: Option<&'a Path>, stem: &'a str) -> Out<'a> {
        out.map_or(Out::Numbered(stem), Out::Named)
    }
}

impl StagedDir {
    /// Takes the lock of `target` and prepares an empty folder to write into. Refused when the
    /// target is, holds or lies in one of the job's `inputs` (with or without `force`); when it
    /// holds something and `force` is off, or with `force` when it is not this program's results;
    /// when it could not be replaced at the end (a link to nothing, a mount point); or when a
    /// live process holds its lock.
    pub fn begin(target: &Path, force: bool, inputs: &[PathBuf]) -> Result<StagedDir, StagingError> {
        Self::begin_out(Out::Named(target), force, inputs)
    }

    /// As [`StagedDir::begin`], for a named folder or a numbered one (reserved at once, so that
    /// two jobs started together never take the same number).
    pub fn begin_out(out: Out, force: bool, inputs: &[PathBuf]) -> Result<StagedDir, StagingError> {
        let stem = match out {
            Out::Named(p) => return Self::begin_inner(p, force, inputs),
            Out::Numbered(stem) => stem,
        };
        // A number another job's commit holds at this moment (a forced job replacing that very
        // folder) is passed over for the next.
        for _ in 0..100 {
            let target = numbered_dir(stem)?;
            match Self::begin_inner(&target, force, inputs) {
                Ok(mut staged) => {
                    staged.reserved = true;
                    return Ok(staged);
                }
                Err(StagingError::Locked { .. } | StagingError::NotEmpty(_)) => continue,
                Err(e) => {
                    let _ = std::fs::remove_dir(&target);
                    return Err(e);
                }
            }
        }
        Err(StagingError::NoFreeName)
    }

    fn begin_inner(target: &Path, force: bool, inputs: &[PathBuf]) -> Result<StagedDir, StagingError> {
        check_against_inputs(target, inputs)?;
        if let Some(why) = unreplaceable(target) {
            return Err(StagingError::Unreplaceable { dir: target.to_path_buf(), why });
        }
        let lock = FolderLock::take(target)?;
        let target = lock.target.clone();
        let pid = std::process::id();
        let partial = sibling(&target, &format!("partial-{pid}"));
        let staged = StagedDir { partial, target, committed: false, reserved: false, _lock: lock };
        check_replaceable(&staged.target, force)?;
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
    /// folder is renamed in, the old contents are removed. Returns the target. When the new
    /// folder cannot be put in place, the old contents are put back and the error says where the
    /// new results are.
    pub fn commit(mut self) -> Result<PathBuf, StagingError> {
        // An empty target (a numbered folder reserved for this job) is replaced in one rename:
        // its name is never missing, so no job choosing a number can take it meanwhile.
        let empty = std::fs::read_dir(&self.target).is_ok_and(|mut d| d.next().is_none());
        if empty && std::fs::rename(&self.partial, &self.target).is_ok() {
            self.committed = true;
            return Ok(self.target.clone());
        }
        let old = sibling(&self.target, &format!("old-{}", std::process::id()));
        let had_target = std::fs::symlink_metadata(&self.target).is_ok();
        if had_target {
            std::fs::rename(&self.target, &old).map_err(io("cannot move the earlier results aside", &self.target))?;
        }
        if let Err(e) = std::fs::rename(&self.partial, &self.target) {
            let restored = !had_target || std::fs::rename(&old, &self.target).is_ok();
            // Kept: the error names them (a later job into this folder clears them).
            self.committed = true;
            return Err(StagingError::NotPlaced {
                dir: self.target.clone(),
                results: self.partial.clone(),
                earlier: if restored { None } else { Some(old) },
                error: e,
            });
        }
        self.committed = true;
        if had_target {
            std::fs::remove_dir_all(&old).map_err(io("cannot remove the earlier results", &old))?;
        }
        Ok(self.target.clone())
    }
}

impl Drop for StagedDir {
    fn drop(&mut self) {
        if !self.committed {
            let _ = std::fs::remove_dir_all(&self.partial);
            if self.reserved {
                let _ = std::fs::remove_dir(&self.target);
            }
        }
    }
}

/// The one check of an output folder against a job's inputs, for every job: the folder is none
/// of them, holds none and lies in none (however the paths are spelled).
pub fn check_against_inputs(target: &Path, inputs: &[PathBuf]) -> Result<(), StagingError> {
    match inputs.iter().find(|i| overlaps(i, target)) {
        Some(input) => Err(StagingError::HoldsInput { dir: target.to_path_buf(), input: input.clone() }),
        None => Ok(()),
    }
}

/// Whether a job may write `target` as a whole: it is empty or missing, or `force` is on and it
/// is this program's results (every name one a job writes, and one of the files that only a job
/// writes).
pub fn check_replaceable(target: &Path, force: bool) -> Result<(), StagingError> {
    let entries = match std::fs::read_dir(target) {
        Ok(e) => e,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(()),
        Err(e) => return Err(io("cannot read", target)(e)),
    };
    let mut names = Vec::new();
    for entry in entries {
        names.push(entry.map_err(io("cannot read", target))?.file_name().to_string_lossy().into_owned());
    }
    if names.is_empty() {
        return Ok(());
    }
    if !force {
        return Err(StagingError::NotEmpty(target.to_path_buf()));
    }
    if let Some(name) = names.iter().find(|n| !is_result_name(n)) {
        return Err(StagingError::NotResults { dir: target.to_path_buf(), entry: name.clone() });
    }
    if !SIGNATURE_FILES.iter().any(|s| target.join(s).is_file()) {
        return Err(StagingError::NoResultFile(target.to_path_buf()));
    }
    Ok(())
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
