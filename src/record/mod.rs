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

/// Writes `value` as pretty-printed JSON to `path` (see [`write_atomic`]); a value that JSON
/// cannot hold (a map with keys other than strings) is an error of kind `InvalidData`.
pub fn write_json(path: &Path, value: &impl serde::Serialize) -> std::io::Result<()> {
    let json =
        serde_json::to_string_pretty(value).map_err(|e| std::io::Error::new(std::io::ErrorKind::InvalidData, e))?;
    write_atomic(path, json.as_bytes())
}
