//! Robustness studies: many trials of one scenario over grids and random draws of its
//! parameters, in parallel on one machine and sharded over many (see `spec` for how trials and
//! seeds are numbered, `exec` for the folder a sweep writes and how it resumes).

pub mod exec;
pub mod report;
pub mod spec;

pub use exec::{merge, run, Options, Outcome, Progress, TrialRecord};
pub use spec::{Shard, Sweep, SweepError, Value};
