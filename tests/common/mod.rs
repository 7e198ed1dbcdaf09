//! Helpers shared by the integration tests.
#![allow(dead_code)]

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

pub fn rng(seed: u64) -> ChaCha8Rng {
    ChaCha8Rng::seed_from_u64(seed)
}

pub fn uniform(rng: &mut ChaCha8Rng, lo: f64, hi: f64) -> f64 {
    rng.random_range(lo..hi)
}

/// Says that a check was skipped where the run's log keeps it: cargo hides a passing test's
/// stderr, so each skip is also appended to `target/tmp/skipped-checks.txt`, which the test
/// command (`tests/all.sh`) prints after the suite.
pub fn skipped(test: &str, why: &str) {
    eprintln!("skipped: {test}: {why}");
    let path = std::path::Path::new(env!("CARGO_TARGET_TMPDIR")).join("skipped-checks.txt");
    if let Ok(mut f) = std::fs::OpenOptions::new().create(true).append(true).open(path) {
        use std::io::Write;
        let _ = writeln!(f, "{test}: {why}");
    }
}

/// Records a figure the README quotes, as this run measured it: one file per figure in
/// `target/tmp/figures/` holding the number in its shortest exact form. `tests/readme_figures.py`
/// (run by the test command after the suite) formats each as the README quotes it and fails
/// when the README's text no longer says what the tests measure. The test that calls this still
/// asserts the figure within its own tolerance.
pub fn measured(name: &str, value: f64) {
    let dir = std::path::Path::new(env!("CARGO_TARGET_TMPDIR")).join("figures");
    let _ = std::fs::create_dir_all(&dir);
    let _ = std::fs::write(dir.join(name), format!("{value:?}\n"));
}

pub fn data(name: &str) -> std::path::PathBuf {
    std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data").join(name)
}

pub mod gpu;
pub mod servo_sim;
pub mod views;
