//! What a run records: its metrics and summary (`summary.json`), its log (`log.csv`), its plots,
//! its animation, and its frames as a dataset with their exact truth. It reads the loop's
//! records ([`crate::sim`]) and writes files; it runs nothing.

pub mod dataset;
pub mod log;
pub mod plots;
pub mod summary;
pub mod video;

use std::io::Write;
use std::path::{Path, PathBuf};

/// Writes `bytes` to `path` through a temporary file in the same folder and a rename.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    let tmp: PathBuf = path.with_extension(format!("{}.tmp", path.extension().and_then(|e| e.to_str()).unwrap_or("")));
    {
        let mut f = std::fs::File::create(&tmp)?;
        f.write_all(bytes)?;
        f.sync_all()?;
    }
    std::fs::rename(&tmp, path)
}
