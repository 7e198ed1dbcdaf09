//! The simulation: the only module that knows all the others. It builds the world, renders it,
//! runs vision and control, moves the arm, and records what happened.

pub mod body;
pub mod capture;
pub mod compare;
pub mod dataset;
pub mod driver;
pub mod eval;
pub mod jobs;
pub mod output;
pub mod plan;
pub mod plots;
pub mod run;
pub mod scenario;
pub mod staging;
pub mod sweep;
pub mod task;
pub mod track;
pub mod video;
pub mod world;
