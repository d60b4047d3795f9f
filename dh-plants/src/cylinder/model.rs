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
    /// A chamber pressure above this stops the run (Pa), [`CylinderLimits::run_pressure_pa`](super::limits::CylinderLimits::run_pressure_pa).
    pub(super) run_pressure: f64,
    /// The acceleration the supply span's largest force gives the mass (m/s^2).
    pub(super) span_acceleration: f64,
    /// The fastest pressure rate (1/s), [`CylinderLimits::max_pressure_rate_per_s`](super::limits::CylinderLimits::max_pressure_rate_per_s).
    pub(super) pressure_rate: f64,
    /// The square of the hydraulic natural frequency (1/s^2), [`CylinderLimits::natural_frequency_rad_per_s`](super::limits::CylinderLimits::natural_frequency_rad_per_s).
    pub(super) omega_squared: f64,
    /// The supply span, supply minus cavitation floor (Pa).
    pub(super) span: f64,
}

impl Model {
    /// Applies the end stops, the blocked constraint and the cavitation floor.
    #[inline]
    pub(super) fn constrain(&self, y: &mut State, x_blocked: f64) {
        constrain(self, y, x_blocked)
    }
}

/// The external load as the right-hand side evaluates it: a [`LoadModel`], or a
/// [`ConstantForce`] that needs no call.
pub(super) trait LoadForce: Copy {
    /// The load force (N) at `t`, `x`, `v`: [`LoadModel::force`].
    fn force(self, t: f64, x: f64, v: f64) -> f64;
}

impl LoadForce for &dyn LoadModel {
    #[inline(always)]
    fn force(self, t: f64, x: f64, v: f64) -> f64 {
        LoadModel::force(self, t, x, v)
    }
}

/// A load whose force is the same at every time, position and velocity
/// ([`LoadModel::constant_force`]): the integration loop is instantiated for it, so that
/// the right-hand side takes the value instead of calling the plug-in at every stage.
#[derive(Debug, Clone, Copy)]
pub(super) struct ConstantForce(f64);

impl LoadForce for ConstantForce {
    #[inline(always)]
    fn force(self, _t: f64, _x: f64, _v: f64) -> f64 {
        self.0
    }
}

/// Which [`LoadForce`] an integration loop is instantiated for: [`DynLoad`] or
/// [`ConstantForce`].
pub(super) trait LoadKind {
    /// The load force as the loop evaluates it.
    type Force<'a>: LoadForce;

    /// The load of the plant's `model` as the loop evaluates it.
    fn of(model: &dyn LoadModel) -> Self::Force<'_>;
}

/// The loop that calls the plug-in's [`LoadModel::force`].
pub(super) struct DynLoad;

impl LoadKind for DynLoad {
    type Force<'a> = &'a dyn LoadModel;

    #[inline(always)]
    fn of(model: &dyn LoadModel) -> Self::Force<'_> {
        model
    }
}

/// The loop for a load with a [`LoadModel::constant_force`] (chosen only for one).
impl LoadKind for ConstantForce {
    type Force<'a> = ConstantForce;

