//! The right-hand side of eq 1 with the end-stop and cavitation rules, and the state
//! constraints applied after each step.

use dh_core::error::{DhError, Result};
use dh_core::{Chamber, ChamberModel, CylinderGeometry, FrictionModel, LoadModel, Path};
use dh_valves::dynamics::ValveDynamics;

use super::{State, POSITION, PRESSURE_A, PRESSURE_B, VELOCITY};

/// The precomputed constants of the right-hand side.
#[derive(Debug, Clone, Copy)]
pub(super) struct Model {
    pub(super) geometry: CylinderGeometry,
    pub(super) chamber_a: ChamberModel,
    pub(super) chamber_b: ChamberModel,
    pub(super) area_a: f64,
    pub(super) area_b: f64,
    pub(super) stroke: f64,
    pub(super) inverse_mass: f64,
    pub(super) bulk_modulus: f64,
    pub(super) supply: f64,
    pub(super) tank: f64,
    pub(super) floor: f64,
    pub(super) blocked: bool,
    pub(super) step: f64,
    pub(super) encoder: f64,
}

impl Model {
    /// Applies the end stops, the blocked constraint and the cavitation floor.
    #[inline]
    pub(super) fn constrain(&self, y: &mut State, x_blocked: f64) {
        constrain(self, y, x_blocked)
    }
}

/// The right-hand side of eq 1 with the end-stop and cavitation rules. The hot path:
/// no allocation, one flow-law evaluation per class per open path.
#[inline(always)]
pub(super) fn rhs(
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

/// Checks that every state is finite; `time` is when the check is made.
pub(super) fn check_state(y: &State, time: f64) -> Result<()> {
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
pub(super) fn constrain(m: &Model, y: &mut State, x_blocked: f64) {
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
pub(super) fn quantise(x: f64, resolution: f64) -> f64 {
    if resolution > 0.0 {
        (x / resolution).round() * resolution
    } else {
        x
    }
}
