//! Mesh visuals of a robot description: where a `<mesh filename=…>` lies (`package://`,
//! `file://`, relative or absolute paths), reading it (STL, OBJ, COLLADA through `mesh-loader`)
//! within limits, and a cache that reads each file once per process. The only file that sees
//! `mesh_loader` types.

use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex, OnceLock};

use crate::mesh::{Texture, TriMesh};

/// The largest mesh file read, bytes (a binary STL of this size holds 2.7 million triangles).
pub const MAX_MESH_FILE_BYTES: u64 = 128 << 20;
/// The most triangles one robot description's meshes may hold together.
pub const MAX_TRIANGLES: usize = 4_000_000;
/// The most vertices one robot description's meshes may hold together.
pub const MAX_VERTICES: usize = 12_000_000;

/// How a description's meshes are found and read.
#[derive(Debug, Clone)]
pub struct MeshOptions {
    /// Folders searched for `package://NAME/…`, before `ROS_PACKAGE_PATH`: each is either the
    /// package's own folder (named NAME) or a folder that holds it.
    pub package_paths: Vec<PathBuf>,
    /// A mesh file that cannot be found is a warning and the visual is left out, instead of an
    /// error.
    pub allow_missing: bool,
    /// The largest mesh file read, bytes ([`MAX_MESH_FILE_BYTES`]).
    pub max_file_bytes: u64,
    /// The most triangles and vertices the description's meshes hold together
    /// ([`MAX_TRIANGLES`], [`MAX_VERTICES`]).
    pub max_triangles: usize,
    pub max_vertices: usize,
}

impl Default for MeshOptions {
    fn default() -> Self {
        MeshOptions {
            package_paths: Vec::new(),
            allow_missing: false,
            max_file_bytes: MAX_MESH_FILE_BYTES,
            max_triangles: MAX_TRIANGLES,
            max_vertices: MAX_VERTICES,
        }
    }
}

/// Where mesh files come from: the disk, or files built into the binary (the built-in
/// descriptions), by their path relative to the description's folder.
#[derive(Debug, Clone, Copy)]
pub(crate) enum Files<'a> {
    Disk { urdf_folder: Option<&'a Path> },
    BuiltIn(&'static [(&'static str, &'static [u8])]),
}

/// One part of a mesh file: its triangles, and the colour and texture its file gives it, if
/// any (a texture that could not be read is a warning instead).
#[derive(Debug, Clone)]
pub(crate) struct Part {
    pub mesh: Arc<TriMesh>,
    pub rgba: Option<[f32; 4]>,
    pub texture: Result<Option<Arc<Texture>>, MeshProblem>,
}

/// The largest texture read, pixels a side.
pub const MAX_TEXTURE_SIDE: u32 = 8192;

/// Why a mesh visual could not be read.
#[derive(Debug, Clone)]
pub(crate) enum MeshProblem {
    /// The file is not where the filename says (the places tried).
    Missing(String),
    /// The file is there but cannot be used.
    Bad(String),
}

impl std::fmt::Display for MeshProblem {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            MeshProblem::Missing(m) | MeshProblem::Bad(m) => f.write_str(m),
        }
    }
}

/// Running totals of one description's meshes, against the limits.
#[derive(Debug, Default)]
pub(crate) struct Budget {
    pub triangles: usize,
    pub vertices: usize,
}

