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
//! changes a 1-s switching run by well under the encoder resolution).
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

use dh_core::error::{check_finite, check_non_negative, check_positive, DhError, Result};
use dh_core::{
    build_tables, Chamber, ChamberModel, CylinderGeometry, FrictionModel, LoadModel, Measurements,
    Path, PerPath, Plant, PlantContext, PlantState, ValveCommand,
};
use dh_valves::dynamics::{ValveDynamics, TIME_EPSILON};

use crate::friction::PaperFriction;
use crate::load::ConstantLoad;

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
/// The geometry and the valves come from the [`PlantContext`] at
/// [`prepare`](Plant::prepare); this struct holds the physical parameters. Every field has
/// a default (the paper's 250 kg case), so a scenario may give only what differs:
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
pub struct Cylinder {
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
    /// Tables, valve dynamics and state, filled by `prepare`.
    #[serde(skip)]
    runtime: Option<Box<Runtime>>,
}

/// The precomputed constants of the right-hand side.
#[derive(Debug, Clone, Copy)]
struct Model {
    geometry: CylinderGeometry,
    chamber_a: ChamberModel,
    chamber_b: ChamberModel,
    area_a: f64,
    area_b: f64,
    stroke: f64,
    inverse_mass: f64,
    bulk_modulus: f64,
    supply: f64,
    tank: f64,
    floor: f64,
    blocked: bool,
    step: f64,
    encoder: f64,
}

/// Everything `prepare` builds.
#[derive(Debug, Clone)]
struct Runtime {
    model: Model,
    valves: ValveDynamics,
    state: State,
    time: f64,
    /// RK4 steps taken since `prepare`.
    steps: u64,
}

impl Cylinder {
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
            runtime: None,
        }
    }

    /// The initial chamber pressures (Pa) for `geometry`: the configured ones, or the
    /// force-balanced pair of eq 6 with F = 0 (equal pressure drops P -> A and B -> T).
    pub fn initial_pressures(&self, geometry: &CylinderGeometry) -> (f64, f64) {
        let (aa, ab) = (geometry.area_a(), geometry.area_b());
        let sum = self.supply_pressure + self.tank_pressure;
        let pa = self.initial_pressure_a.unwrap_or(sum * ab / (aa + ab));
        let pb = self.initial_pressure_b.unwrap_or(sum * aa / (aa + ab));
        (pa, pb)
    }

    /// Whether [`prepare`](Plant::prepare) has succeeded.
    pub fn is_prepared(&self) -> bool {
        self.runtime.is_some()
    }

    /// Simulated time (s); 0 before `prepare`.
    pub fn time(&self) -> f64 {
        self.runtime.as_ref().map_or(0.0, |r| r.time)
    }

    /// The state vector `(x, v, pA, pB)`, if prepared.
    pub fn state_vector(&self) -> Option<State> {
        self.runtime.as_ref().map(|r| r.state)
    }

    /// The time derivative of the state now (eq 1 with the end-stop and cavitation rules),
    /// if prepared.
    pub fn derivative(&self) -> Option<State> {
        self.runtime.as_ref().map(|r| {
            rhs(
                &r.model,
                &r.valves,
                self.friction.as_ref(),
                self.load.as_ref(),
                r.time,
                &r.state,
            )
        })
    }

    /// Number of RK4 steps taken since `prepare` (0 before).
    pub fn step_count(&self) -> u64 {
        self.runtime.as_ref().map_or(0, |r| r.steps)
    }

    /// The valve dynamics (present openings, pending commands), if prepared.
    pub fn valves(&self) -> Option<&ValveDynamics> {
        self.runtime.as_ref().map(|r| &r.valves)
    }

    fn validate(&self, geometry: &CylinderGeometry) -> Result<()> {
        geometry.validate("geometry")?;
        check_positive("plant.mass", self.mass)?;
        check_positive("plant.bulk_modulus", self.bulk_modulus)?;
        check_finite("plant.supply_pressure", self.supply_pressure)?;
        check_finite("plant.tank_pressure", self.tank_pressure)?;
        if self.supply_pressure <= self.tank_pressure {
            return Err(DhError::InvalidParameter {
                field: "plant.supply_pressure".to_owned(),
                value: self.supply_pressure,
                reason: format!("must exceed plant.tank_pressure = {}", self.tank_pressure),
            });
        }
        check_finite("plant.cavitation_pressure", self.cavitation_pressure)?;
        if self.cavitation_pressure > self.tank_pressure {
            return Err(DhError::InvalidParameter {
                field: "plant.cavitation_pressure".to_owned(),
                value: self.cavitation_pressure,
                reason: format!(
                    "must not exceed plant.tank_pressure = {}",
                    self.tank_pressure
                ),
            });
        }
        let x0 = self.initial_position;
        if !(x0.is_finite() && (0.0..=geometry.stroke).contains(&x0)) {
            return Err(DhError::InvalidParameter {
                field: "plant.initial_position".to_owned(),
                value: x0,
                reason: format!("must lie in [0, stroke = {}]", geometry.stroke),
            });
        }
        check_finite("plant.initial_velocity", self.initial_velocity)?;
        if self.blocked && self.initial_velocity != 0.0 {
            return Err(DhError::InvalidParameter {
                field: "plant.initial_velocity".to_owned(),
                value: self.initial_velocity,
                reason: "must be 0 when plant.blocked is set".to_owned(),
            });
        }
        for (field, p) in [
            ("plant.initial_pressure_a", self.initial_pressure_a),
            ("plant.initial_pressure_b", self.initial_pressure_b),
        ] {
            if let Some(p) = p {
                if !(p.is_finite() && p >= self.cavitation_pressure) {
                    return Err(DhError::InvalidParameter {
                        field: field.to_owned(),
                        value: p,
                        reason: format!(
                            "must be finite and >= plant.cavitation_pressure = {}",
                            self.cavitation_pressure
                        ),
                    });
                }
            }
        }
        check_positive("plant.integration_step", self.integration_step)?;
        check_non_negative("plant.encoder_resolution", self.encoder_resolution)?;
        self.friction.validate("plant.friction")?;
        self.load.validate("plant.load")
    }
}

