#![doc = include_str!("../README.md")]

pub mod camera;
pub mod render;
pub mod robot;
pub mod servo;
pub mod sim;
pub mod vision;
