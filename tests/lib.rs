//! Whole-system and property tests of the dh framework, one crate with a module per area.

mod benchkit;
mod closed_loop;
mod controllers;
mod energy;
mod faults;
mod plant;
mod robust;
mod valves;
