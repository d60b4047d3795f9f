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
//! `p~` bracketed on its grid cell by the chord and the tangents at the cell's ends (where
//! no kink of the flow law lies in the cell, so that the law is convex or concave there:
//! a width of the order of the cell squared), else by the values at the cell's ends (the
//! flow law is monotone in the chamber pressure). The searches then predict exactly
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

mod bounds;
use bounds::{heun_bounds, heun_bounds_boxes, heun_bounds_subset, FirstStage};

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
        $crate::forward_estimator_fast_path!(@forward $inner;
            predict_bounds(lower: &mut [f64], upper: &mut [f64]);
            predict_bounds_subset(indices: &[usize], lower: &mut [f64], upper: &mut [f64]);
            predict_bounds_boxes(boxes: &[[f64; 4]], lower: &mut [f64], upper: &mut [f64]);
            predict_subset(indices: &[usize], out: &mut [f64]);
        );
    };
    // Each listed fast-path method of `Estimator`, by its arguments after `step` and
    // `candidates`, calling the same method of the field `$inner`.
    (@forward $inner:ident; $($method:ident($($arg:ident: $ty:ty),*);)*) => {
        $(
            fn $method(
                &self,
                step: &$crate::__private::ChamberStep,
                candidates: &$crate::__private::SideCandidates,
                $($arg: $ty),*
            ) -> bool {
                $crate::__private::Estimator::$method(&self.$inner, step, candidates, $($arg),*)
            }
        )*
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
    /// flow law is evaluated (with its derivative) only at `BOUND_CELLS + 1` pressures
    /// spanning the predictors `p~` of all candidates, and each candidate's inlet and
    /// outlet flows at `p~` are bracketed on its grid cell by the chord and tangents of the
    /// law (a cell free of kinks) or by the law's values at the cell's ends (the law is
    /// monotone in the chamber pressure); every later operation is monotone in the flows.
    /// The bounds are widened by 1e-9 of the magnitudes involved, far above any rounding of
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

    /// [`predict_bounds`](Estimator::predict_bounds) of a subset: the same bounds, with the
    /// grid spanning the subset's predictors only (and the first stage of each candidate
    /// of the subset alone).
    fn predict_bounds_subset(
        &self,
        step: &ChamberStep,
        candidates: &SideCandidates,
        indices: &[usize],
        lower: &mut [f64],
        upper: &mut [f64],
    ) -> bool {
        heun_bounds_subset(step, candidates, indices, lower, upper)
    }

    /// Bounds of groups of candidates: the first stage is monotone in each coefficient
    /// (bit for bit, every rounding being monotone), so over a box of coefficients its
    /// range is at the box's corners, and so is the predictors'; the second stage's unit
    /// flows over the predictors' range are bracketed by the grid of
    /// [`predict_bounds`](Estimator::predict_bounds) (spanning the boxes' predictors) at
    /// the range's ends (the flow law is monotone in the chamber pressure), and the
    /// products with the coefficients by interval arithmetic. Widened as the other bounds.
    fn predict_bounds_boxes(
        &self,
        step: &ChamberStep,
        candidates: &SideCandidates,
        boxes: &[[f64; 4]],
        lower: &mut [f64],
        upper: &mut [f64],
    ) -> bool {
        heun_bounds_boxes(step, candidates, boxes, lower, upper)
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

    /// Sides of the paper's equal valves and of binary valves of `bits` bits whose every
    /// valve has the flow class (`exponent`, `choke_ratio`).
    fn classed_side(
        chamber: Chamber,
        bits: usize,
        exponent: f64,
        choke_ratio: f64,
    ) -> SideCandidates {
        let unit = dh_valves::ValveSpec {
            exponent,
            choke_ratio,
            ..dh_valves::ValveSpec::paper()
        };
        let t = build_tables(&dh_core::PerPath::from_fn(|_| {
            Box::new(dh_valves::Binary {
                bits,
                unit: unit.clone(),
            }) as Box<dyn dh_core::Valve>
        }))
        .unwrap();
        match chamber {
            Chamber::A => SideCandidates::build(Chamber::A, t.pa, t.at).unwrap(),
            Chamber::B => SideCandidates::build(Chamber::B, t.pb, t.bt).unwrap(),
        }
    }

    #[test]
    fn heun_bounds_hold_and_subsets_are_bitwise_equal() {
        let mut r = Lcg(11);
        let sides = [
            side(Chamber::A),
            side(Chamber::B),
            classed_side(Chamber::A, 4, 0.53, 0.3),
            classed_side(Chamber::B, 5, 0.53, 0.3),
            classed_side(Chamber::A, 3, 0.5, 0.3),
            classed_side(Chamber::B, 3, 1.0, 0.3),
            classed_side(Chamber::A, 3, 0.53, 0.0),
            classed_side(Chamber::B, 3, 0.2, 0.8),
        ];
        let (mut widths, mut count) = (0.0, 0);
        for case in 0..3000 {
            let c = &sides[case % sides.len()];
            let mut s = step(c.chamber, r.range(0.0, 10e6), r.range(-0.3, 0.3), 4e-3);
            s.position = r.range(0.0, 0.5);
            s.supply_pressure = r.range(9e6, 21e6);
            s.tank_pressure = if case % 3 == 0 {
                r.range(0.0, 3e6)
            } else {
                0.0
            };
            s.sample_time = [4e-3, 1e-3, 1e-2, 1e-5][case % 4];
            // Now and then extreme pressures: chokes, reverse flow, the floor, and a
            // predictor range holding kinks.
            match case % 9 {
                0 => s.pressure = [0.0, s.supply_pressure, 1.5 * s.supply_pressure][case % 3],
                1 => s.pressure = r.range(1.0, 2.5) * s.supply_pressure,
                2 => s.pressure = r.range(-1e6, 1e6),
                3 => s.pressure = s.supply_pressure * c.inlet.classes[0].choke_ratio,
                _ => {}
            }
            let n = c.len();
            let (mut exact, mut lower, mut upper) = (vec![0.0; n], vec![0.0; n], vec![0.0; n]);
            Heun {}.predict(&s, c, &mut exact);
            assert!(
                Heun {}.predict_bounds(&s, c, &mut lower, &mut upper),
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
                if s.sample_time == 4e-3 && case % sides.len() < 2 {
                    widths += upper[j] - lower[j];
                    count += 1;
                }
            }
            let subset: Vec<usize> = (0..n).filter(|j| (j * 7 + case) % 5 == 0).collect();
            let (mut lo_some, mut hi_some) = (vec![f64::NAN; n], vec![f64::NAN; n]);
            assert!(Heun {}.predict_bounds_subset(&s, c, &subset, &mut lo_some, &mut hi_some));
            for j in 0..n {
                let chosen = subset.binary_search(&j).is_ok();
                assert_eq!(
                    chosen,
                    lo_some[j] <= exact[j] && exact[j] <= hi_some[j],
                    "case {case}, {j}"
                );
            }
            let mut some = vec![f64::NAN; n];
            assert!(Heun {}.predict_subset(&s, c, &subset, &mut some));
            for &j in &subset {
                assert_eq!(some[j].to_bits(), exact[j].to_bits(), "case {case}, {j}");
            }
        }
        // The bounds are useful: on average far narrower than the spread of predictions
        // (the paper's valves, Ts = 4 ms, 8 cells: 8.8 kPa on these random steps).
        let mean = widths / count as f64;
        assert!(mean < 1.5e4, "mean width {mean} Pa");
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
}
