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
//! [`Heun`] also gives guaranteed bounds on its predictions cheaply
//! ([`Estimator::predict_bounds`]): the first stage exactly, the second stage's flow law at
//! only 17 pressures spanning all candidates' predictors `p~`, each candidate's flows at
//! `p~` bracketed by the values at the ends of its grid cell (the flow law is monotone in
//! the chamber pressure). The searches then predict exactly
//! ([`Estimator::predict_subset`], bit for bit as [`Estimator::predict`]) only the few
//! candidates the bounds cannot rule out.
//!
//! ```
//! use dh_controllers::{Estimator, Heun};
//! use dh_core::{build_tables, Chamber, ChamberStep, CylinderGeometry, SideCandidates};
//!
//! let geometry = CylinderGeometry::paper();
//! let tables = build_tables(&dh_valves::paper_equal_4x16()).unwrap();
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

use dh_core::{ChamberStep, ControlContext, Estimator, EstimatorConfig, SideCandidates};

/// Inside an `impl Estimator for Wrapper`, forwards the fast path (`predict_bounds` and
/// `predict_subset`) to the estimator in field `$inner`, so a wrapper that forwards
/// `predict` unchanged (a counter, a logger) keeps the searches' speed. Only for wrappers
/// whose predictions are the inner estimator's, bit for bit: the bounds must bracket what
/// the wrapper's `predict` writes (the conformance kit checks it).
///
/// ```
/// use dh_controllers::{forward_estimator_fast_path, Heun};
/// use dh_core::{ChamberStep, Estimator, SideCandidates};
/// use std::sync::atomic::{AtomicU64, Ordering};
///
/// #[derive(Debug, Default)]
/// struct Counted {
///     inner: Heun,
///     calls: AtomicU64,
/// }
/// impl Clone for Counted {
///     fn clone(&self) -> Self {
///         Self { inner: self.inner, calls: AtomicU64::new(self.calls.load(Ordering::Relaxed)) }
///     }
/// }
/// impl Estimator for Counted {
///     fn predict(&self, step: &ChamberStep, candidates: &SideCandidates, out: &mut [f64]) {
///         self.calls.fetch_add(1, Ordering::Relaxed);
///         self.inner.predict(step, candidates, out)
///     }
///     fn order(&self) -> u32 {
///         self.inner.order()
///     }
///     forward_estimator_fast_path!(inner);
/// }
/// ```
#[macro_export]
macro_rules! forward_estimator_fast_path {
    ($inner:ident) => {
        fn predict_bounds(
            &self,
            step: &$crate::__private::ChamberStep,
            candidates: &$crate::__private::SideCandidates,
            lower: &mut [f64],
            upper: &mut [f64],
        ) -> bool {
            $crate::__private::Estimator::predict_bounds(
                &self.$inner,
                step,
                candidates,
                lower,
                upper,
            )
        }

        fn predict_subset(
            &self,
            step: &$crate::__private::ChamberStep,
            candidates: &$crate::__private::SideCandidates,
            indices: &[usize],
            out: &mut [f64],
        ) -> bool {
            $crate::__private::Estimator::predict_subset(
                &self.$inner,
                step,
                candidates,
                indices,
                out,
            )
        }
    };
}

