//! Plant-side plug-in traits: [`PlantConfig`] (the description) and [`Plant`] (the
//! runtime it builds), and the stateless models [`FrictionModel`] and [`LoadModel`].

use std::fmt::Debug;

use serde::{Deserialize, Serialize};

use crate::control::Measurements;
use crate::energy::EnergyIntegrals;
use crate::error::Result;
use crate::faults::ValveFault;
use crate::geometry::CylinderGeometry;
use crate::valve::{FourWayValve, PerPath, ValveCommand};

/// What a plant is built against: the geometry and valves it shares with the controller.
#[derive(Debug, Clone, Copy)]
pub struct PlantContext<'a> {
    /// The cylinder.
    pub geometry: &'a CylinderGeometry,
    /// The four-way valve description.
    pub valve: &'a FourWayValve,
}

/// The true physical state of a plant, for traces and metrics. SI units.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct PlantState {
    /// Simulated time (s).
    pub time: f64,
    /// Piston position (m), in [0, stroke].
    pub position: f64,
    /// Piston velocity (m/s).
    pub velocity: f64,
    /// Chamber A pressure (Pa).
    pub pressure_a: f64,
    /// Chamber B pressure (Pa).
    pub pressure_b: f64,
    /// Hydraulic force `pA A_A - pB A_B` (N).
    pub force: f64,
    /// Opening of each DFCU as a fraction of its full flow coefficient (0 ... 1).
    pub opening: PerPath<f64>,
}

/// The description of a plant, as a scenario file holds it (`[plant] type = "cylinder"`).
#[typetag::serde(tag = "type")]
pub trait PlantConfig: dyn_clone::DynClone + Send + Sync + Debug {
    /// Validates the description and builds the plant in its initial state at t = 0 with
    /// every valve closed. Errors name the description's own fields (`mass`).
    fn build(&self, ctx: &PlantContext<'_>) -> Result<Box<dyn Plant>>;
}

dyn_clone::clone_trait_object!(PlantConfig);

/// A physical system driven by valve commands (the runtime built by a [`PlantConfig`]).
pub trait Plant: dyn_clone::DynClone + Send + Sync + Debug {
    /// Issues a new valve command at the current time; the valves follow it through their
    /// own dynamics (delay, then a ramp).
    fn command(&mut self, command: &ValveCommand);

    /// Integrates the plant over `duration` seconds. A non-finite state stops it with an
    /// error saying when and which state.
    fn advance(&mut self, duration: f64) -> Result<()>;

    /// The true state now.
    fn state(&self) -> PlantState;

    /// The sensors' readings now (quantised position, pressures). The velocity field is
    /// left at zero: velocity comes from a [`crate::VelocityFilter`].
    fn sense(&self) -> Measurements;

    /// Named numbers about the plant's work so far (e.g. `integration_steps`), reported
    /// under `diagnostics.plant`. The default reports nothing.
    fn diagnostics(&self) -> crate::control::Diagnostics {
        Vec::new()
    }

    /// Makes one valve faulty from now on ([`crate::faults`]: stuck closed or open,
    /// degraded, slow); the simulator calls it at the fault's onset, with the fault
    /// validated against the valve. The default refuses: a plant that does not model
    /// valve faults (the simulator asks once when the run is built, so a scenario with
    /// faults and such a plant is refused before it runs).
    fn apply_fault(&mut self, fault: &ValveFault) -> Result<()> {
        let _ = fault;
        Err(crate::DhError::InvalidConfig {
            field: String::new(),
            reason: "this plant does not model valve faults".to_owned(),
        })
    }

    /// The energy account since the plant was built, integrated at the plant's own rate
    /// ([`EnergyIntegrals`]; `metrics.energy` of a run). The default: `None`, a plant that
    /// keeps no account.
    fn energy(&self) -> Option<EnergyIntegrals> {
        None
    }

    /// The integration steps one [`advance`](Self::advance)`(duration)` takes when no valve
    /// switches inside it, for the work limit a run is checked against before it starts
    /// ([`crate::sim::MAX_INTEGRATION_STEPS`]). The default is one step per call.
    fn integration_steps(&self, duration: f64) -> IntegrationSteps {
        let _ = duration;
        IntegrationSteps {
            steps: 1,
            field: "",
        }
    }
}

/// What [`Plant::integration_steps`] reports: the work of one [`Plant::advance`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct IntegrationSteps {
    /// Integration steps per call (saturating).
    pub steps: u64,
    /// The plant's own field that sets the step (`integration_step`), named in the error
    /// of a run that would take too many; empty if it has none.
    pub field: &'static str,
}

dyn_clone::clone_trait_object!(Plant);

/// Friction force of the piston and its seals as a function of velocity.
#[typetag::serde(tag = "type")]
pub trait FrictionModel: dyn_clone::DynClone + Send + Sync + Debug {
    /// Validates the parameters; errors name the model's own fields.
    fn validate(&self) -> Result<()>;

    /// Friction force (N) at velocity `v` (m/s), opposing the motion: of the sign of `v`
    /// (`F(v) v >= 0`; it enters eq 1c as `- F_mu`), finite for every finite `v`.
    fn force(&self, v: f64) -> f64;
}

dyn_clone::clone_trait_object!(FrictionModel);

/// External load force on the piston rod.
///
/// dh's cylinder plant checks at build that the force at `t = 0` and rest, at `x = 0`, the
/// initial position and the stroke, is finite and at most 100 times the largest force the
/// cylinder can exert (`MAX_LOAD_FACTOR` in `dh_plants::cylinder::limits`). Other times and
/// speeds it cannot check: a load that grows beyond that later (a time-varying plug-in)
/// stops the run with [`DhError::StateOutOfBounds`](crate::DhError::StateOutOfBounds) or
/// a non-finite state when it drives the piston or the pressures beyond their limits.
#[typetag::serde(tag = "type")]
pub trait LoadModel: dyn_clone::DynClone + Send + Sync + Debug {
    /// Validates the parameters; errors name the model's own fields.
    fn validate(&self) -> Result<()>;

    /// Load force (N) at time `t`, position `x` and velocity `v`; positive opposes
    /// extension (it enters eq 1c as `- F_load`).
    fn force(&self, t: f64, x: f64, v: f64) -> f64;

    /// The force (N) if it is the same at every time, position and velocity, else `None`
    /// (the default). A plant may then use this value instead of calling
    /// [`force`](Self::force) at every evaluation (dh's cylinder plant does), so it must
    /// be exactly what `force` returns for every argument.
    fn constant_force(&self) -> Option<f64> {
        None
    }
}

dyn_clone::clone_trait_object!(LoadModel);