/// A built-in file's bytes by its path relative to the description's folder.
fn built_in_bytes(table: &'static [(&'static str, &'static [u8])], path: &Path) -> Result<&'static [u8], MeshProblem> {
    let name = path.to_string_lossy().replace('\\', "/");
    table
        .iter()
        .find(|(n, _)| *n == name)
        .map(|(_, b)| *b)
        .ok_or_else(|| MeshProblem::Missing(format!("no built-in file {name}")))
}

/// Where `filename` (as a URDF writes it) lies: a path on disk or a built-in file's name.
fn locate(filename: &str, files: Files, options: &MeshOptions) -> Result<PathBuf, MeshProblem> {
    if let Some(rest) = filename.strip_prefix("package://") {
        let (package, inner) = rest.split_once('/').ok_or_else(|| {
            MeshProblem::Bad(format!("'{filename}' names no file inside its package (package://NAME/PATH)"))
        })?;
        if package.is_empty() || inner.is_empty() {
            return Err(MeshProblem::Bad(format!("'{filename}' has an empty package name or path")));
        }
        return match files {
            Files::BuiltIn(_) => Ok(PathBuf::from(inner)),
            Files::Disk { urdf_folder } => locate_package(package, inner, urdf_folder, options),
        };
    }
    let path = filename.strip_prefix("file://").unwrap_or(filename);
    if path.is_empty() {
        return Err(MeshProblem::Bad("a mesh with an empty filename".into()));
    }
    match files {
        Files::BuiltIn(_) => Ok(PathBuf::from(path)),
        Files::Disk { urdf_folder } => {
            let p = Path::new(path);
            let p = match urdf_folder {
                Some(f) if p.is_relative() => f.join(p),
                _ => p.to_path_buf(),
            };
            // Found whatever it is: a device or a FIFO at the path is reported as such when it
            // is read, not as missing.
            if p.exists() {
                Ok(p)
            } else {
                Err(MeshProblem::Missing(format!("{} does not exist", p.display())))
            }
        }
    }
}

/// `package://PACKAGE/INNER`: the package folder among `robot.package_paths`, then
/// `ROS_PACKAGE_PATH`'s folders, then the description's own folder and those above it.
fn locate_package(
    package: &str,
    inner: &str,
    urdf_folder: Option<&Path>,
    options: &MeshOptions,
) -> Result<PathBuf, MeshProblem> {
    let mut roots: Vec<PathBuf> = options.package_paths.clone();
    if let Some(ros) = std::env::var_os("ROS_PACKAGE_PATH") {
        roots.extend(std::env::split_paths(&ros).filter(|p| !p.as_os_str().is_empty()));
    }
    if let Some(f) = urdf_folder {
        let f = if f.as_os_str().is_empty() { Path::new(".") } else { f };
        roots.extend(f.ancestors().map(Path::to_path_buf));
    }
    let mut tried = Vec::new();
    for root in &roots {
        let candidates = [root.join(package), root.to_path_buf()];
        for (k, folder) in candidates.iter().enumerate() {
            // The root itself counts only where it is the package's folder.
            if k == 1 && root.file_name().and_then(|n| n.to_str()) != Some(package) {
                continue;
            }
            let p = folder.join(inner);
            if p.exists() && !p.is_dir() {
                return Ok(p);
            }
            tried.push(p.display().to_string());
        }
    }
    Err(MeshProblem::Missing(format!(
        "package '{package}' holds no {inner} in any place searched ({}); name the folder that holds \
         the package with robot.package_paths or ROS_PACKAGE_PATH",
        if tried.is_empty() { "none".to_string() } else { tried.join(", ") }
    )))
}

type Cached = (u64, Option<std::time::SystemTime>, Vec<Part>);

/// Mesh files read so far in this process, by path (built-ins by name): a sweep's trials and
/// every run in one process share one copy, which the renderer uploads once.
fn cache() -> &'static Mutex<HashMap<String, Cached>> {
    static CACHE: OnceLock<Mutex<HashMap<String, Cached>>> = OnceLock::new();
    CACHE.get_or_init(|| Mutex::new(HashMap::new()))
}

/// The metadata of a file a description names: missing is [`MeshProblem::Missing`]; a device, a
/// FIFO or a folder is [`MeshProblem::Bad`], and says what it is.
fn regular(path: &Path) -> Result<std::fs::Metadata, MeshProblem> {
    crate::files::regular_file(path, "a mesh or a texture").map_err(|e| match e.kind() {
        std::io::ErrorKind::NotFound => MeshProblem::Missing(format!("{}: {e}", path.display())),
        _ => MeshProblem::Bad(format!("{}: {e}", path.display())),
    })
}

