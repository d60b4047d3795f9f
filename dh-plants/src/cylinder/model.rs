//! The right-hand side of eq 1 with the end-stop and cavitation rules, and the state
//! constraints applied after each step.

use dh_core::error::{DhError, Result};
use dh_core::{Chamber, ChamberModel, CylinderGeometry, FrictionModel, LoadModel, Path};
use dh_valves::dynamics::ValveDynamics;
use nalgebra::SVector;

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
    /// `1 / bulk_modulus`, for the stored-energy power.
    pub(super) inverse_bulk_modulus: f64,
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

/// The power terms of the energy account at one state (W), the integrands of
/// [`dh_core::EnergyIntegrals`], indexed by the constants below.
pub(super) type Powers = SVector<f64, POWERS>;

/// Number of power terms.
pub(super) const POWERS: usize = 12;
/// `pS (Q_PA + Q_PB)`.
pub(super) const SUPPLY: usize = 0;
/// `pT (Q_AT + Q_BT)`.
pub(super) const TANK: usize = 1;
/// `Q (pX - pY)` of PA, AT, PB, BT: `THROTTLING + path index`.
pub(super) const THROTTLING: usize = 2;
/// `(pA A_A - pB A_B) v`.
pub(super) const MECHANICAL: usize = 6;
/// Its positive part.
pub(super) const MECHANICAL_OUT: usize = 7;
/// `V p dp/dt / B` of both chambers.
pub(super) const STORED: usize = 8;
/// `p (Q_net - dV/dt)` of a chamber held at the floor.
pub(super) const CAVITATION: usize = 9;
/// `F_mu v`.
pub(super) const FRICTION: usize = 10;
/// `F_load v`.
pub(super) const LOAD: usize = 11;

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
    rhs_powers(m, valves, friction, load, t, y).0
}

/// [`rhs`] and the power terms of the energy account at the same state, from the same
/// flows, pressures and velocity (the velocity the chambers see: zero at a stop), so that
/// the balance holds at every evaluation. The derivative is computed exactly as without
/// the powers.
#[inline(always)]
pub(super) fn rhs_powers(
    m: &Model,
    valves: &ValveDynamics,
    friction: &dyn FrictionModel,
    load: &dyn LoadModel,
    t: f64,
    y: &State,
) -> (State, Powers) {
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
    let (q_pa, q_at) = (
        valves.flow(Path::PA, t, m.supply, pa),
        valves.flow(Path::AT, t, pa, m.tank),
    );
    let (q_pb, q_bt) = (
        valves.flow(Path::PB, t, m.supply, pb),
        valves.flow(Path::BT, t, pb, m.tank),
    );
    let q_a = q_pa - q_at;
    let q_b = q_pb - q_bt;
    let mut dpa = m.chamber_a.pressure_rate(m.bulk_modulus, q_a, x, v);
    let mut dpb = m.chamber_b.pressure_rate(m.bulk_modulus, q_b, x, v);
    // The energy that passes a chamber held at the floor without being stored.
    let mut cavitation = 0.0;
    if pa <= m.floor && dpa < 0.0 {
        dpa = 0.0;
        cavitation += pa * (q_a - m.chamber_a.volume_slope * v);
    }
    if pb <= m.floor && dpb < 0.0 {
        dpb = 0.0;
        cavitation += pb * (q_b - m.chamber_b.volume_slope * v);
    }
    let hydraulic = pa * m.area_a - pb * m.area_b;
    let (acceleration, f_mu, f_load) = if m.blocked {
        (0.0, 0.0, 0.0)
    } else {
        let f_mu = friction.force(v);
        let f_load = load.force(t, x, v);
        let force = hydraulic - f_mu - f_load;
        let a = force * m.inverse_mass;
        let a = if (at_low && a < 0.0) || (at_high && a > 0.0) {
            0.0
        } else {
            a
        };
        (a, f_mu, f_load)
    };
    let mechanical = hydraulic * v;
    let stored = (m.chamber_a.volume(x) * pa * dpa + m.chamber_b.volume(x) * pb * dpb)
        * m.inverse_bulk_modulus;
    let powers = Powers::from([
        m.supply * (q_pa + q_pb),
        m.tank * (q_at + q_bt),
        q_pa * (m.supply - pa),
        q_at * (pa - m.tank),
        q_pb * (m.supply - pb),
        q_bt * (pb - m.tank),
        mechanical,
        mechanical.max(0.0),
        stored,
        cavitation,
        f_mu * v,
        f_load * v,
    ]);
    (State::new(v, acceleration, dpa, dpb), powers)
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
