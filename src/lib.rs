#![doc = include_str!("../README.md")]

pub mod benchkit;
pub mod plugin;
pub mod presets;
#[cfg(feature = "testkit")]
pub mod testkit;

pub use dh_controllers as controllers;
pub use dh_core as core;
pub use dh_plants as plants;
pub use dh_valves as valves;

/// The Markdown documents of `docs/`, compiled as doctests so that their Rust examples stay
/// correct (`cargo test --doc -p dh`); every other block in them is marked `text`, `sh` or
/// `toml`.
#[cfg(doctest)]
mod docs {
    #[doc = include_str!("../docs/ARCHITECTURE.md")]
    struct Architecture;
    #[doc = include_str!("../docs/PERFORMANCE.md")]
    struct Performance;
    #[doc = include_str!("../docs/cli.md")]
    struct Cli;
    #[doc = include_str!("../docs/controllers.md")]
    struct Controllers;
    #[doc = include_str!("../docs/faults.md")]
    struct Faults;
    #[doc = include_str!("../docs/model.md")]
    struct Model;
    #[doc = include_str!("../docs/plant.md")]
    struct Plant;
    #[doc = include_str!("../docs/plugins.md")]
    struct Plugins;
    #[doc = include_str!("../docs/robust.md")]
    struct Robust;
    #[doc = include_str!("../docs/scenarios.md")]
    struct Scenarios;
    #[doc = include_str!("../docs/simulation.md")]
    struct Simulation;
    // Its conformance-kit examples need the kit.
    #[cfg(feature = "testkit")]
    #[doc = include_str!("../docs/testing.md")]
    struct Testing;
}
