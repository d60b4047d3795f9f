//! The asymmetric cylinder plant driven by a digital four-way valve (eq 1 of the
//! reference), with hard end stops, a cavitation floor, valve dynamics and sensors.
//!
//! ## Equations
//!
//! State `y = (x, v, pA, pB)`:
//!
//! ```text
//! dx/dt  = v
//! m dv/dt = pA A_A - pB A_B - F_mu(v) - F_load(t, x, v)                      (1c)
//! dpA/dt = B / (A_A x + V0A)          (Q_PA - Q_AT - A_A v)                   (1a)
//! dpB/dt = B / (A_B (x_max - x) + V0B) (Q_PB - Q_BT + A_B v)                  (1b)
//! ```
//!
//! The chamber equations are [`dh_core::ChamberModel::pressure_rate`]; each path's flow is
//! `sum_c C_c(t) unit_flow_c(pX, pY)` over the flow classes of its DFCU
//! ([`dh_core::FlowClass::unit_flow`], eq 2), with the summed coefficients `C_c(t)` of the
//! valves' present openings from [`dh_valves::ValveDynamics`] (delay, then a linear ramp).
//!
//! ## End stops
//!
//! Not in the paper. The stops at x = 0 and x = x_max are inelastic hard stops: the
//! position never leaves `[0, x_max]` (it is clamped after every step); at a stop the
//! velocity into the stop is zeroed (the impact dissipates the kinetic energy), and while
//! the piston rests at a stop a net force pushing into it gives zero acceleration (the stop
//! takes the force); a net force away from it lets the piston leave at once. Inside the
//! right-hand side a piston at a stop moving into it is treated as at rest, so the
//! chambers see no volume change there.
//!
//! ## Cavitation floor
//!
//! A chamber pressure never falls below `cavitation_pressure`: the pressure state is
//! clamped to it after every step, the right-hand side evaluates flows and forces at the
//! clamped pressure, and at the floor a negative pressure rate is set to zero. The volume
//! deficit of a cavitating chamber is not remembered (the vapour collapses as soon as the
//! net flow turns positive), a simple model that keeps the state physical.
//!
//! ## Integration
//!
//! Fixed-step classic RK4 with step `integration_step` (default 25 us). Steps end exactly
//! at the valve break points (the instants a valve starts or ends a motion) and at the end
//! of each [`Plant::advance`] call: each interval between break points is cut into the
//! smallest number of equal steps not longer than `integration_step`, so `advance(1e-3)`
//! with 25 us is 40 RK4 steps when no valve switches inside it. The step size is set by
//! the friction law: eq 25 has a slope of 7e6 N s/m at v = 0, a time constant
//! m / 7e6 = 36 us for 250 kg, which RK4 resolves at 25 us (converged: halving the step
//! changes a 1-s switching run by well under the encoder resolution). A step too long for
//! the friction's steepest slope over the mass (`h c / m` above
//! [`limits::MAX_STEP_FRICTION`]) is refused when the plant is built, naming
//! `integration_step`.
//!
//! ## Sensors
//!
//! [`Plant::sense`] returns the position rounded to the nearest encoder count
//! (`encoder_resolution`, default 0.01 mm; 0 = ideal), the exact chamber pressures (ideal
//! pressure sensors), the supply and tank pressures, and velocity 0 (the velocity
//! filter is the controller side's).
//!
//! ## Reference
//! Linjama, Huova, Huhtala (2016), eq 1, 2 and 25; section 3 for the encoder.

use nalgebra::SVector;
use serde::{Deserialize, Serialize};

use dh_core::error::{check_finite, check_non_negative, check_positive, DhError, Number, Result};
use dh_core::{
    build_tables, pressure_references, Chamber, CylinderGeometry, FlowLaw, FrictionModel,
    LoadModel, Plant, PlantConfig, PlantContext, Within,
};
use dh_valves::dynamics::ValveDynamics;

