//! Whole-system and property tests of the dh framework, one crate with a module per area.

mod plant;
mod robust;
mod valves;
