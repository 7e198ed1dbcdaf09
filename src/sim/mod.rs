//! The simulation: the only module that knows all the others. It builds the world, renders it,
//! runs vision and control, moves the arm, and records what happened.

pub mod compare;
pub mod driver;
pub mod output;
pub mod plots;
pub mod run;
pub mod scenario;
pub mod sweep;
pub mod world;