use crate::friction::PaperFriction;
use crate::load::ConstantLoad;

pub mod limits;
mod model;
mod plant;
#[cfg(test)]
mod tests;

use limits::{CylinderLimits, MAX_PRESSURE};
use model::{Model, Powers};
pub use plant::Cylinder;

/// The cylinder state `(x, v, pA, pB)` in m, m/s, Pa, Pa.
pub type State = SVector<f64, 4>;

/// Index of the position in a [`State`].
pub const POSITION: usize = 0;
/// Index of the velocity in a [`State`].
pub const VELOCITY: usize = 1;
/// Index of the chamber A pressure in a [`State`].
pub const PRESSURE_A: usize = 2;
/// Index of the chamber B pressure in a [`State`].
pub const PRESSURE_B: usize = 3;

/// Default RK4 step (s): converged for the paper's friction law (see the module doc).
pub const DEFAULT_INTEGRATION_STEP: f64 = 25e-6;
/// Default encoder resolution (m): 0.01 mm, the paper's.
pub const DEFAULT_ENCODER_RESOLUTION: f64 = 1e-5;

/// An asymmetric cylinder moving a mass, driven by a digital four-way valve (eq 1).
///
/// The description: the physical parameters. The geometry and the valves come from the
/// [`PlantContext`] it is built against; [`build`](PlantConfig::build) returns the running
/// [`Cylinder`]. Every field has a default (the paper's 250 kg case), so a scenario may
/// give only what differs:
///
/// ```toml
/// type = "cylinder"
/// mass = 500.0
/// bulk_modulus = 7.0e8
/// [friction]
/// type = "paper"
/// [load]
/// type = "constant"
/// force = 0.0
/// ```
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct CylinderConfig {
    /// Moving mass (kg), > 0. Paper: 250 and 500.
    pub mass: f64,
    /// True bulk modulus of the oil `B` (Pa), > 0. Paper: 1.2e9 nominal, 7e8 lowest.
    pub bulk_modulus: f64,
    /// Supply pressure `pP` (Pa), > tank pressure. Paper: 1e7.
    pub supply_pressure: f64,
    /// Tank pressure `pT` (Pa). Paper: 0.
    pub tank_pressure: f64,
    /// Initial piston position (m), in [0, stroke]. Paper: 0.2.
    pub initial_position: f64,
    /// Initial piston velocity (m/s). Paper: 0. Must be 0 when `blocked`.
    pub initial_velocity: f64,
    /// Initial chamber A pressure (Pa), >= `cavitation_pressure`. Default: the
    /// force-balanced pair of eq 6 with F = 0, `pA = (pP + pT) A_B / (A_A + A_B)`
    /// (4.286 MPa for the paper).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub initial_pressure_a: Option<f64>,
    /// Initial chamber B pressure (Pa), >= `cavitation_pressure`. Default:
    /// `pB = (pP + pT) A_A / (A_A + A_B)` (5.714 MPa for the paper).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub initial_pressure_b: Option<f64>,
    /// Fixed RK4 step (s), > 0. Default 25e-6: the friction slope of 7e6 N s/m at v = 0
    /// needs steps well under 100 us (our estimate, `docs/model.md`); 25 us is converged.
    pub integration_step: f64,
    /// Encoder resolution (m), >= 0; the position reading is rounded to the nearest count,
    /// 0 reads the exact position. Paper: 1e-5 (0.01 mm).
    pub encoder_resolution: f64,
    /// Chamber pressure floor (Pa), <= tank pressure: the pressure states are clamped here
    /// and not allowed to be pushed below it. Default 0.
    pub cavitation_pressure: f64,
    /// Holds the piston still at `initial_position` (for pressure-dynamics tests).
    /// Default false.
    pub blocked: bool,
    /// Friction force model. Default: the paper's eq 25 ([`PaperFriction`]).
    pub friction: Box<dyn FrictionModel>,
    /// External load model. Default: zero force ([`ConstantLoad`]).
    pub load: Box<dyn LoadModel>,
    /// How the valves' flow law takes its fractional power: `"exact"` (default, the libm
    /// `pow`, the reference results) or `"fast"` (opt-in: within a relative error of 1e-15
    /// of it per flow, [`dh_core::FastPower`], a faster run whose results differ slightly).
    pub flow_law: FlowLaw,
}

