//! Conformance checks of the stateless plug-ins of the plant and the reference:
//! [`Trajectory`], [`FrictionModel`] and [`LoadModel`]. They hold no per-sample state, so
//! each check takes the plug-in itself and the ranges to sample: it validates, and its
//! outputs are finite, repeatable (the same input gives the same bits) and, for friction,
//! opposed to the motion (for a load, equal to the constant force it declares, if any).

use crate::core::{FrictionModel, LoadModel, Trajectory};

use super::{Conformance, ConformanceError};

/// Points of each grid the checks sample (from one end of a range to the other).
pub const GRID_POINTS: usize = 201;

/// The failure of `check` unless `value` is finite and > 0 (a range the caller gave).
fn positive(check: &'static str, name: &str, value: f64) -> Conformance {
    if value.is_finite() && value > 0.0 {
        Ok(())
    } else {
        Err(ConformanceError::new(
            check,
            format!("{name} must be finite and > 0, not {value:?}"),
        ))
    }
}

/// The failure of `check` unless `validate` passed.
fn validates(check: &'static str, result: crate::core::Result<()>) -> Conformance {
    result.map_err(|e| ConformanceError::new(check, format!("validate failed: {e}")))
}

/// `n` values from `lo` to `hi` (`n >= 2`).
fn grid(lo: f64, hi: f64, n: usize) -> impl Iterator<Item = f64> {
    let last = (n - 1) as f64;
    (0..n).map(move |i| lo + (hi - lo) * i as f64 / last)
}

/// The trajectory validates, its [`duration`](Trajectory::duration) is finite and >= 0,
/// and at [`GRID_POINTS`] times from 0 to `horizon` (s) and at `duration` its reference
/// (value, rate, acceleration) is finite and the same, bit for bit, when sampled again.
pub fn trajectory_finite(trajectory: &dyn Trajectory, horizon: f64) -> Conformance {
    const CHECK: &str = "models::trajectory_finite";
    validates(CHECK, trajectory.validate())?;
    positive(CHECK, "the horizon", horizon)?;
    let duration = trajectory.duration();
    if !(duration.is_finite() && duration >= 0.0) {
        return Err(ConformanceError::new(
            CHECK,
            format!("duration() is {duration:?}, not finite and >= 0"),
        ));
    }
    for t in grid(0.0, horizon, GRID_POINTS).chain([duration]) {
        let r = trajectory.sample(t);
        let parts = [r.value, r.rate, r.acceleration];
        if let Some(i) = parts.iter().position(|v| !v.is_finite()) {
            let name = ["value", "rate", "acceleration"][i];
            return Err(ConformanceError::new(
                CHECK,
                format!("at t = {t:?} s the {name} is {:?}", parts[i]),
            ));
        }
        let again = trajectory.sample(t);
        if [again.value, again.rate, again.acceleration].map(f64::to_bits)
            != parts.map(f64::to_bits)
        {
            return Err(ConformanceError::new(
                CHECK,
                format!("sampled twice at t = {t:?} s it gave {r:?}, then {again:?}"),
            ));
        }
    }
    Ok(())
}

/// The friction model validates, and at [`GRID_POINTS`] speeds from `-max_speed` to
/// `max_speed` (m/s) and a few tiny ones (1e-12 ... 1e-3 of it, both signs) its force is
/// finite, opposes the motion (`F(v) v >= 0`: not negative for `v > 0`, not positive for
/// `v < 0`) and is the same, bit for bit, when asked again.
pub fn friction_opposes_motion(friction: &dyn FrictionModel, max_speed: f64) -> Conformance {
    const CHECK: &str = "models::friction_opposes_motion";
    validates(CHECK, friction.validate())?;
    positive(CHECK, "the greatest speed", max_speed)?;
    let tiny = [1e-12, 1e-9, 1e-6, 1e-3].map(|f| f * max_speed);
    let speeds = grid(-max_speed, max_speed, GRID_POINTS)
        .chain(tiny)
        .chain(tiny.map(|v| -v));
    for v in speeds {
        let f = friction.force(v);
        if !f.is_finite() {
            return Err(ConformanceError::new(
                CHECK,
                format!("at v = {v:?} m/s the force is {f:?}"),
            ));
        }
        if (v > 0.0 && f < 0.0) || (v < 0.0 && f > 0.0) {
            return Err(ConformanceError::new(
                CHECK,
                format!(
                    "at v = {v:?} m/s the force {f:?} N drives the motion instead of opposing it"
                ),
            ));
        }
        let again = friction.force(v);
        if again.to_bits() != f.to_bits() {
            return Err(ConformanceError::new(
                CHECK,
                format!("asked twice at v = {v:?} m/s it gave {f:?}, then {again:?}"),
            ));
        }
    }
    Ok(())
}

/// The load model validates, and on a grid of 21 times from 0 to `horizon` (s), 11
/// positions from 0 to `stroke` (m) and 11 speeds from `-max_speed` to `max_speed` (m/s)
/// its force is finite and the same, bit for bit, when asked again, and, if the load
/// declares a [`constant_force`](LoadModel::constant_force) (which the cylinder then takes
/// instead of calling `force`), bit for bit that value.
pub fn load_finite(load: &dyn LoadModel, horizon: f64, stroke: f64, max_speed: f64) -> Conformance {
    const CHECK: &str = "models::load_finite";
    validates(CHECK, load.validate())?;
    positive(CHECK, "the horizon", horizon)?;
    positive(CHECK, "the stroke", stroke)?;
    positive(CHECK, "the greatest speed", max_speed)?;
    for t in grid(0.0, horizon, 21) {
        for x in grid(0.0, stroke, 11) {
            for v in grid(-max_speed, max_speed, 11) {
                let f = load.force(t, x, v);
                if !f.is_finite() {
                    return Err(ConformanceError::new(
                        CHECK,
                        format!("at t = {t:?} s, x = {x:?} m, v = {v:?} m/s the force is {f:?}"),
                    ));
                }
                if let Some(c) = load.constant_force().filter(|c| c.to_bits() != f.to_bits()) {
                    return Err(ConformanceError::new(
                        CHECK,
                        format!(
                            "it declares the constant force {c:?} N, but at t = {t:?} s, \
                             x = {x:?} m, v = {v:?} m/s its force is {f:?}"
                        ),
                    ));
                }
                let again = load.force(t, x, v);
                if again.to_bits() != f.to_bits() {
                    return Err(ConformanceError::new(
                        CHECK,
                        format!(
                            "asked twice at t = {t:?} s, x = {x:?} m, v = {v:?} m/s it gave \
                             {f:?}, then {again:?}"
                        ),
                    ));
                }
            }
        }
    }
    Ok(())
}
