#![doc = include_str!("../README.md")]
// `!(x > 0.0)` is written on purpose throughout: unlike `x <= 0.0` it also rejects NaN.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

pub mod camera;
pub mod render;
pub mod robot;
pub mod servo;
pub mod sim;
pub mod vision;