impl CylinderConfig {
    /// The paper's plant with moving mass `mass` (kg; the paper uses 250 and 500): 1.2 GPa
    /// oil, 10 MPa supply, tank at 0, starting at rest at x = 0.2 m with the force-balanced
    /// pressures, eq 25 friction, no load, RK4 at 25 us, a 0.01 mm encoder.
    pub fn paper(mass: f64) -> Self {
        Self {
            mass,
            bulk_modulus: 1.2e9,
            supply_pressure: 1e7,
            tank_pressure: 0.0,
            initial_position: 0.2,
            initial_velocity: 0.0,
            initial_pressure_a: None,
            initial_pressure_b: None,
            integration_step: DEFAULT_INTEGRATION_STEP,
            encoder_resolution: DEFAULT_ENCODER_RESOLUTION,
            cavitation_pressure: 0.0,
            blocked: false,
            friction: Box::new(PaperFriction::paper()),
            load: Box::new(ConstantLoad::default()),
            flow_law: FlowLaw::Exact,
        }
    }

    /// The initial chamber pressures (Pa) for `geometry`: the configured ones, or the
    /// force-balanced pair of eq 6 with F = 0 (equal pressure drops P -> A and B -> T).
    pub fn initial_pressures(&self, geometry: &CylinderGeometry) -> (f64, f64) {
        let (pa, pb) = pressure_references(
            0.0,
            self.supply_pressure,
            self.tank_pressure,
            geometry.area_a(),
            geometry.area_b(),
        );
        (
            self.initial_pressure_a.unwrap_or(pa),
            self.initial_pressure_b.unwrap_or(pb),
        )
    }

    /// Checks every parameter against `geometry`; errors name the fields (`mass`).
    pub fn validate(&self, geometry: &CylinderGeometry) -> Result<()> {
        geometry.validate().within("cylinder")?;
        check_positive("mass", self.mass)?;
        check_positive("bulk_modulus", self.bulk_modulus)?;
        for (field, p) in [
            ("supply_pressure", self.supply_pressure),
            ("tank_pressure", self.tank_pressure),
            ("cavitation_pressure", self.cavitation_pressure),
        ] {
            check_pressure(field, p)?;
        }
        if self.supply_pressure <= self.tank_pressure {
            return Err(DhError::InvalidParameter {
                field: "supply_pressure".to_owned(),
                value: self.supply_pressure,
                reason: format!("must exceed tank_pressure = {}", Number(self.tank_pressure)),
            });
        }
        if self.cavitation_pressure > self.tank_pressure {
            return Err(DhError::InvalidParameter {
                field: "cavitation_pressure".to_owned(),
                value: self.cavitation_pressure,
                reason: format!(
                    "must not exceed tank_pressure = {}",
                    Number(self.tank_pressure)
                ),
            });
        }
        let x0 = self.initial_position;
        if !(x0.is_finite() && (0.0..=geometry.stroke).contains(&x0)) {
            return Err(DhError::InvalidParameter {
                field: "initial_position".to_owned(),
                value: x0,
                reason: format!("must lie in [0, stroke = {}]", Number(geometry.stroke)),
            });
        }
        check_finite("initial_velocity", self.initial_velocity)?;
        if self.blocked && self.initial_velocity != 0.0 {
            return Err(DhError::InvalidParameter {
                field: "initial_velocity".to_owned(),
                value: self.initial_velocity,
                reason: "must be 0 when blocked is set".to_owned(),
            });
        }
        for (field, p) in [
            ("initial_pressure_a", self.initial_pressure_a),
            ("initial_pressure_b", self.initial_pressure_b),
        ] {
            if let Some(p) = p {
                if !(p.is_finite() && p >= self.cavitation_pressure && p <= self.supply_pressure) {
                    return Err(DhError::InvalidParameter {
                        field: field.to_owned(),
                        value: p,
                        reason: format!(
                            "must lie in [cavitation_pressure, supply_pressure] = [{}, {}]: \
                             a chamber starts neither below the floor nor above the supply",
                            Number(self.cavitation_pressure),
                            Number(self.supply_pressure)
                        ),
                    });
                }
            }
        }
        check_positive("integration_step", self.integration_step)?;
        check_non_negative("encoder_resolution", self.encoder_resolution)?;
        self.friction.validate().within("friction")?;
        self.load.validate().within("load")
    }
}