    #[inline(always)]
    fn of(model: &dyn LoadModel) -> ConstantForce {
        ConstantForce(model.constant_force().unwrap_or_default())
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

/// The right-hand side of eq 1 with the end-stop and cavitation rules, and the power terms
/// of the energy account at the same state, from the same flows, pressures and velocity
/// (the velocity the chambers see: zero at a stop), so that the balance holds at every
/// evaluation. The hot path: no allocation, one flow-law evaluation per class per open
/// path. `FAST`: the valves' fast flow law if they have it ([`ValveDynamics::flow_with`]).
#[inline(always)]
pub(super) fn rhs_powers<const FAST: bool>(
    m: &Model,
    valves: &ValveDynamics,
    friction: &dyn FrictionModel,
    load: impl LoadForce,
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
        valves.flow_with::<FAST>(Path::PA, t, m.supply, pa),
        valves.flow_with::<FAST>(Path::AT, t, pa, m.tank),
    );
    let (q_pb, q_bt) = (
        valves.flow_with::<FAST>(Path::PB, t, m.supply, pb),
        valves.flow_with::<FAST>(Path::BT, t, pb, m.tank),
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

/// The acceleration (m/s^2) of every force but friction at `t` and `y` (pressures at the
/// floor as in [`rhs_powers`]): what drives the piston, whatever friction does.
#[inline]
pub(super) fn drive(m: &Model, load: impl LoadForce, t: f64, y: &State) -> f64 {
    let pa = y[PRESSURE_A].max(m.floor);
    let pb = y[PRESSURE_B].max(m.floor);
    (pa * m.area_a - pb * m.area_b - load.force(t, y[POSITION], y[VELOCITY])) * m.inverse_mass
}

/// Speeds up to this (m/s) are rounding noise to [`check_step`]: a piston at rest whose
/// forces balance to the last bit moves at 1e-300 m/s either way.
const SPEED_NOISE: f64 = 1e-12;

/// What [`check_step`] found.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) enum StepCheck {
    /// The step is plausible.
    Fine,
    /// Friction too stiff for the step reversed or sped up the piston: hold it instead.
    Stick,
    /// The speed grew beyond what the forces can give while friction is resolved: the
    /// integration is unstable. `limit` is the largest speed the step could reach.
    Unstable {
        /// The speed bound (m/s) the step broke.
        limit: f64,
    },
}

/// Checks the energy of the RK4 step from `y0` (at `t0`, length `h`) to `y1`. Friction
/// only opposes the motion, so it can stop the piston within a step but never reverse it
/// or speed it up; without friction the speed can grow within a step by at most `h` times
/// the driving acceleration ([`drive`]) plus how much that changes within the step
/// ([`drive_change`]); a reversal needs a driving force that points the new way at some time within the
/// step (at the start, the end, or in between by at most that change). A step
/// that breaks this (twice the bound, a margin for the variation inside the step) is
/// [`StepCheck::Stick`] when friction is too stiff for the step there (its slope times
/// `h / m` above 1, at the start velocity, at rest or between the two velocities), else
/// [`StepCheck::Unstable`].
///
/// Cheap when nothing is wrong: a step that keeps the direction and does not speed up
/// returns at once, so the driving force is evaluated only when the speed grows or the
/// direction changes, and the friction slope only when the step fails.
#[inline(always)]
pub(super) fn check_step(
    m: &Model,
    friction: &dyn FrictionModel,
    load: impl LoadForce,
    t0: f64,
    h: f64,
    y0: &State,
    y1: &State,
) -> StepCheck {
    let (v0, v1) = (y0[VELOCITY], y1[VELOCITY]);
    if !(v1.is_finite() && y1[POSITION].is_finite()) {
        // Friction so stiff that the step overflowed (a viscous coefficient of 1e300)
        // sticks too; anything else is left to the finite-state check.
        return if friction_is_stiff(m, friction, h, v0, 0.0) {
            StepCheck::Stick
        } else {
            StepCheck::Fine
        };
    }
    // Signs, not products: a product of two tiny speeds underflows to 0.
    let same_direction = (v0 > 0.0 && v1 > 0.0) || (v0 < 0.0 && v1 < 0.0);
    if v1.abs() <= SPEED_NOISE || (same_direction && v1.abs() <= v0.abs()) {
        return StepCheck::Fine;
    }
    let a0 = drive(m, load, t0, y0);
    let change = 2.0 * h * drive_change(m, h, y0, a0);
    let reach = 2.0 * h * a0.abs() + change;
    let limit = if same_direction {
        v0.abs() + reach
    } else {
        reach
    };
    // Reversed (or started from rest): unless the driving force points the new way at the
    // start or the end of the step, the new speed can come only from how much the driving
    // acceleration changes within the step (it may point the new way in between).
    let pushes = |a: f64| (v1 > 0.0 && a > 0.0) || (v1 < 0.0 && a < 0.0);
    let limit = if same_direction || pushes(a0) || pushes(drive(m, load, t0 + h, y1)) {
        limit
    } else {
        change
    };
    if v1.abs() <= limit {
        return StepCheck::Fine;
    }
    if friction_is_stiff(m, friction, h, v0, v1) {
        StepCheck::Stick
    } else {
        StepCheck::Unstable { limit }
    }
}

/// Whether `friction` is too stiff for a step of `h` from `v0` to `v1`: its slope times
/// `h / m` above 1, at `v0`, at rest or between the two velocities.
fn friction_is_stiff(m: &Model, friction: &dyn FrictionModel, h: f64, v0: f64, v1: f64) -> bool {
    let secant = ((friction.force(v1) - friction.force(v0)) / (v1 - v0)).abs();
    let slope = friction_slope(friction, v0)
        .max(friction_slope(friction, 0.0))
        .max(if secant.is_finite() { secant } else { 0.0 });
    h * slope * m.inverse_mass > 1.0
}

/// A bound on how much the driving acceleration can change within a step of `h` from
/// `y0` (m/s^2): through the pressures, which move at most at the fastest pressure rate
/// over the distance to the farther of supply and floor (in spans: at least 1), and
/// through the chamber volumes the piston sweeps (the squared natural frequency times the
/// speed it can reach in the step).
#[inline]
fn drive_change(m: &Model, h: f64, y0: &State, a0: f64) -> f64 {
    let spans = [y0[PRESSURE_A], y0[PRESSURE_B]]
        .iter()
        .map(|&p| (p - m.floor).max(m.supply - p) / m.span)
        .fold(1.0, f64::max);
    let speed = y0[VELOCITY].abs() + h * (a0.abs() + m.span_acceleration);
    h * (m.pressure_rate * m.span_acceleration * spans + m.omega_squared * speed)
}

/// The half-width (m/s) of the central difference [`friction_slope`] takes at `v`.
pub(super) fn slope_half_width(v: f64) -> f64 {
    1e-7 * v.abs().max(1e-3)
}

/// The slope dF/dv (N s/m) of `friction` at `v`, by a central difference; 0 if not finite.
fn friction_slope(friction: &dyn FrictionModel, v: f64) -> f64 {
    let d = slope_half_width(v);
    let s = ((friction.force(v + d) - friction.force(v - d)) / (2.0 * d)).abs();
    if s.is_finite() {
        s
    } else {
        0.0
    }
}

/// Checks that every state is finite and within the model's bounds (the pressures at most
/// `run_pressure`, the position at most [`RUN_POSITION_STROKES`] strokes beyond the end
/// stops before they clamp it); `time` is when the check is made.
///
/// [`RUN_POSITION_STROKES`]: super::limits::RUN_POSITION_STROKES
///
/// Inlined into the integration loop: a state within bounds costs a few comparisons and
/// no call; any other goes to [`state_error`], which names the first check it fails.
#[inline(always)]
pub(super) fn check_state(m: &Model, y: &State, time: f64) -> Result<()> {
    let reach = super::limits::RUN_POSITION_STROKES * m.stroke;
    let (x, pa, pb) = (y[POSITION], y[PRESSURE_A], y[PRESSURE_B]);
    // Exactly the states `state_error` passes (a NaN fails every comparison).
    let finite = |z: f64| z.abs() <= f64::MAX;
    let fine = finite(x)
        && finite(y[VELOCITY])
        && finite(pa)
        && finite(pb)
        && (m.blocked || (x >= -reach && x <= m.stroke + reach))
        && pa <= m.run_pressure
        && pb <= m.run_pressure;
    if fine {
        Ok(())
    } else {
        state_error(m, y, time)
    }
}

/// [`check_state`]'s checks one by one: the error of the first that fails (`Ok` if none).
#[cold]
#[inline(never)]
fn state_error(m: &Model, y: &State, time: f64) -> Result<()> {
    check_finite_state(y, time)?;
    let reach = super::limits::RUN_POSITION_STROKES * m.stroke;
    let x = y[POSITION];
    if !m.blocked && !(-reach..=m.stroke + reach).contains(&x) {
        return Err(DhError::StateOutOfBounds {
            time,
            quantity: "piston position (m)",
            value: x,
            limit: if x < 0.0 { -reach } else { m.stroke + reach },
        });
    }
    for (quantity, p) in [
        ("pressure in chamber A (Pa)", y[PRESSURE_A]),
        ("pressure in chamber B (Pa)", y[PRESSURE_B]),
    ] {
        if p > m.run_pressure {
            return Err(DhError::StateOutOfBounds {
                time,
                quantity,
                value: p,
                limit: m.run_pressure,
            });
        }
    }
    Ok(())
}

/// Checks that every state is finite; `time` is when the check is made.
fn check_finite_state(y: &State, time: f64) -> Result<()> {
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
