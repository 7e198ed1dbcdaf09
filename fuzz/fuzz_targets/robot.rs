//! Robot descriptions and the mesh files they name: whatever the bytes, reading them ends in a
//! chain or a typed error: never a panic, a stack overflow (nesting), a hang or memory past
//! libFuzzer's bound (`-rss_limit_mb`, `-malloc_limit_mb`).
//!
//! An input is one byte choosing the mesh's format (STL, OBJ, COLLADA), two bytes of split, then
//! the URDF's text and the mesh file's bytes; the URDF's `MESH` is replaced by the mesh file's
//! name. Seeds: `fuzz/seed_robot.sh` writes the project's URDFs and meshes in that form.
#![no_main]

use std::sync::atomic::{AtomicU64, Ordering};

use libfuzzer_sys::fuzz_target;

static RUNS: AtomicU64 = AtomicU64::new(0);

fuzz_target!(|data: &[u8]| {
    if data.len() < 3 {
        return;
    }
    let ext = ["stl", "obj", "dae"][data[0] as usize % 3];
    let split = (u16::from_le_bytes([data[1], data[2]]) as usize).min(data.len() - 3);
    let (urdf, mesh) = data[3..].split_at(split);
    let dir = std::env::temp_dir().join(format!("stereo-servo-fuzz-robot-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("a temporary folder");
    // A name of its own for every run: the mesh cache keys on the path.
    let k = RUNS.fetch_add(1, Ordering::Relaxed);
    let mesh_name = format!("m{k}.{ext}");
    std::fs::write(dir.join(&mesh_name), mesh).expect("the mesh written");
    let text = String::from_utf8_lossy(urdf).replace("MESH", &mesh_name);
    std::fs::write(dir.join("r.urdf"), text.as_bytes()).expect("the description written");
    let _ = stereo_servo::robot::urdf::load(&dir.join("r.urdf"), 1.0, &Default::default());
    let _ = std::fs::remove_file(dir.join(&mesh_name));
});
