//! The closed loop, and nothing else: the world a scenario describes, the plan fixed for a run
//! (the arm's start, the goal image, the rigs), the arm or free rig that moves, the capture of
//! the cameras' images, the task's phases and the step that wires them. What a run records is in
//! [`crate::record`]; the jobs that run it and write folders are in [`crate::jobs`].

pub mod body;
pub mod capture;
mod closing;
pub mod clutter;
mod error;
pub mod event;
pub mod given;
pub mod plan;
pub mod run;
pub mod task;
pub mod world;

pub use error::SimError;
pub use event::Event;
pub use run::{FrameSink, Simulator, Snapshot, StepRecord};
pub use task::{Phase, RunOutcome, TaskResult};
