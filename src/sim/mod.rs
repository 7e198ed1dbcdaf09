//! The simulation: the only module that knows all the others. It builds the world, renders it,
//! runs vision and control, moves the arm, and records what happened.

pub mod world;