/// The description of a parameterless estimator: the scenario file's
/// `[controller.estimator] type = "..."`, building the estimator of the same name.
macro_rules! estimator_config {
    ($(#[$meta:meta])* $config:ident, $tag:literal, $runtime:ident) => {
        parameterless_config!(
            $(#[$meta])* $config: EstimatorConfig = $tag,
            |_ctx: &ControlContext<'_>| -> Box<dyn Estimator> { Ok(Box::new($runtime {})) }
        );
    };
}

estimator_config!(
    /// Builds [`Euler`] (`type = "euler"`).
    EulerConfig,
    "euler",
    Euler
);
estimator_config!(
    /// Builds [`Heun`] (`type = "heun"`), the paper's estimator.
    HeunConfig,
    "heun",
    Heun
);
estimator_config!(
    /// Builds [`Rk4`] (`type = "rk4"`).
    Rk4Config,
    "rk4",
    Rk4
);

/// Forward Euler: `p(k+1) = p + Ts f(p, x)`. First order, one evaluation of the flow law per
/// DFCU for the whole batch.
///
/// ```toml
/// type = "euler"
/// ```
///
/// Built by [`EulerConfig`]; it has no parameters, so it may also be constructed directly.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Euler {}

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
///
/// Built by [`HeunConfig`]; it has no parameters, so it may also be constructed directly.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Heun {}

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

    /// Bounds from a pressure grid. The first stage is exact (batched); the second stage's
    /// flow law is evaluated only at `BOUND_CELLS + 1` pressures spanning the predictors
    /// `p~` of all candidates, and each candidate's inlet and outlet flows at `p~` are
    /// bracketed by their values at the ends of its grid cell (the flow law is monotone in
    /// the chamber pressure, and every later operation is monotone in the flows). The
    /// bounds are widened by 1e-9 of the magnitudes involved, far above any rounding of
    /// the exact evaluation. Only for sides whose two DFCUs each have one flow class.
    fn predict_bounds(
        &self,
        step: &ChamberStep,
        candidates: &SideCandidates,
        lower: &mut [f64],
        upper: &mut [f64],
    ) -> bool {
        heun_bounds(step, candidates, lower, upper)
    }

    fn predict_subset(
        &self,
        step: &ChamberStep,
        candidates: &SideCandidates,
        indices: &[usize],
        out: &mut [f64],
    ) -> bool {
        let (p, ts) = (step.pressure, step.sample_time);
        let x_end = step.position + ts * step.velocity;
        let half = 0.5 * ts;
        let first = FirstStage::new(step, candidates);
        for &j in indices {
            let f1 = first.rate(step, candidates, j);
            let f2 = step.rate(candidates, j, p + ts * f1, x_end);
            out[j] = p + half * (f1 + f2);
        }
        true
    }
}

/// The first Heun stage of single candidates, bitwise equal to [`ChamberStep::rates`]:
/// with one flow class per DFCU the two unit flows at the measured pressure are shared.
struct FirstStage {
    units: Option<(f64, f64)>,
}

impl FirstStage {
    fn new(step: &ChamberStep, candidates: &SideCandidates) -> Self {
        let units = match (
            candidates.inlet.classes.as_slice(),
            candidates.outlet.classes.as_slice(),
        ) {
            ([inlet], [outlet]) => Some((
                inlet.unit_flow(step.supply_pressure, step.pressure),
                outlet.unit_flow(step.pressure, step.tank_pressure),
            )),
            _ => None,
        };
        Self { units }
    }

    #[inline]
    fn rate(&self, step: &ChamberStep, candidates: &SideCandidates, j: usize) -> f64 {
        match self.units {
            Some((u_in, u_out)) => {
                let q = candidates.inlet_coefficients[j] * u_in
                    - candidates.outlet_coefficients[j] * u_out;
                step.model
                    .pressure_rate(step.bulk_modulus, q, step.position, step.velocity)
            }
            None => step.rate(candidates, j, step.pressure, step.position),
        }
    }
}

/// Cells of the pressure grid of [`Heun`]'s bounds.
const BOUND_CELLS: usize = 16;

/// Relative widening of [`Heun`]'s bounds.
const BOUND_MARGIN: f64 = 1e-9;

/// The range of the predictors `p~` and the largest magnitudes of the first stage and of
/// the coefficients of one side, for [`heun_bounds`].
struct Extremes {
    lo: f64,
    hi: f64,
    f1_max: f64,
    k_in_max: f64,
    k_out_max: f64,
}

impl Extremes {
    /// From the first stages `f1`, the predictors `p_tilde` and the side's coefficients
    /// (as far as the shortest of them goes, as a zip would); `None` if a predictor is not
    /// finite. The values are those of `f64::min` / `f64::max` folds: with no NaN among
    /// the predictors (else `None`) and non-negative coefficients and magnitudes, a
    /// comparison picks the same value (up to the sign of a zero, which no later use
    /// distinguishes). Two lanes, so that the folds overlap.
    #[inline]
    fn of(f1: &[f64], p_tilde: &[f64], candidates: &SideCandidates) -> Option<Self> {
        #[inline(always)]
        fn lt(a: f64, b: f64) -> f64 {
            if a < b {
                a
            } else {
                b
            }
        }
        /// 0 for a finite `x`, NaN otherwise.
        #[inline(always)]
        #[allow(clippy::eq_op)]
        fn unless_finite(x: f64) -> f64 {
            x - x
        }
        #[inline(always)]
        fn gt(a: f64, b: f64) -> f64 {
            if a > b {
                a
            } else {
                b
            }
        }
        let n = p_tilde
            .len()
            .min(f1.len())
            .min(candidates.inlet_coefficients.len())
            .min(candidates.outlet_coefficients.len());
        let (f1, pt) = (&f1[..n], &p_tilde[..n]);
        let (k_in, k_out) = (
            &candidates.inlet_coefficients[..n],
            &candidates.outlet_coefficients[..n],
        );
        let (mut lo0, mut lo1) = (f64::INFINITY, f64::INFINITY);
        let (mut hi0, mut hi1) = (f64::NEG_INFINITY, f64::NEG_INFINITY);
        let (mut f0, mut f1m) = (0.0f64, 0.0f64);
        let (mut i0, mut i1) = (0.0f64, 0.0f64);
        let (mut o0, mut o1) = (0.0f64, 0.0f64);
        // The sums stay 0 while every predictor is finite.
        let (mut z0, mut z1) = (0.0f64, 0.0f64);
        let pairs = n / 2;
        for j in 0..pairs {
            let (a, b) = (2 * j, 2 * j + 1);
            lo0 = lt(pt[a], lo0);
            lo1 = lt(pt[b], lo1);
            hi0 = gt(pt[a], hi0);
            hi1 = gt(pt[b], hi1);
            f0 = gt(f1[a].abs(), f0);
            f1m = gt(f1[b].abs(), f1m);
            i0 = gt(k_in[a], i0);
            i1 = gt(k_in[b], i1);
            o0 = gt(k_out[a], o0);
            o1 = gt(k_out[b], o1);
            z0 += unless_finite(pt[a]);
            z1 += unless_finite(pt[b]);
        }
        if n % 2 == 1 {
            let a = n - 1;
            lo0 = lt(pt[a], lo0);
            hi0 = gt(pt[a], hi0);
            f0 = gt(f1[a].abs(), f0);
            i0 = gt(k_in[a], i0);
            o0 = gt(k_out[a], o0);
            z0 += unless_finite(pt[a]);
        }
        if z0 + z1 != 0.0 {
            return None;
        }
        Some(Self {
            lo: lt(lo1, lo0),
            hi: gt(hi1, hi0),
            f1_max: gt(f1m, f0),
            k_in_max: gt(i1, i0),
            k_out_max: gt(o1, o0),
        })
    }
}

fn heun_bounds(
    step: &ChamberStep,
    candidates: &SideCandidates,
    lower: &mut [f64],
    upper: &mut [f64],
) -> bool {
    let ([inlet], [outlet]) = (
        candidates.inlet.classes.as_slice(),
        candidates.outlet.classes.as_slice(),
    ) else {
        return false;
    };
    let (p, ts, v) = (step.pressure, step.sample_time, step.velocity);
    let x_end = step.position + ts * v;
    let half = 0.5 * ts;
    // `ChamberModel::pressure_rate` at `x_end` is `gain * (q - volume_flow)`, bit for bit;
    // it is monotone in the flow `q` only if the chamber's volume is positive.
    let gain = step.bulk_modulus / step.model.volume(x_end);
    let volume_flow = step.model.volume_slope * v;
    if !(p.is_finite() && half > 0.0 && gain > 0.0 && gain.is_finite() && volume_flow.is_finite()) {
        return false;
    }
    // The exact first stage, as `predict` computes it, into `lower`; the predictors p~
    // into `upper`, with their range and the magnitudes that set the margin.
    step.rates(candidates, p, step.position, lower);
    if lower.is_empty() {
        return false;
    }
    for (pt, &f1) in upper.iter_mut().zip(lower.iter()) {
        *pt = p + ts * f1;
    }
    let Some(Extremes {
        lo,
        hi,
        f1_max,
        k_in_max,
        k_out_max,
    }) = Extremes::of(lower, upper, candidates)
    else {
        return false;
    };
    // The grid `g[k] = lo + k delta`, ending exactly at `hi`, and the unit flows there.
    let delta = (hi - lo) / BOUND_CELLS as f64;
    let scale = if delta > 0.0 { 1.0 / delta } else { 0.0 };
    let mut grid = [0.0; BOUND_CELLS + 1];
    let mut u_in = [0.0; BOUND_CELLS + 1];
    let mut u_out = [0.0; BOUND_CELLS + 1];
    let (mut u_in_max, mut u_out_max) = (0.0f64, 0.0f64);
    for k in 0..=BOUND_CELLS {
        let g = if k == BOUND_CELLS {
            hi
        } else {
            lo + k as f64 * delta
        };
        grid[k] = g;
        u_in[k] = inlet.unit_flow(step.supply_pressure, g);
        u_out[k] = outlet.unit_flow(g, step.tank_pressure);
        u_in_max = u_in_max.max(u_in[k].abs());
        u_out_max = u_out_max.max(u_out[k].abs());
    }
    // One margin for the side, from the largest magnitude of every term of the
    // prediction: it covers any rounding of the exact evaluation (of the order of 1e-16 of
    // these magnitudes) with a wide reserve.
    let flows = k_in_max * u_in_max + k_out_max * u_out_max + volume_flow.abs();
    let margin = BOUND_MARGIN * (p.abs() + half * (f1_max + gain * flows));
    if !margin.is_finite() {
        return false;
    }
    for (((l, u), &k_in), &k_out) in lower
        .iter_mut()
        .zip(upper.iter_mut())
        .zip(&candidates.inlet_coefficients)
        .zip(&candidates.outlet_coefficients)
    {
        let (f1, p_tilde) = (*l, *u);
        // The cell [g[k], g[k + 1]] holding p~.
        // `(e as usize).min(BOUND_CELLS - 1)`, bit for bit (NaN and negatives to 0, the
        // cast saturating), through the cheaper signed cast.
        let mut k = (((p_tilde - lo) * scale) as i64).clamp(0, BOUND_CELLS as i64 - 1) as usize;
        while k > 0 && p_tilde < grid[k] {
            k -= 1;
        }
        while k + 1 < BOUND_CELLS && p_tilde > grid[k + 1] {
            k += 1;
        }
        // No change (k < BOUND_CELLS already); it spares the bounds checks below.
        let k = k.min(BOUND_CELLS - 1);
        // Inflow falls and outflow rises with the chamber pressure.
        let q_hi = k_in * u_in[k] - k_out * u_out[k];
        let q_lo = k_in * u_in[k + 1] - k_out * u_out[k + 1];
        let f2_hi = gain * (q_hi - volume_flow);
        let f2_lo = gain * (q_lo - volume_flow);
        *l = p + half * (f1 + f2_lo) - margin;
        *u = p + half * (f1 + f2_hi) + margin;
    }
    true
}

/// The classical fourth-order Runge-Kutta step over one sample, with the position advancing
/// at the constant velocity inside the step. Fourth order, four evaluations per candidate
/// (the first one batched).
///
/// ```toml
/// type = "rk4"
/// ```
///
/// Built by [`Rk4Config`]; it has no parameters, so it may also be constructed directly.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Rk4 {}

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
    use dh_core::fixtures::Lcg;
    use dh_core::{build_tables, Chamber, CylinderGeometry};

    fn side(chamber: Chamber) -> SideCandidates {
        let t = build_tables(&dh_valves::paper_equal_4x16()).unwrap();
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

    #[test]
    fn a_forwarding_wrapper_keeps_the_fast_path_and_its_results() {
        #[derive(Debug, Clone, Default)]
        struct Wrapped {
            inner: Heun,
        }
        impl Estimator for Wrapped {
            fn predict(&self, step: &ChamberStep, candidates: &SideCandidates, out: &mut [f64]) {
                self.inner.predict(step, candidates, out)
            }
            fn order(&self) -> u32 {
                self.inner.order()
            }
            crate::forward_estimator_fast_path!(inner);
        }
        #[derive(Debug, Clone, Default)]
        struct Plain {
            inner: Heun,
        }
        impl Estimator for Plain {
            fn predict(&self, step: &ChamberStep, candidates: &SideCandidates, out: &mut [f64]) {
                self.inner.predict(step, candidates, out)
            }
            fn order(&self) -> u32 {
                2
            }
        }
        let (c, s) = (side(Chamber::A), step(Chamber::A, 4e6, 0.1, 4e-3));
        let n = c.len();
        let (mut lo, mut hi, mut lo2, mut hi2) =
            (vec![0.0; n], vec![0.0; n], vec![0.0; n], vec![0.0; n]);
        // Without the macro the wrapper silently loses the bounds; with it, it has Heun's.
        assert!(!Plain::default().predict_bounds(&s, &c, &mut lo, &mut hi));
        assert!(Wrapped::default().predict_bounds(&s, &c, &mut lo, &mut hi));
        assert!(Heun {}.predict_bounds(&s, &c, &mut lo2, &mut hi2));
        assert_eq!((lo, hi), (lo2, hi2));
        let (mut a, mut b) = (vec![0.0; n], vec![0.0; n]);
        assert!(Wrapped::default().predict_subset(&s, &c, &[0, 7, n - 1], &mut a));
        Heun {}.predict(&s, &c, &mut b);
        for j in [0, 7, n - 1] {
            assert_eq!(a[j].to_bits(), b[j].to_bits());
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

    #[test]
    fn heun_bounds_hold_and_subsets_are_bitwise_equal() {
        let mut r = Lcg(11);
        let binary = build_tables(&dh_valves::binary_4x4()).unwrap();
        let binary_b = SideCandidates::build(Chamber::B, binary.pb, binary.bt).unwrap();
        let (mut widths, mut count) = (0.0, 0);
        for case in 0..400 {
            let chamber = if case % 2 == 0 {
                Chamber::A
            } else {
                Chamber::B
            };
            let c = if case % 3 == 0 && chamber == Chamber::B {
                binary_b.clone()
            } else {
                side(chamber)
            };
            let mut s = step(chamber, r.range(0.0, 10e6), r.range(-0.3, 0.3), 4e-3);
            s.position = r.range(0.0, 0.5);
            s.supply_pressure = r.range(9e6, 21e6);
            s.tank_pressure = if case % 5 == 0 {
                r.range(0.0, 5e5)
            } else {
                0.0
            };
            // Now and then extreme pressures: chokes, reverse flow, the floor.
            if case % 7 == 0 {
                s.pressure = [0.0, s.supply_pressure, 1.5 * s.supply_pressure][case % 3];
            }
            let n = c.len();
            let (mut exact, mut lower, mut upper) = (vec![0.0; n], vec![0.0; n], vec![0.0; n]);
            Heun {}.predict(&s, &c, &mut exact);
            assert!(
                Heun {}.predict_bounds(&s, &c, &mut lower, &mut upper),
                "case {case}"
            );
            for j in 0..n {
                assert!(
                    lower[j] <= exact[j] && exact[j] <= upper[j],
                    "case {case}, candidate {j}: {} <= {} <= {}",
                    lower[j],
                    exact[j],
                    upper[j]
                );
                widths += upper[j] - lower[j];
                count += 1;
            }
            let subset: Vec<usize> = (0..n).filter(|j| (j * 7 + case) % 5 == 0).collect();
            let mut some = vec![f64::NAN; n];
            assert!(Heun {}.predict_subset(&s, &c, &subset, &mut some));
            for &j in &subset {
                assert_eq!(some[j].to_bits(), exact[j].to_bits(), "case {case}, {j}");
            }
        }
        // The bounds are useful: on average far narrower than the spread of predictions.
        let mean = widths / count as f64;
        assert!(mean < 1e5, "mean width {mean} Pa");
    }

    #[test]
    fn heun_bounds_refuse_what_they_cannot_bound() {
        let c = side(Chamber::A);
        let n = c.len();
        let (mut lower, mut upper) = (vec![0.0; n], vec![0.0; n]);
        let mut s = step(Chamber::A, f64::NAN, 0.0, 4e-3);
        assert!(!Heun {}.predict_bounds(&s, &c, &mut lower, &mut upper));
        s.pressure = 5e6;
        // The chamber volume at the end of the step is not positive.
        s.position = -1.0;
        assert!(!Heun {}.predict_bounds(&s, &c, &mut lower, &mut upper));
        // Euler and RK4 have no bounds and predict no subsets.
        s.position = 0.2;
        assert!(!Euler {}.predict_bounds(&s, &c, &mut lower, &mut upper));
        assert!(!Rk4 {}.predict_subset(&s, &c, &[0], &mut lower));
        // Two flow classes in a DFCU: no bounds either.
        let mut valve = dh_valves::Custom::paper_with_faulty(3, &[]);
        valve.valves[0].spec.exponent = 0.5;
        let mixed = build_tables(&dh_core::PerPath::from_fn(|_| {
            Box::new(valve.clone()) as Box<dyn dh_core::Valve>
        }))
        .unwrap();
        let c = SideCandidates::build(Chamber::A, mixed.pa, mixed.at).unwrap();
        let n = c.len();
        let (mut lower, mut upper, mut out) = (vec![0.0; n], vec![0.0; n], vec![0.0; n]);
        assert!(!Heun {}.predict_bounds(&s, &c, &mut lower, &mut upper));
        // Its subsets are still exact.
        Heun {}.predict(&s, &c, &mut out);
        let mut some = vec![0.0; n];
        assert!(Heun {}.predict_subset(&s, &c, &[1, n - 1], &mut some));
        assert_eq!(some[1].to_bits(), out[1].to_bits());
        assert_eq!(some[n - 1].to_bits(), out[n - 1].to_bits());
    }

    /// [`heun_bounds`] as it was before its folds were split out and its cast made signed:
    /// the reference the faster one must equal bit for bit.
    fn reference_bounds(
        step: &ChamberStep,
        candidates: &SideCandidates,
        lower: &mut [f64],
        upper: &mut [f64],
    ) -> bool {
        let ([inlet], [outlet]) = (
            candidates.inlet.classes.as_slice(),
            candidates.outlet.classes.as_slice(),
        ) else {
            return false;
        };
        let (p, ts, v) = (step.pressure, step.sample_time, step.velocity);
        let x_end = step.position + ts * v;
        let half = 0.5 * ts;
        let gain = step.bulk_modulus / step.model.volume(x_end);
        let volume_flow = step.model.volume_slope * v;
        if !(p.is_finite()
            && half > 0.0
            && gain > 0.0
            && gain.is_finite()
            && volume_flow.is_finite())
        {
            return false;
        }
        step.rates(candidates, p, step.position, lower);
        let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
        let (mut f1_max, mut k_in_max, mut k_out_max) = (0.0f64, 0.0f64, 0.0f64);
        let mut finite = true;
        for (((&f1, pt), &k_in), &k_out) in lower
            .iter()
            .zip(upper.iter_mut())
            .zip(&candidates.inlet_coefficients)
            .zip(&candidates.outlet_coefficients)
        {
            let p_tilde = p + ts * f1;
            *pt = p_tilde;
            finite &= p_tilde.is_finite();
            lo = lo.min(p_tilde);
            hi = hi.max(p_tilde);
            f1_max = f1_max.max(f1.abs());
            k_in_max = k_in_max.max(k_in);
            k_out_max = k_out_max.max(k_out);
        }
        if !finite || lower.is_empty() {
            return false;
        }
        let delta = (hi - lo) / BOUND_CELLS as f64;
        let scale = if delta > 0.0 { 1.0 / delta } else { 0.0 };
        let mut grid = [0.0; BOUND_CELLS + 1];
        let mut u_in = [0.0; BOUND_CELLS + 1];
        let mut u_out = [0.0; BOUND_CELLS + 1];
        let (mut u_in_max, mut u_out_max) = (0.0f64, 0.0f64);
        for k in 0..=BOUND_CELLS {
            let g = if k == BOUND_CELLS {
                hi
            } else {
                lo + k as f64 * delta
            };
            grid[k] = g;
            u_in[k] = inlet.unit_flow(step.supply_pressure, g);
            u_out[k] = outlet.unit_flow(g, step.tank_pressure);
            u_in_max = u_in_max.max(u_in[k].abs());
            u_out_max = u_out_max.max(u_out[k].abs());
        }
        let flows = k_in_max * u_in_max + k_out_max * u_out_max + volume_flow.abs();
        let margin = BOUND_MARGIN * (p.abs() + half * (f1_max + gain * flows));
        if !margin.is_finite() {
            return false;
        }
        for (((l, u), &k_in), &k_out) in lower
            .iter_mut()
            .zip(upper.iter_mut())
            .zip(&candidates.inlet_coefficients)
            .zip(&candidates.outlet_coefficients)
        {
            let (f1, p_tilde) = (*l, *u);
            let mut k = (((p_tilde - lo) * scale) as usize).min(BOUND_CELLS - 1);
            while k > 0 && p_tilde < grid[k] {
                k -= 1;
            }
            while k + 1 < BOUND_CELLS && p_tilde > grid[k + 1] {
                k += 1;
            }
            let q_hi = k_in * u_in[k] - k_out * u_out[k];
            let q_lo = k_in * u_in[k + 1] - k_out * u_out[k + 1];
            let f2_hi = gain * (q_hi - volume_flow);
            let f2_lo = gain * (q_lo - volume_flow);
            *l = p + half * (f1 + f2_lo) - margin;
            *u = p + half * (f1 + f2_hi) + margin;
        }
        true
    }

    #[test]
    fn heun_bounds_are_bitwise_those_of_the_reference() {
        let mut r = Lcg(29);
        let binary = build_tables(&dh_valves::binary_4x4()).unwrap();
        let sides = [
            side(Chamber::A),
            side(Chamber::B),
            SideCandidates::build(Chamber::A, binary.pa, binary.at).unwrap(),
            SideCandidates::build(Chamber::B, binary.pb, binary.bt).unwrap(),
        ];
        for case in 0..2000 {
            let c = &sides[case % sides.len()];
            let mut s = step(c.chamber, r.range(0.0, 12e6), r.range(-0.4, 0.4), 4e-3);
            s.position = r.range(0.0, 0.5);
            s.supply_pressure = r.range(5e6, 21e6);
            s.tank_pressure = if case % 5 == 0 {
                r.range(0.0, 5e5)
            } else {
                0.0
            };
            match case % 11 {
                // Grid edge cases: every candidate at rest at one pressure, the floor,
                // supply, a tiny step.
                0 => s.velocity = 0.0,
                1 => s.pressure = 0.0,
                2 => s.pressure = s.supply_pressure,
                3 => s.sample_time = 1e-12,
                4 => s.pressure = f64::NAN,
                _ => {}
            }
            let n = c.len();
            let (mut lo, mut hi, mut lo2, mut hi2) =
                (vec![0.0; n], vec![0.0; n], vec![0.0; n], vec![0.0; n]);
            let ok = Heun {}.predict_bounds(&s, c, &mut lo, &mut hi);
            assert_eq!(
                ok,
                reference_bounds(&s, c, &mut lo2, &mut hi2),
                "case {case}"
            );
            if ok {
                for j in 0..n {
                    assert_eq!(lo[j].to_bits(), lo2[j].to_bits(), "case {case}, {j}");
                    assert_eq!(hi[j].to_bits(), hi2[j].to_bits(), "case {case}, {j}");
                }
            }
        }
    }
}
