#![doc = include_str!("../README.md")]

pub mod presets;

pub use dh_controllers as controllers;
pub use dh_core as core;
pub use dh_plants as plants;
pub use dh_valves as valves;

/// The user documentation's Rust examples, compiled and run as doctests: every ```rust
/// block in `docs/` is code a user can paste.
#[cfg(doctest)]
mod docs {
    #[doc = include_str!("../docs/ARCHITECTURE.md")]
    mod architecture {}
    #[doc = include_str!("../docs/cli.md")]
    mod cli {}
    #[doc = include_str!("../docs/controllers.md")]
    mod controllers {}
    #[doc = include_str!("../docs/PERFORMANCE.md")]
    mod performance {}
    #[doc = include_str!("../docs/plant.md")]
    mod plant {}
    #[doc = include_str!("../docs/robust.md")]
    mod robust {}
    #[doc = include_str!("../docs/scenarios.md")]
    mod scenarios {}
    #[doc = include_str!("../docs/simulation.md")]
    mod simulation {}
}
