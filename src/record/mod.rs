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

/// `e` with the file it is about in its message; its kind is kept (a full disk stays a full
/// disk, which [`crate::io_message`] says in so many words).
pub fn with_path(path: &Path, e: std::io::Error) -> std::io::Error {
    std::io::Error::new(e.kind(), format!("{}: {e}", path.display()))
}

/// Writes `bytes` to `path` through a temporary file in the same folder and a rename; an error
/// names the file.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    let tmp: PathBuf = path.with_extension(format!("{}.tmp", path.extension().and_then(|e| e.to_str()).unwrap_or("")));
    (|| {
        let mut f = std::fs::File::create(&tmp)?;
        f.write_all(bytes)?;
        f.sync_all()?;
        std::fs::rename(&tmp, path)
    })()
    .map_err(|e| {
        let _ = std::fs::remove_file(&tmp);
        with_path(path, e)
    })
}

/// Writes an image as PNG (encoded as `image` saves it, then written); an error names the file.
pub fn save_png<P, C>(path: &Path, image: &image::ImageBuffer<P, C>) -> std::io::Result<()>
where
    P: image::PixelWithColorType,
    [P::Subpixel]: image::EncodableLayout,
    C: std::ops::Deref<Target = [P::Subpixel]>,
{
    let mut bytes = std::io::Cursor::new(Vec::new());
    image.write_to(&mut bytes, image::ImageFormat::Png).map_err(|e| with_path(path, std::io::Error::other(e)))?;
    std::fs::write(path, bytes.into_inner()).map_err(|e| with_path(path, e))
}

/// A buffered file whose every error names it: what the dataset's tables, the log and the
/// animation stream through.
#[derive(Debug)]
pub struct NamedFile {
    path: PathBuf,
    file: std::io::BufWriter<std::fs::File>,
}

impl NamedFile {
    pub fn create(path: &Path) -> std::io::Result<NamedFile> {
        let file = std::fs::File::create(path).map_err(|e| with_path(path, e))?;
        Ok(NamedFile { path: path.to_path_buf(), file: std::io::BufWriter::new(file) })
    }

    /// Flushes and syncs it to the disk.
    pub fn finish(mut self) -> std::io::Result<()> {
        self.file.flush().map_err(|e| with_path(&self.path, e))?;
        self.file.get_ref().sync_all().map_err(|e| with_path(&self.path, e))
    }
}

impl Write for NamedFile {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        self.file.write(buf).map_err(|e| with_path(&self.path, e))
    }
    fn write_all(&mut self, buf: &[u8]) -> std::io::Result<()> {
        self.file.write_all(buf).map_err(|e| with_path(&self.path, e))
    }
    fn flush(&mut self) -> std::io::Result<()> {
        self.file.flush().map_err(|e| with_path(&self.path, e))
    }
}

/// Writes `value` as pretty-printed JSON to `path` (see [`write_atomic`]); a value that JSON
/// cannot hold (a map with keys other than strings) is an error of kind `InvalidData`.
pub fn write_json(path: &Path, value: &impl serde::Serialize) -> std::io::Result<()> {
    let json =
        serde_json::to_string_pretty(value).map_err(|e| std::io::Error::new(std::io::ErrorKind::InvalidData, e))?;
    write_atomic(path, json.as_bytes())
}
