#![doc = include_str!("../README.md")]
// A panic in the library is a bug: each `unwrap`/`expect` left says, in an `expect` attribute
// beside it, why it cannot fail.
#![cfg_attr(not(test), warn(clippy::unwrap_used, clippy::expect_used))]

pub mod camera;
pub mod files;
pub mod jobs;
pub mod mesh;
pub mod record;
pub mod render;
pub mod robot;
pub mod scenario;
pub mod servo;
pub mod setting;
pub mod sim;
pub mod vision;

pub use jobs::JobError;
pub use scenario::{Scenario, ScenarioError};
pub use setting::InvalidSetting;
pub use sim::{Phase, SimError, Simulator, StepRecord};

/// An I/O error as a user should read it: a full disk (or an exhausted quota, or a file over the
/// file system's size limit) says so, and how to go on, instead of only the system's words.
pub fn io_message(e: &std::io::Error) -> String {
    use std::io::ErrorKind::{FileTooLarge, QuotaExceeded, StorageFull};
    match e.kind() {
        StorageFull | QuotaExceeded => {
            format!("the disk is full ({e}): free some space, or write to another disk, and run again")
        }
        FileTooLarge => {
            format!("the file is larger than its file system allows ({e}): write to another disk")
        }
        _ => e.to_string(),
    }
}

/// Why `name` cannot name an output folder (`out/<name>-NNN`), if it cannot: a name from a file
/// must never make a path outside the output folder, so it is one plain path component of
/// letters, digits, `-`, `_` and `.`, not starting with `.`, at most 100 characters.
pub fn folder_name_problem(name: &str) -> Option<String> {
    let ok = |c: char| c.is_ascii_alphanumeric() || matches!(c, '-' | '_' | '.');
    if name.is_empty() {
        Some("is empty".into())
    } else if name.len() > 100 {
        Some(format!("is {} characters long; at most 100", name.len()))
    } else if name.starts_with('.') {
        Some("starts with '.'".into())
    } else {
        name.chars().find(|&c| !ok(c)).map(|c| format!("holds {c:?}"))
    }
}