impl Default for Cylinder {
    /// The paper's 250 kg plant, [`Cylinder::paper`]`(250.0)`.
    fn default() -> Self {
        Self::paper(250.0)
    }
}

/// The right-hand side of eq 1 with the end-stop and cavitation rules. The hot path:
/// no allocation, one flow-law evaluation per class per open path.
#[inline(always)]
fn rhs(
    m: &Model,
    valves: &ValveDynamics,
    friction: &dyn FrictionModel,
    load: &dyn LoadModel,
    t: f64,
    y: &State,
) -> State {
    let x = y[POSITION];
    let pa = y[PRESSURE_A].max(m.floor);
    let pb = y[PRESSURE_B].max(m.floor);
    let at_low = x <= 0.0 && y[VELOCITY] <= 0.0;
    let at_high = x >= m.stroke && y[VELOCITY] >= 0.0;
    let v = if m.blocked || at_low || at_high {
        0.0
    } else {
        y[VELOCITY]
    };
    let q_a = valves.flow(Path::PA, t, m.supply, pa) - valves.flow(Path::AT, t, pa, m.tank);
    let q_b = valves.flow(Path::PB, t, m.supply, pb) - valves.flow(Path::BT, t, pb, m.tank);
    let mut dpa = m.chamber_a.pressure_rate(m.bulk_modulus, q_a, x, v);
    let mut dpb = m.chamber_b.pressure_rate(m.bulk_modulus, q_b, x, v);
    if pa <= m.floor && dpa < 0.0 {
        dpa = 0.0;
    }
    if pb <= m.floor && dpb < 0.0 {
        dpb = 0.0;
    }
    let acceleration = if m.blocked {
        0.0
    } else {
        let force = pa * m.area_a - pb * m.area_b - friction.force(v) - load.force(t, x, v);
        let a = force * m.inverse_mass;
        if (at_low && a < 0.0) || (at_high && a > 0.0) {
            0.0
        } else {
            a
        }
    };
    State::new(v, acceleration, dpa, dpb)
}

