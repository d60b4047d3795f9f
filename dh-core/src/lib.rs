//! Core of the dh digital hydraulics framework: the plug-in traits, the physical models
//! shared by plants and controllers (cylinder geometry, the valve flow law), valve tables,
//! errors and unit conversions.
//!
//! Implementations live in the sibling crates: valve codings in `dh-valves`, the cylinder
//! plant in `dh-plants`, estimators, force controllers and outer loops in `dh-controllers`.
//!
//! ```
//! use dh_core::{units, CylinderGeometry, FlowClass};
//!
//! let cylinder = CylinderGeometry::paper();
//! assert!((cylinder.area_a() - 1.2566e-3).abs() < 1e-7);
//!
//! // The paper's miniature valve: 1.3 l/min at 3.5 MPa, exponent 0.53, choking at 0.3.
//! let class = FlowClass::PAPER;
//! let k = class.coefficient_for(units::lpm(1.3), units::mpa(3.5));
//! let q = k * class.unit_flow(units::mpa(10.0), units::mpa(6.5));
//! assert!((units::to_lpm(q) - 1.3).abs() < 1e-9);
//! ```

pub mod control;
pub mod energy;
pub mod error;
pub mod experiments;
pub mod faults;
pub mod fixtures;
pub mod flow;
pub mod geometry;
pub mod metrics;
pub mod ode;
pub mod pid;
pub mod plant;
pub mod pressure_dynamics;
pub mod registry;
pub mod reserved;
pub mod sim;
pub mod trace;
pub mod trajectory;
pub mod units;
pub mod valve;

pub use control::{
    ChamberStep, ControlContext, Diagnostics, Estimator, EstimatorConfig, FilterContext,
    ForceController, ForceControllerConfig, LinearOuterLoop, Measurements, OuterLoop,
    OuterLoopConfig, Prediction, SideCandidates, VelocityFilter, VelocityFilterConfig,
};
pub use energy::{EnergyIntegrals, EnergyMetrics};
pub use error::{DhError, Result, Within};
pub use faults::{
    ConsistentSet, DfcuConditions, DfcuRealisation, FaultHandling, FaultIdentifier,
    FaultIdentifierConfig, FaultKind, FaultMode, FaultOutcome, FaultReport, IdentifiedFault,
    IdentifiedList, IdentifierContext, Suspect, ValveCondition, ValveConditions, ValveFault,
    MAX_CONSISTENT,
};
pub use flow::{orifice_flow, FastPower, FlowClass, FlowLaw};
pub use geometry::{pressure_references, Chamber, ChamberModel, CylinderGeometry};
pub use metrics::{Metrics, MetricsAccumulator, SwitchCounter};
pub use pid::ModifiedPid;
pub use plant::{
    FrictionModel, IntegrationSteps, LoadModel, Plant, PlantConfig, PlantContext, PlantState,
};
pub use pressure_dynamics::{pressure_error_factor, pressure_time_constant};
pub use sim::{RunDiagnostics, RunObserver, RunSettings, Scenario, Simulation};
pub use trace::{Trace, TraceRecord, TraceRow, TraceSink};
pub use trajectory::{QuinticSequence, Reference, Sine, Step, Trajectory};
pub use valve::{
    build_tables, DfcuTable, FourWayValve, Path, PerPath, Valve, ValveCommand, ValveElement,
};
