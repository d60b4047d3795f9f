//! Controllers of the dh framework: one-step-ahead pressure estimators, model-based force
//! controllers (N_cand and exhaustive searches), outer velocity and position loops, the
//! velocity filter, reference trajectories and linear robust analysis with exact delays.
//!
//! Every plug-in has a serialisable description (`...Config`, `#[typetag::serde]`, registered
//! by its `type` tag) whose `build` validates it and returns the runtime that runs per
//! sample; the per-sample methods never allocate.
//!
//! | module | description (tag) -> runtime | paper |
//! |---|---|---|
//! | [`estimators`] | [`EulerConfig`] (`euler`) -> [`Euler`], [`HeunConfig`] (`heun`) -> [`Heun`], [`Rk4Config`] (`rk4`) -> [`Rk4`] | eq 4: Heun |
//! | [`force`] | [`NCandSearchConfig`] (`n_cand_search`) -> [`NCandSearch`], [`ExhaustiveSearchConfig`] (`exhaustive_search`) -> [`ExhaustiveSearch`] | eq 6-8 |
//! | [`outer`] | [`VelocityLoopConfig`] (`velocity_p`) -> [`VelocityLoop`], [`PositionPidConfig`] (`position_pid`) -> [`PositionPid`] | eq 20, 24, 28, 29 |
//! | [`filter`] | [`LeastSquares6Config`] (`least_squares`) -> [`LeastSquares6`], [`BackwardDifferenceConfig`] (`backward_difference`) -> [`BackwardDifference`] | eq 27 |
//! | [`identify`] | [`FlowBalanceConfig`] (`flow_balance`) -> [`FlowBalance`] | (Ersfolk et al. 2018) |
//!
//! [`ModifiedPid`] (eq 24) holds the position loop's gains, shared with [`linear`].
//!
//! Building the paper's force controller and stepping it once:
//!
//! ```
//! use dh_controllers::NCandSearchConfig;
//! use dh_core::{ControlContext, CylinderGeometry, ForceControllerConfig, Measurements, ValveCommand};
//!
//! let geometry = CylinderGeometry::paper();
//! let valve = dh_valves::paper_equal_4x16();
//! let ctx = ControlContext { geometry: &geometry, valve: &valve, sample_time: 4e-3 };
//!
//! // N_cand = 6, B_hat = 1500 MPa, Heun; `build` validates and returns the runtime.
//! let mut controller = NCandSearchConfig::paper().build(&ctx).unwrap();
//!
//! let measurements = Measurements {
//!     time: 0.0,
//!     position: 0.2,
//!     velocity: 0.0,
//!     pressure_a: 4e6,
//!     pressure_b: 5e6,
//!     supply_pressure: 10e6,
//!     tank_pressure: 0.0,
//! };
//! let mut command = ValveCommand::default();
//! controller.step(&measurements, 2000.0, &mut command);
//!
//! // 2 kN asks for more than the present 0.3 kN: fill A and drain B.
//! assert!(command.pa > 0 && command.bt > 0);
//! assert!(controller.prediction().force > geometry.force(4e6, 5e6));
//! ```

/// A parameterless plug-in description: the empty struct `$config` registered under
/// `$tag` as a `$trait`, whose `build(&self, $ctx)` is `$build`. Declared before the
/// modules that use it.
macro_rules! parameterless_config {
    (
        $(#[$meta:meta])* $config:ident: $trait:ident = $tag:literal,
        |$ctx:ident: $ctx_ty:ty| -> $built:ty $build:block
    ) => {
        $(#[$meta])*
        #[derive(
            Debug, Clone, Copy, Default, PartialEq, serde::Serialize, serde::Deserialize,
        )]
        #[serde(deny_unknown_fields)]
        pub struct $config {}

        #[typetag::serde(name = $tag)]
        impl $trait for $config {
            fn build(&self, $ctx: $ctx_ty) -> dh_core::Result<$built> $build
        }
    };
}

pub mod estimators;
pub mod filter;
pub mod force;
pub mod identify;
pub mod linear;
pub mod outer;
pub mod pid;

pub use dh_core::{
    Estimator, EstimatorConfig, ForceController, ForceControllerConfig, OuterLoop, OuterLoopConfig,
    VelocityFilter, VelocityFilterConfig,
};
pub use estimators::{Euler, EulerConfig, Heun, HeunConfig, Rk4, Rk4Config};
pub use filter::{
    BackwardDifference, BackwardDifferenceConfig, LeastSquares6, LeastSquares6Config,
};
pub use force::{
    ExhaustiveSearch, ExhaustiveSearchConfig, NCandSearch, NCandSearchConfig, SearchSettings,
    MAX_EXHAUSTIVE_COMBINATIONS,
};
pub use identify::{FlowBalance, FlowBalanceConfig};
pub use outer::{
    DerivativeInput, Discretisation, PositionPid, PositionPidConfig, TrajectoryEntry, VelocityLoop,
    VelocityLoopConfig,
};
pub use pid::ModifiedPid;

/// Paths the exported macros use; not part of the API.
#[doc(hidden)]
pub mod __private {
    pub use dh_core::{ChamberStep, Estimator, SideCandidates};
}