/// One classic RK4 step of length `h` from `(t, y)`.
#[inline(always)]
fn rk4(
    m: &Model,
    valves: &ValveDynamics,
    friction: &dyn FrictionModel,
    load: &dyn LoadModel,
    t: f64,
    y: &State,
    h: f64,
) -> State {
    let half = 0.5 * h;
    let k1 = rhs(m, valves, friction, load, t, y);
    let k2 = rhs(m, valves, friction, load, t + half, &(y + k1 * half));
    let k3 = rhs(m, valves, friction, load, t + half, &(y + k2 * half));
    let k4 = rhs(m, valves, friction, load, t + h, &(y + k3 * h));
    y + (k1 + (k2 + k3) * 2.0 + k4) * (h / 6.0)
}

/// Checks that every state is finite; `time` is when the check is made.
fn check_state(y: &State, time: f64) -> Result<()> {
    if !y[POSITION].is_finite() {
        return Err(DhError::NonFiniteState {
            time,
            state: "position",
        });
    }
    if !y[VELOCITY].is_finite() {
        return Err(DhError::NonFiniteState {
            time,
            state: "velocity",
        });
    }
    if !y[PRESSURE_A].is_finite() {
        return Err(DhError::NonFinitePressure {
            time,
            chamber: Chamber::A,
        });
    }
    if !y[PRESSURE_B].is_finite() {
        return Err(DhError::NonFinitePressure {
            time,
            chamber: Chamber::B,
        });
    }
    Ok(())
}

/// Applies the end stops, the blocked constraint and the cavitation floor to a finite state.
#[inline]
fn constrain(m: &Model, y: &mut State, x_blocked: f64) {
    if m.blocked {
        y[POSITION] = x_blocked;
        y[VELOCITY] = 0.0;
    } else if y[POSITION] <= 0.0 {
        y[POSITION] = 0.0;
        y[VELOCITY] = y[VELOCITY].max(0.0);
    } else if y[POSITION] >= m.stroke {
        y[POSITION] = m.stroke;
        y[VELOCITY] = y[VELOCITY].min(0.0);
    }
    y[PRESSURE_A] = y[PRESSURE_A].max(m.floor);
    y[PRESSURE_B] = y[PRESSURE_B].max(m.floor);
}

/// `x` rounded to the nearest multiple of `resolution` (exact if `resolution` is 0).
#[inline]
fn quantise(x: f64, resolution: f64) -> f64 {
    if resolution > 0.0 {
        (x / resolution).round() * resolution
    } else {
        x
    }
}

