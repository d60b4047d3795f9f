//! One-step-ahead pressure estimators: [`Euler`], [`Heun`] (the paper's, eq 4) and [`Rk4`].
//!
//! Each predicts the chamber pressure one sample ahead, p(k+1), for every candidate opening
//! of one chamber side. The chamber obeys eq 1 with the controller's bulk modulus estimate:
//!
//! ```text
//! dp/dt = f(p, x) = B_hat / V(x) * (Q_in(p) - Q_out(p) - dV/dx v)
//! ```
//!
//! The velocity `v` is assumed constant over the sample (the paper's assumption: the inertia
//! is large), so inside the step the position advances as `x(t) = x(k) + t v` and the
//! scalar pressure equation is integrated on its own, without a model of the inertia.
//!
//! * [`Euler`]: `p + Ts f(p, x)`, first order.
//! * [`Heun`] (eq 4): `p~ = p + Ts f(p, x)`, `p + Ts/2 (f(p, x) + f(p~, x + Ts v))`,
//!   second order.
//! * [`Rk4`]: the classical fourth-order Runge-Kutta step.
//!
//! The right-hand side is the shared model: [`ChamberStep::rate`] (eq 1 through
//! [`dh_core::ChamberModel`] and the flow law of [`dh_core::FlowClass`]); the first stage of
//! every method, which is evaluated at the same (p, x) for every candidate, uses the
//! batched [`ChamberStep::rates`]. No method allocates.
//!
//! ```
//! use dh_controllers::{Estimator, Heun};
//! use dh_core::{build_tables, Chamber, ChamberStep, CylinderGeometry, SideCandidates};
//!
//! let geometry = CylinderGeometry::paper();
//! let tables = build_tables(&dh_valves::paper_equal_4x16(), "valve").unwrap();
//! let side = SideCandidates::build(Chamber::A, tables.pa, tables.at).unwrap();
//! let step = ChamberStep {
//!     model: geometry.chamber(Chamber::A),
//!     pressure: 5e6,
//!     supply_pressure: 10e6,
//!     tank_pressure: 0.0,
//!     position: 0.2,
//!     velocity: 0.0,
//!     sample_time: 4e-3,
//!     bulk_modulus: 1.5e9,
//! };
//! let mut p_next = vec![0.0; side.len()];
//! Heun {}.predict(&step, &side, &mut p_next);
//! // Candidate 0 has every valve closed: at rest the pressure holds.
//! assert_eq!(p_next[0], 5e6);
//! // Inlet fully open, outlet closed: the pressure rises.
//! assert!(p_next[16 * 17] > 5e6);
//! ```
//!
//! ## Reference
//! Linjama, Huova, Huhtala (2016), eq 4; Heun's method after Goode (2000), p. 86.

use serde::{Deserialize, Serialize};

use dh_core::{ChamberStep, Estimator, SideCandidates};

/// Forward Euler: `p(k+1) = p + Ts f(p, x)`. First order, one evaluation of the flow law per
/// DFCU for the whole batch.
///
/// ```toml
/// type = "euler"
/// ```
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Euler {}

#[typetag::serde(name = "euler")]
impl Estimator for Euler {
    fn predict(&self, step: &ChamberStep, candidates: &SideCandidates, out: &mut [f64]) {
        let (p, ts) = (step.pressure, step.sample_time);
        step.rates(candidates, p, step.position, out);
        for r in out.iter_mut() {
            *r = p + ts * *r;
        }
    }

    fn order(&self) -> u32 {
        1
    }
}

/// Heun's method (eq 4, the paper's estimator): an Euler predictor
/// `p~ = p + Ts f(p, x)` and the trapezoidal corrector
/// `p(k+1) = p + Ts/2 (f(p, x) + f(p~, x + Ts v))`. Second order.
///
/// ```toml
/// type = "heun"
/// ```
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Heun {}

#[typetag::serde(name = "heun")]
impl Estimator for Heun {
    fn predict(&self, step: &ChamberStep, candidates: &SideCandidates, out: &mut [f64]) {
        let (p, ts) = (step.pressure, step.sample_time);
        let x_end = step.position + ts * step.velocity;
        let half = 0.5 * ts;
        step.rates(candidates, p, step.position, out);
        for (j, r) in out.iter_mut().enumerate() {
            let f1 = *r;
            let f2 = step.rate(candidates, j, p + ts * f1, x_end);
            *r = p + half * (f1 + f2);
        }
    }

    fn order(&self) -> u32 {
        2
    }
}

/// The classical fourth-order Runge-Kutta step over one sample, with the position advancing
/// at the constant velocity inside the step. Fourth order, four evaluations per candidate
/// (the first one batched).
///
/// ```toml
/// type = "rk4"
/// ```
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Rk4 {}

