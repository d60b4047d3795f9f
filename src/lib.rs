#![doc = include_str!("../README.md")]

pub mod presets;

pub use dh_controllers as controllers;
pub use dh_core as core;
pub use dh_plants as plants;
pub use dh_valves as valves;