/// Checks a configured pressure: finite and at most [`MAX_PRESSURE`] in magnitude.
fn check_pressure(field: &str, p: f64) -> Result<()> {
    if p.is_finite() && p.abs() <= MAX_PRESSURE {
        return Ok(());
    }
    Err(DhError::InvalidParameter {
        field: field.to_owned(),
        value: p,
        reason: format!(
            "must be finite and at most {} Pa (1 GPa) in magnitude, about ten times the \
             highest supply pressures of industrial hydraulics",
            Number(MAX_PRESSURE)
        ),
    })
}

impl Default for CylinderConfig {
    /// The paper's 250 kg plant, [`CylinderConfig::paper`]`(250.0)`.
    fn default() -> Self {
        Self::paper(250.0)
    }
}

#[typetag::serde(name = "cylinder")]
impl PlantConfig for CylinderConfig {
    fn build(&self, ctx: &PlantContext<'_>) -> Result<Box<dyn Plant>> {
        Ok(Box::new(self.build_plant(ctx)?))
    }
}

impl CylinderConfig {
    /// Validates the description and builds the plant at t = 0, every valve closed.
    pub fn build_plant(&self, ctx: &PlantContext<'_>) -> Result<Cylinder> {
        let geometry = *ctx.geometry;
        self.validate(&geometry)?;
        let tables = build_tables(ctx.valve).within("valve")?;
        let limits = CylinderLimits::of(self, &geometry, &tables);
        limits.check(self, &geometry)?;
        let (pa, pb) = self.initial_pressures(&geometry);
        let floor = self.cavitation_pressure;
        let model = Model {
            geometry,
            chamber_a: geometry.chamber(Chamber::A),
            chamber_b: geometry.chamber(Chamber::B),
            area_a: geometry.area_a(),
            area_b: geometry.area_b(),
            stroke: geometry.stroke,
            inverse_mass: 1.0 / self.mass,
            bulk_modulus: self.bulk_modulus,
            inverse_bulk_modulus: 1.0 / self.bulk_modulus,
            supply: self.supply_pressure,
            tank: self.tank_pressure,
            floor,
            blocked: self.blocked,
            step: self.integration_step,
            encoder: self.encoder_resolution,
            run_pressure: limits.run_pressure_pa,
            span_acceleration: limits.force_n / self.mass,
            pressure_rate: limits.max_pressure_rate_per_s,
            omega_squared: limits.omega_squared_per_s2,
            span: self.supply_pressure - floor,
        };
        let mut state = State::new(
            self.initial_position,
            self.initial_velocity,
            pa.max(floor),
            pb.max(floor),
        );
        model.constrain(&mut state, self.initial_position);
        Ok(Cylinder {
            model,
            friction: self.friction.clone(),
            load: self.load.clone(),
            valves: ValveDynamics::with_flow_law(&tables, self.flow_law),
            state,
            time: 0.0,
            steps: 0,
            energy: Powers::zeros(),
            sticks: 0,
            half_mass: 0.5 * self.mass,
            initial_velocity: state[VELOCITY],
            end_stop_loss: 0.0,
            friction_hold_loss: 0.0,
        })
    }
}