#[typetag::serde(name = "rk4")]
impl Estimator for Rk4 {
    fn predict(&self, step: &ChamberStep, candidates: &SideCandidates, out: &mut [f64]) {
        let (p, ts) = (step.pressure, step.sample_time);
        let half = 0.5 * ts;
        let x_mid = step.position + half * step.velocity;
        let x_end = step.position + ts * step.velocity;
        step.rates(candidates, p, step.position, out);
        for (j, r) in out.iter_mut().enumerate() {
            let k1 = *r;
            let k2 = step.rate(candidates, j, p + half * k1, x_mid);
            let k3 = step.rate(candidates, j, p + half * k2, x_mid);
            let k4 = step.rate(candidates, j, p + ts * k3, x_end);
            *r = p + ts / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4);
        }
    }

    fn order(&self) -> u32 {
        4
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use dh_core::{build_tables, Chamber, CylinderGeometry};

    fn side(chamber: Chamber) -> SideCandidates {
        let t = build_tables(&dh_valves::paper_equal_4x16(), "valve").unwrap();
        match chamber {
            Chamber::A => SideCandidates::build(Chamber::A, t.pa, t.at).unwrap(),
            Chamber::B => SideCandidates::build(Chamber::B, t.pb, t.bt).unwrap(),
        }
    }

    fn step(chamber: Chamber, p: f64, v: f64, ts: f64) -> ChamberStep {
        ChamberStep {
            model: CylinderGeometry::paper().chamber(chamber),
            pressure: p,
            supply_pressure: 10e6,
            tank_pressure: 0.0,
            position: 0.2,
            velocity: v,
            sample_time: ts,
            bulk_modulus: 1.5e9,
        }
    }

    /// Pressure of candidate `j` after `n` steps of `e` over `horizon`, the position
    /// advancing at the constant velocity.
    fn integrate(
        e: &dyn Estimator,
        s: &ChamberStep,
        c: &SideCandidates,
        j: usize,
        horizon: f64,
        n: usize,
    ) -> f64 {
        let mut sub = *s;
        sub.sample_time = horizon / n as f64;
        let mut out = vec![0.0; c.len()];
        for _ in 0..n {
            e.predict(&sub, c, &mut out);
            sub.pressure = out[j];
            sub.position += sub.sample_time * sub.velocity;
        }
        sub.pressure
    }

    #[test]
    fn orders_match_log_log_slopes() {
        // Chamber A from 4 MPa: the inlet (10 MPa -> pA) stays unchoked and the outlet to
        // tank choked over the horizon, so the right-hand side is smooth and the asymptotic
        // orders show. Inlet 9 valves, outlet 3 valves, moving at 0.1 m/s. The error after
        // a fixed horizon of 8 ms against a fine RK4 reference (4000 steps) scales as Ts^order.
        let c = side(Chamber::A);
        let j = 9 * 17 + 3;
        let horizon = 8e-3;
        let s = step(Chamber::A, 4e6, 0.1, horizon);
        let reference = integrate(&Rk4 {}, &s, &c, j, horizon, 4000);
        assert!(reference > 4e6 && reference < 6e6, "{reference}");
        let estimators: [(&dyn Estimator, f64); 3] =
            [(&Euler {}, 1.0), (&Heun {}, 2.0), (&Rk4 {}, 4.0)];
        for (e, order) in estimators {
            assert_eq!(e.order() as f64, order);
            let steps = [2usize, 4, 8, 16];
            let errors: Vec<f64> = steps
                .iter()
                .map(|&n| (integrate(e, &s, &c, j, horizon, n) - reference).abs())
                .collect();
            for w in 0..steps.len() - 1 {
                let slope = (errors[w] / errors[w + 1]).ln() / 2f64.ln();
                assert!(
                    (slope - order).abs() < 0.25,
                    "{e:?}: slope {slope} between Ts {} and {} (errors {errors:?})",
                    horizon / steps[w] as f64,
                    horizon / steps[w + 1] as f64
                );
            }
        }
    }

    #[test]
    fn methods_agree_as_the_step_shrinks() {
        for chamber in [Chamber::A, Chamber::B] {
            let c = side(chamber);
            for (p, v) in [(2e6, -0.1), (6e6, 0.3), (9e6, 0.0)] {
                let s = step(chamber, p, v, 1e-4);
                let mut a = vec![0.0; c.len()];
                let mut b = vec![0.0; c.len()];
                let mut r = vec![0.0; c.len()];
                Euler {}.predict(&s, &c, &mut a);
                Heun {}.predict(&s, &c, &mut b);
                Rk4 {}.predict(&s, &c, &mut r);
                for j in 0..c.len() {
                    let change = (r[j] - p).abs().max(1.0);
                    assert!((a[j] - r[j]).abs() < 0.05 * change, "{chamber:?} {j}");
                    assert!((b[j] - r[j]).abs() < 1e-3 * change, "{chamber:?} {j}");
                }
            }
        }
    }

    #[test]
    fn derivative_matches_the_flow_law() {
        // d p_hat / d Ts at Ts -> 0 is eq 1 evaluated from the DFCU flow law.
        let g = CylinderGeometry::paper();
        for chamber in [Chamber::A, Chamber::B] {
            let c = side(chamber);
            let (p, v, x) = (3.7e6, 0.13, 0.2);
            let h = 1e-7;
            let s = step(chamber, p, v, h);
            for e in [&Euler {} as &dyn Estimator, &Heun {}, &Rk4 {}] {
                let mut out = vec![0.0; c.len()];
                e.predict(&s, &c, &mut out);
                for (j, &p_next) in out.iter().enumerate() {
                    let no = c.outlet.len();
                    let (i, o) = (j / no, j % no);
                    let q = c.inlet.flow(i, 10e6, p) - c.outlet.flow(o, p, 0.0);
                    let v_rate = g.volume_rate(chamber, v);
                    let rate = 1.5e9 / g.volume(chamber, x) * (q - v_rate);
                    let fd = (p_next - p) / h;
                    assert!(
                        (fd - rate).abs() < 1e-4 * rate.abs().max(1e6),
                        "{e:?} {chamber:?} {j}: {fd} vs {rate}"
                    );
                }
            }
        }
    }

    #[test]
    fn batched_first_stage_equals_rate() {
        let c = side(Chamber::B);
        let s = step(Chamber::B, 5.5e6, -0.2, 4e-3);
        let mut out = vec![0.0; c.len()];
        s.rates(&c, 5.5e6, 0.21, &mut out);
        for (j, &r) in out.iter().enumerate() {
            assert_eq!(r.to_bits(), s.rate(&c, j, 5.5e6, 0.21).to_bits());
        }
    }
}
