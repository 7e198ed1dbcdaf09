//! The renderer for tests: fails with the install hint when no adapter exists, unless the user
//! opts out with STEREO_SERVO_SKIP_GPU_TESTS=1 (then the test returns early and says so).
#![allow(dead_code)]

use stereo_servo::render::{self, Renderer};

pub fn renderer() -> Option<Renderer> {
    // As the binary does: Mesa complains when XDG_RUNTIME_DIR is unset, though off-screen
    // rendering never needs it.
    if std::env::var_os("XDG_RUNTIME_DIR").is_none() {
        std::env::set_var("XDG_RUNTIME_DIR", std::env::temp_dir());
    }
    match render::open(&render::AdapterChoice::from_env()) {
        Ok(gpu) => {
            eprintln!("renderer: {}", gpu.describe());
            Some(Renderer::new(gpu))
        }
        Err(e) if std::env::var("STEREO_SERVO_SKIP_GPU_TESTS").is_ok_and(|v| v == "1") => {
            super::skipped(
                std::thread::current().name().unwrap_or("a rendering test"),
                &format!("no renderer, STEREO_SERVO_SKIP_GPU_TESTS=1 ({e})"),
            );
            None
        }
        Err(e) => panic!("{e}\n(set STEREO_SERVO_SKIP_GPU_TESTS=1 to skip the rendering tests)"),
    }
}