/// Reads an image file (PNG or JPEG) as a texture, once per process.
fn read_texture(path: &Path, bytes: Option<&[u8]>, max_file_bytes: u64) -> Result<Arc<Texture>, MeshProblem> {
    let bad = |m: String| MeshProblem::Bad(format!("{}: {m}", path.display()));
    static TEXTURES: OnceLock<Mutex<HashMap<String, Arc<Texture>>>> = OnceLock::new();
    let cache = TEXTURES.get_or_init(|| Mutex::new(HashMap::new()));
    let key = match bytes {
        Some(b) => format!("builtin:{}:{}", path.display(), b.len()),
        None => {
            let meta = regular(path)?;
            if meta.len() > max_file_bytes {
                return Err(MeshProblem::Bad(format!(
                    "{} is {} bytes, over the {max_file_bytes}-byte limit",
                    path.display(),
                    meta.len()
                )));
            }
            let canonical = std::fs::canonicalize(path).unwrap_or(path.to_path_buf());
            format!("{}:{}:{:?}", canonical.display(), meta.len(), meta.modified().ok())
        }
    };
    if let Some(t) = cache.lock().unwrap_or_else(|e| e.into_inner()).get(&key) {
        return Ok(t.clone());
    }
    let data = match bytes {
        Some(b) => b.to_vec(),
        None => crate::files::read_bytes(path, "a texture", max_file_bytes).map_err(|e| bad(e.to_string()))?,
    };
    let mut reader =
        image::ImageReader::new(std::io::Cursor::new(data)).with_guessed_format().map_err(|e| bad(e.to_string()))?;
    let mut limits = image::Limits::default();
    limits.max_image_width = Some(MAX_TEXTURE_SIDE);
    limits.max_image_height = Some(MAX_TEXTURE_SIDE);
    reader.limits(limits);
    let image = reader
        .decode()
        .map_err(|e| bad(format!("{e} (textures are PNG or JPEG, at most {MAX_TEXTURE_SIDE} px a side)")))?;
    let rgba = image.to_rgba8();
    let texture = Texture::new(rgba.width(), rgba.height(), rgba.into_raw()).map_err(|e| bad(e.to_string()))?;
    let texture = Arc::new(texture);
    let mut cache = cache.lock().unwrap_or_else(|e| e.into_inner());
    if cache.len() >= CACHE_FILES {
        cache.clear();
    }
    cache.insert(key, texture.clone());
    Ok(texture)
}

/// A texture a description names (`<material><texture filename=…>`), found as a mesh is.
pub(crate) fn load_texture(filename: &str, files: Files, options: &MeshOptions) -> Result<Arc<Texture>, MeshProblem> {
    let path = locate(filename, files, options)?;
    match files {
        Files::BuiltIn(table) => read_texture(&path, Some(built_in_bytes(table, &path)?), options.max_file_bytes),
        Files::Disk { .. } => read_texture(&path, None, options.max_file_bytes),
    }
}

/// `mesh` mirrored in the planes `flip` names, once per process for each mesh and mirror.
pub(crate) fn mirrored(mesh: &Arc<TriMesh>, flip: [bool; 3]) -> Arc<TriMesh> {
    type Mirrors = Mutex<HashMap<(u64, [bool; 3]), Arc<TriMesh>>>;
    static MIRRORS: OnceLock<Mirrors> = OnceLock::new();
    let cache = MIRRORS.get_or_init(|| Mutex::new(HashMap::new()));
    let mut cache = cache.lock().unwrap_or_else(|e| e.into_inner());
    if cache.len() >= CACHE_FILES {
        cache.clear();
    }
    cache.entry((mesh.id(), flip)).or_insert_with(|| Arc::new(mesh.mirrored(flip))).clone()
}

/// The most files the cache keeps; past it, it starts again empty.
const CACHE_FILES: usize = 256;

