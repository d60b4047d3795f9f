//! Controllers of the dh framework: one-step-ahead pressure estimators, model-based force
//! controllers (N_cand and exhaustive searches), outer velocity and position loops, the
//! velocity filter, reference trajectories and linear robust analysis with exact delays.
//!
//! Every plug-in is a serialisable description (`#[typetag::serde]`, registered by its
//! `type` tag) whose runtime tables and buffers are built by an explicit `prepare` step;
//! the per-sample methods never allocate.
//!
//! | module | trait | implementations (tag) |
//! |---|---|---|
//! | [`estimators`] | [`Estimator`] | [`Euler`] (`euler`), [`Heun`] (`heun`, eq 4), [`Rk4`] (`rk4`) |
//! | [`force`] | [`ForceController`] | [`NCandSearch`] (`n_cand_search`, eq 7-8), [`ExhaustiveSearch`] (`exhaustive_search`) |
//! | [`outer`] | [`OuterLoop`] | [`VelocityLoop`] (`velocity_p`, eq 20), [`PositionPid`] (`position_pid`, eq 24) |
//! | [`filter`] | [`VelocityFilter`] | [`LeastSquares6`] (`least_squares`, eq 27), [`BackwardDifference`] (`backward_difference`) |
//!
//! Building the paper's force controller and stepping it once:
//!
//! ```
//! use dh_controllers::{ForceController, NCandSearch};
//! use dh_core::{ControlContext, CylinderGeometry, Measurements, ValveCommand};
//!
//! let geometry = CylinderGeometry::paper();
//! let valve = dh_valves::paper_equal_4x16();
//! let ctx = ControlContext { geometry: &geometry, valve: &valve, sample_time: 4e-3 };
//!
//! let mut controller = NCandSearch::paper(); // N_cand = 6, B_hat = 1500 MPa, Heun
//! controller.prepare(&ctx).unwrap();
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

mod bounds;
pub mod estimators;
pub mod filter;
pub mod force;
pub mod linear;
pub mod outer;

pub use dh_core::{Estimator, ForceController, OuterLoop, VelocityFilter};
pub use estimators::{Euler, Heun, Rk4};
pub use filter::{BackwardDifference, LeastSquares6};
pub use force::{pressure_references, ExhaustiveSearch, NCandSearch, MAX_EXHAUSTIVE_COMBINATIONS};
pub use outer::{DerivativeInput, Discretisation, PositionPid, TrajectoryEntry, VelocityLoop};
