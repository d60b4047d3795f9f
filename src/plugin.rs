//! Everything a plug-in author imports: the plug-in traits (descriptions and runtimes), the
//! contexts and data they exchange, the error type with its context helper, the checks that
//! build its errors (`check_positive`, `check_at_least_one`, ... of `dh::core::error`) and
//! [`Number`] for a value in a message of one's own, the search building blocks, and the crates the registration macros need, at the versions dh uses.
//!
//! ```
//! use dh::plugin::*;
//!
//! /// A load that pushes back in proportion to the speed, as a third-party plug-in.
//! #[derive(Debug, Clone, Serialize, Deserialize)]
//! #[serde(deny_unknown_fields)]
//! struct Damper {
//!     /// Damping coefficient (N s/m, >= 0).
//!     coefficient: f64,
//! }
//!
//! #[typetag::serde(name = "doc_damper")]
//! impl LoadModel for Damper {
//!     fn validate(&self) -> Result<()> {
//!         check_non_negative("coefficient", self.coefficient)
//!     }
//!     fn force(&self, _t: f64, _x: f64, v: f64) -> f64 {
//!         self.coefficient * v
//!     }
//! }
//!
//! let load: Box<dyn LoadModel> = toml::from_str("type = \"doc_damper\"\ncoefficient = 5.0").unwrap();
//! assert_eq!(load.force(0.0, 0.2, 0.1), 0.5);
//! let e = Damper { coefficient: -1.0 }.validate().within("plant.load").unwrap_err();
//! assert!(e.to_string().contains("`plant.load.coefficient`"));
//!
//! // The other plug-in kinds' contexts and data are here too, e.g. a fault identifier's.
//! fn _identifier(_: &dyn FaultIdentifierConfig, _: &IdentifierContext<'_>) {}
//! fn _conditions(_: &ValveConditions, _: &[IdentifiedFault], _: &ValveFault, _: FlowClass) {}
//! ```
//!
//! ## Linking
//!
//! typetag registers a plug-in when its crate is linked into the binary, and the linker
//! drops a crate that no code references. A binary that only reads scenario files (a
//! `dh`-like binary on `dh_cli::run()`) must therefore name the plug-in crate once, e.g.
//! `use my_plugins as _;` in `main.rs`, or call a function of it (a `pub fn link() {}` is
//! the usual idiom). [`check_registry`] (which `dh_cli::run()` calls at startup) refuses a
//! tag that two linked crates register. See `docs/plugins.md`.

pub use dh_controllers::force::{
    pair_cost, ExactPairSearch, SearchCore, SearchSettings, SideSelection,
};
pub use dh_controllers::forward_estimator_fast_path;
pub use dh_core::error::{
    check_at_least_one, check_at_most, check_at_most_of, check_finite, check_non_negative,
    check_positive, check_range, Number,
};
pub use dh_core::{
    Chamber, ChamberModel, ChamberStep, ControlContext, CylinderGeometry, DfcuConditions,
    DfcuTable, DhError, Diagnostics, EnergyIntegrals, Estimator, EstimatorConfig, FaultIdentifier,
    FaultIdentifierConfig, FaultKind, FilterContext, FlowClass, ForceController,
    ForceControllerConfig, FourWayValve, FrictionModel, IdentifiedFault, IdentifierContext,
    IntegrationSteps, LinearOuterLoop, LoadModel, Measurements, ModifiedPid, OuterLoop,
    OuterLoopConfig, Path, PerPath, Plant, PlantConfig, PlantContext, PlantState, Prediction,
    Reference, Result, SideCandidates, Trajectory, Valve, ValveCommand, ValveCondition,
    ValveConditions, ValveElement, ValveFault, VelocityFilter, VelocityFilterConfig, Within,
};

pub use dyn_clone;
pub use serde;
pub use serde::{Deserialize, Serialize};
pub use typetag;

/// Checks typetag's registry of every plug-in trait: an error names a tag that two linked
/// crates register (and, for one of dh's own tags, the dh crate that registers it).
pub fn check_registry() -> Result<()> {
    dh_core::registry::check()
}