#[typetag::serde(name = "cylinder")]
impl Plant for Cylinder {
    fn prepare(&mut self, ctx: &PlantContext<'_>) -> Result<()> {
        let geometry = *ctx.geometry;
        self.validate(&geometry)?;
        let tables = build_tables(ctx.valve, "valve")?;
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
            supply: self.supply_pressure,
            tank: self.tank_pressure,
            floor,
            blocked: self.blocked,
            step: self.integration_step,
            encoder: self.encoder_resolution,
        };
        let mut state = State::new(
            self.initial_position,
            self.initial_velocity,
            pa.max(floor),
            pb.max(floor),
        );
        constrain(&model, &mut state, self.initial_position);
        self.runtime = Some(Box::new(Runtime {
            model,
            valves: ValveDynamics::new(&tables),
            state,
            time: 0.0,
            steps: 0,
        }));
        Ok(())
    }

    fn command(&mut self, command: &ValveCommand) {
        if let Some(rt) = self.runtime.as_deref_mut() {
            rt.valves.command(rt.time, command);
        }
    }

    fn advance(&mut self, duration: f64) -> Result<()> {
        let rt = self
            .runtime
            .as_deref_mut()
            .ok_or(DhError::NotPrepared("plant"))?;
        if !(duration.is_finite() && duration >= 0.0) {
            return Err(DhError::InvalidParameter {
                field: "duration".to_owned(),
                value: duration,
                reason: "must be finite and >= 0".to_owned(),
            });
        }
        let friction = self.friction.as_ref();
        let load = self.load.as_ref();
        let m = rt.model;
        let x_blocked = rt.state[POSITION];
        let t_end = rt.time + duration;
        let mut t = rt.time;
        while t < t_end {
            rt.valves.settle(t);
            let brk = rt.valves.next_break();
            let seg_end = if brk >= t_end - TIME_EPSILON {
                t_end
            } else {
                brk
            };
            let len = seg_end - t;
            let n = ((len / m.step) * (1.0 - 1e-9)).ceil().max(1.0);
            let h = len / n;
            for k in 0..n as usize {
                let t0 = t + k as f64 * h;
                let mut y = rk4(&m, &rt.valves, friction, load, t0, &rt.state, h);
                if let Err(e) = check_state(&y, t0 + h) {
                    rt.time = t0;
                    return Err(e);
                }
                constrain(&m, &mut y, x_blocked);
                rt.state = y;
            }
            rt.steps += n as u64;
            t = seg_end;
        }
        rt.time = t_end;
        rt.valves.settle(t_end);
        Ok(())
    }

    fn state(&self) -> PlantState {
        let Some(rt) = self.runtime.as_deref() else {
            return PlantState::default();
        };
        let y = rt.state;
        PlantState {
            time: rt.time,
            position: y[POSITION],
            velocity: y[VELOCITY],
            pressure_a: y[PRESSURE_A],
            pressure_b: y[PRESSURE_B],
            force: rt.model.geometry.force(y[PRESSURE_A], y[PRESSURE_B]),
            opening: PerPath::from_fn(|p| rt.valves.opening(p, rt.time)),
        }
    }

    fn sense(&self) -> Measurements {
        let Some(rt) = self.runtime.as_deref() else {
            return Measurements::default();
        };
        let y = rt.state;
        Measurements {
            time: rt.time,
            position: quantise(y[POSITION], rt.model.encoder),
            velocity: 0.0,
            pressure_a: y[PRESSURE_A],
            pressure_b: y[PRESSURE_B],
            supply_pressure: rt.model.supply,
            tank_pressure: rt.model.tank,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use dh_valves::paper_equal_4x16;

    fn prepared(mut c: Cylinder) -> Result<Cylinder> {
        let g = CylinderGeometry::paper();
        let v = paper_equal_4x16();
        c.prepare(&PlantContext {
            geometry: &g,
            valve: &v,
        })?;
        Ok(c)
    }

    fn field_of(e: DhError) -> String {
        match e {
            DhError::InvalidParameter { field, .. } | DhError::InvalidConfig { field, .. } => field,
            other => panic!("unexpected {other:?}"),
        }
    }

    #[test]
    fn balanced_initial_pressures() {
        let c = prepared(Cylinder::paper(250.0)).unwrap();
        let s = c.state();
        assert!((s.pressure_a - 1e7 * 9.42477796e-4 / (1.25663706e-3 + 9.42477796e-4)).abs() < 1.0);
        assert!(s.force.abs() < 1e-9);
        assert_eq!(s.opening, PerPath::default());
        let d = c.derivative().unwrap();
        assert_eq!(d, State::zeros());
    }

    #[test]
    fn rejects_bad_parameters_naming_the_field() {
        type Change = Box<dyn Fn(&mut Cylinder)>;
        let cases: Vec<(&str, Change)> = vec![
            ("plant.mass", Box::new(|c| c.mass = 0.0)),
            ("plant.mass", Box::new(|c| c.mass = f64::NAN)),
            ("plant.bulk_modulus", Box::new(|c| c.bulk_modulus = -1.0)),
            (
                "plant.integration_step",
                Box::new(|c| c.integration_step = 0.0),
            ),
            (
                "plant.supply_pressure",
                Box::new(|c| c.supply_pressure = 0.0),
            ),
            (
                "plant.tank_pressure",
                Box::new(|c| c.tank_pressure = f64::INFINITY),
            ),
            (
                "plant.initial_position",
                Box::new(|c| c.initial_position = 0.6),
            ),
            (
                "plant.initial_position",
                Box::new(|c| c.initial_position = -1e-9),
            ),
            (
                "plant.initial_velocity",
                Box::new(|c| c.initial_velocity = f64::NAN),
            ),
            (
                "plant.initial_pressure_a",
                Box::new(|c| c.initial_pressure_a = Some(f64::NAN)),
            ),
            (
                "plant.initial_pressure_b",
                Box::new(|c| c.initial_pressure_b = Some(-1.0)),
            ),
            (
                "plant.encoder_resolution",
                Box::new(|c| c.encoder_resolution = -1e-5),
            ),
            (
                "plant.cavitation_pressure",
                Box::new(|c| c.cavitation_pressure = 1e5),
            ),
            (
                "plant.friction.coefficient",
                Box::new(|c| c.friction = Box::new(crate::ViscousFriction { coefficient: -1.0 })),
            ),
            (
                "plant.load.force",
                Box::new(|c| c.load = Box::new(ConstantLoad { force: f64::NAN })),
            ),
        ];
        for (field, change) in cases {
            let mut c = Cylinder::paper(250.0);
            change(&mut c);
            let e = prepared(c).unwrap_err();
            assert!(e.to_string().contains(field), "{field}: {e}");
            assert_eq!(field_of(e), field);
        }
    }

    #[test]
    fn not_prepared() {
        let mut c = Cylinder::default();
        assert_eq!(c.advance(1e-3), Err(DhError::NotPrepared("plant")));
        assert_eq!(c.state(), PlantState::default());
    }

    #[test]
    fn forty_steps_per_millisecond_without_switching() {
        let mut c = prepared(Cylinder::paper(250.0)).unwrap();
        c.advance(1e-3).unwrap();
        assert_eq!(c.step_count(), 40);
        for _ in 0..999 {
            c.advance(1e-3).unwrap();
        }
        assert_eq!(c.step_count(), 40_000);
        assert!((c.time() - 1.0).abs() < 1e-12);
        assert!(c.valves().unwrap().is_idle());
        // A command at 1 s: the paper valves start moving at 1.0025 s and stop at 1.0035 s,
        // so the next 4 ms are cut at both instants: [1, 1.0025] is 100 steps, [1.0025,
        // 1.0035] 40, [1.0035, 1.004] 20.
        c.command(&PerPath {
            pa: 1,
            at: 0,
            pb: 0,
            bt: 1,
        });
        c.advance(4e-3).unwrap();
        assert_eq!(c.step_count(), 40_000 + 160);
        let s = c.state();
        assert!((s.opening.pa - 1.0 / 16.0).abs() < 1e-12);
        assert!(s.velocity > 0.0);
    }

    #[test]
    fn step_is_split_at_break_points() {
        let mut c = prepared(Cylinder::paper(250.0)).unwrap();
        c.command(&PerPath {
            pa: 0b11,
            at: 0,
            pb: 0,
            bt: 0b11,
        });
        // 1.01 ms is not a multiple of 25 us: [0, 1.01 ms] is cut into 41 equal steps.
        c.advance(1.01e-3).unwrap();
        assert_eq!(c.step_count(), 41);
        // [1.01, 2.5] ms -> 60 steps, [2.5, 3.0] -> 20.
        c.advance(1.99e-3).unwrap();
        assert_eq!(c.step_count(), 41 + 60 + 20);
        assert!((c.state().opening.bt - 0.5 * 2.0 / 16.0).abs() < 1e-12);
    }

    #[test]
    fn sensing_quantises_the_position() {
        let mut c = Cylinder::paper(250.0);
        c.initial_position = 0.123_456_7;
        let c = prepared(c).unwrap();
        let m = c.sense();
        assert!((m.position - 0.12346).abs() < 1e-12);
        assert_eq!(m.velocity, 0.0);
        assert_eq!(m.supply_pressure, 1e7);
        assert_eq!(m.pressure_a, c.state().pressure_a);
    }
}