/// Reads the parts of mesh `filename`, counting them against `budget`.
pub(crate) fn load(
    filename: &str,
    files: Files,
    options: &MeshOptions,
    budget: &mut Budget,
) -> Result<Vec<Part>, MeshProblem> {
    let path = locate(filename, files, options)?;
    let (key, bytes_len, modified) = match files {
        Files::BuiltIn(table) => {
            let bytes = built_in_bytes(table, &path)?;
            (format!("builtin:{}", path.display()), bytes.len() as u64, None)
        }
        Files::Disk { .. } => {
            let meta = regular(&path)?;
            let key = std::fs::canonicalize(&path).unwrap_or(path.clone()).display().to_string();
            (key, meta.len(), meta.modified().ok())
        }
    };
    if bytes_len > options.max_file_bytes {
        return Err(MeshProblem::Bad(format!(
            "{} is {bytes_len} bytes; a mesh file is at most {} bytes (decimate it, e.g. with MeshLab's \
             quadric edge collapse)",
            path.display(),
            options.max_file_bytes
        )));
    }
    let hit = cache()
        .lock()
        .unwrap_or_else(|e| e.into_inner())
        .get(&key)
        .and_then(|(len, m, parts)| (*len == bytes_len && *m == modified).then(|| parts.clone()));
    let parts = match hit {
        Some(parts) => parts,
        None => {
            let parts = read(&path, files, options.max_file_bytes)?;
            let mut cache = cache().lock().unwrap_or_else(|e| e.into_inner());
            if cache.len() >= CACHE_FILES {
                cache.clear();
            }
            cache.insert(key, (bytes_len, modified, parts.clone()));
            parts
        }
    };
    for p in &parts {
        budget.triangles += p.mesh.triangles().len();
        budget.vertices += p.mesh.positions().len();
    }
    if budget.triangles > options.max_triangles || budget.vertices > options.max_vertices {
        return Err(MeshProblem::Bad(format!(
            "with {} the description's meshes hold {} triangles and {} vertices; at most {} triangles and \
             {} vertices are read (decimate the meshes)",
            path.display(),
            budget.triangles,
            budget.vertices,
            options.max_triangles,
            options.max_vertices
        )));
    }
    Ok(parts)
}

thread_local! {
    /// Whether this thread is inside the mesh reader (see [`guarded`]).
    static IN_READER: std::cell::Cell<bool> = const { std::cell::Cell::new(false) };
}

/// Runs the mesh reader, turning a panic of it into an error: `mesh-loader` indexes some
/// damaged files out of range (a COLLADA reference to a missing element, found by
/// `tests/meshes.rs`). The process's panic hook is chained once so that it stays quiet for
/// those panics alone (they are reported as errors); every other panic prints as before.
fn guarded<T>(read: impl FnOnce() -> std::io::Result<T>) -> Result<T, MeshProblem> {
    static QUIET: std::sync::Once = std::sync::Once::new();
    QUIET.call_once(|| {
        let previous = std::panic::take_hook();
        std::panic::set_hook(Box::new(move |info| {
            if !IN_READER.with(|r| r.get()) {
                previous(info)
            }
        }));
    });
    IN_READER.with(|r| r.set(true));
    let result = std::panic::catch_unwind(std::panic::AssertUnwindSafe(read));
    IN_READER.with(|r| r.set(false));
    match result {
        Ok(r) => r.map_err(|e| MeshProblem::Bad(e.to_string())),
        Err(panic) => {
            let why = panic
                .downcast_ref::<&str>()
                .map(|s| s.to_string())
                .or_else(|| panic.downcast_ref::<String>().cloned())
                .unwrap_or_else(|| "no message".into());
            Err(MeshProblem::Bad(format!("the file is damaged: its reader stopped ({why})")))
        }
    }
}

