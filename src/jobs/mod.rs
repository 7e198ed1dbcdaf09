//! The jobs the command line runs, one file a command, as library calls that write the same
//! folders: [`run()`] (`log.csv`, `summary.json`, `plots/`, `frames/`; also the render command),
//! [`compare()`] (the controllers side by side), [`sweep()`] and [`merge()`] (robustness studies),
//! and [`eval`] (a detector scored against a dataset). Each is built on [`simulate()`], one
//! scenario run to its end in memory. The command line and the Python package both call these,
//! so that what one writes the other writes too. Folders are written whole
//! ([`staging::StagedDir`]): never over what a user has unless `force`, never two writers at once.

pub mod compare;
pub mod eval;
mod merge;
mod run;
mod simulate;
pub mod staging;
pub mod sweep;

pub use compare::{compare, CONFIGURATIONS};
pub use merge::merge;
pub use run::{run, FRAMES_WARNING_BYTES};
pub use simulate::{simulate, write_outputs, write_plots, write_summary, Batch, Finished, SimulateOptions};
pub use sweep::{sweep, SweepRun};

mod job;

pub use job::{is_empty_dir, numbered_dir, remedy, Hooks, JobError, Kept, Outputs, ProgressHook, Remedy, Warning};
pub use staging::overlaps;