fn read(path: &Path, files: Files, max_file_bytes: u64) -> Result<Vec<Part>, MeshProblem> {
    let bad = |m: String| MeshProblem::Bad(format!("{}: {m}", path.display()));
    let loader = mesh_loader::Loader::default();
    let built_in = match files {
        Files::BuiltIn(table) => Some(built_in_bytes(table, path)?),
        Files::Disk { .. } => None,
    };
    let scene = guarded(|| match built_in {
        Some(bytes) => loader.load_from_slice(bytes, path),
        None => {
            // An OBJ's material library is read beside it, within the same size limit.
            let reader = |p: &Path| -> std::io::Result<Vec<u8>> {
                let bytes = crate::files::read_bytes(p, "a mesh file", max_file_bytes)
                    .map_err(|e| std::io::Error::new(e.kind(), format!("{}: {e}", p.display())))?;
                let xml =
                    bytes.strip_prefix("\u{feff}".as_bytes()).unwrap_or(&bytes).trim_ascii_start().starts_with(b"<");
                if let Some(problem) =
                    xml.then(|| crate::files::xml_nesting_problem(&bytes, crate::files::MAX_XML_DEPTH)).flatten()
                {
                    return Err(std::io::Error::new(std::io::ErrorKind::InvalidData, problem));
                }
                Ok(bytes)
            };
            loader.load_with_reader(path, reader)
        }
    })
    .map_err(|p| bad(p.to_string()))?;
    let mut parts = Vec::new();
    for (k, m) in scene.meshes.into_iter().enumerate() {
        if m.faces.is_empty() {
            continue;
        }
        let normals = (!m.normals.is_empty()).then_some(m.normals);
        let [uvs, _] = m.texcoords;
        // COLLADA and OBJ give (u, v) with v up from the image's bottom, as `Texture` takes them.
        let uvs = (uvs.len() == m.vertices.len() && !uvs.is_empty()).then_some(uvs);
        let mesh = TriMesh::textured(m.vertices, normals, uvs, m.faces).map_err(|e| bad(format!("part {k}: {e}")))?;
        let material = scene.materials.get(k);
        let rgba = material.and_then(|mat| mat.color.diffuse);
        let texture = match material.and_then(|mat| mat.texture.diffuse.as_ref()) {
            None => Ok(None),
            Some(_) if mesh.uvs().is_empty() => Err(MeshProblem::Bad(format!(
                "part {k} of {} has a texture but no texture coordinates",
                path.display()
            ))),
            Some(t) => match files {
                Files::BuiltIn(table) => {
                    built_in_bytes(table, t).and_then(|b| read_texture(t, Some(b), max_file_bytes)).map(Some)
                }
                Files::Disk { .. } => read_texture(t, None, max_file_bytes).map(Some),
            },
        };
        parts.push(Part { mesh: Arc::new(mesh), rgba, texture });
    }
    if parts.is_empty() {
        return Err(bad("the file holds no triangles".into()));
    }
    Ok(parts)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn package_urls_resolve_against_the_given_folders_then_the_descriptions_ancestors() {
        let dir = std::env::temp_dir().join(format!("ss-mesh-locate-{}", std::process::id()));
        let pkg = dir.join("share").join("my_robot");
        std::fs::create_dir_all(pkg.join("meshes")).unwrap();
        std::fs::create_dir_all(pkg.join("urdf")).unwrap();
        std::fs::write(pkg.join("meshes/a.stl"), b"solid a\nendsolid a\n").unwrap();
        let no = MeshOptions::default();
        let urdf_folder = pkg.join("urdf");
        let disk = Files::Disk { urdf_folder: Some(&urdf_folder) };
        // From the description's folder up: my_robot is an ancestor.
        assert_eq!(locate("package://my_robot/meshes/a.stl", disk, &no).unwrap(), pkg.join("meshes/a.stl"));
        // Relative to the description, and file:// absolute.
        assert_eq!(locate("../meshes/a.stl", disk, &no).unwrap(), urdf_folder.join("../meshes/a.stl"));
        let abs = format!("file://{}", pkg.join("meshes/a.stl").display());
        assert_eq!(locate(&abs, disk, &no).unwrap(), pkg.join("meshes/a.stl"));
        // From elsewhere: found only through package_paths (the folder holding the package).
        let elsewhere = Files::Disk { urdf_folder: Some(&dir) };
        let err = locate("package://my_robot/meshes/a.stl", elsewhere, &no).unwrap_err();
        let MeshProblem::Missing(m) = err else { panic!("{err:?}") };
        assert!(m.contains("package 'my_robot'") && m.contains("robot.package_paths"), "{m}");
        let with = MeshOptions { package_paths: vec![dir.join("share")], ..Default::default() };
        assert_eq!(locate("package://my_robot/meshes/a.stl", elsewhere, &with).unwrap(), pkg.join("meshes/a.stl"));
        assert!(matches!(locate("package://my_robot", disk, &no), Err(MeshProblem::Bad(_))));
        assert!(matches!(locate("nothing.stl", disk, &no), Err(MeshProblem::Missing(_))));
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
