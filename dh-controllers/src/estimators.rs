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

use dh_core::{ChamberStep, ControlContext, Estimator, EstimatorConfig, FlowClass, SideCandidates};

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

        fn predict_bounds_subset(
            &self,
            step: &$crate::__private::ChamberStep,
            candidates: &$crate::__private::SideCandidates,
            indices: &[usize],
            lower: &mut [f64],
            upper: &mut [f64],
        ) -> bool {
            $crate::__private::Estimator::predict_bounds_subset(
                &self.$inner,
                step,
                candidates,
                indices,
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

    #[inline(always)]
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

/// Cells of the grid of [`Heun`]'s bounds for at most `SMALL_SIDE` candidates: fewer
/// evaluations of the flow law, where their cost is not shared by many candidates.
const SMALL_SIDE_CELLS: usize = 8;

/// See [`SMALL_SIDE_CELLS`].
const SMALL_SIDE: usize = 400;

/// Relative widening of [`Heun`]'s bounds.
const BOUND_MARGIN: f64 = 1e-9;

/// The range of the predictors `p~` and the largest magnitudes of the first stage and of
/// the coefficients of the candidates bounded, for [`heun_bounds`].
struct Extremes {
    lo: f64,
    hi: f64,
    f1_max: f64,
    k_in_max: f64,
    k_out_max: f64,
}

#[inline(always)]
fn lt(a: f64, b: f64) -> f64 {
    if a < b {
        a
    } else {
        b
    }
}

#[inline(always)]
fn gt(a: f64, b: f64) -> f64 {
    if a > b {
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

/// Lanes of the folds of [`Extremes::of`], so that they vectorise.
const FOLD_LANES: usize = 4;

impl Extremes {
    /// From the first stages `f1`, the predictors `p_tilde` and the side's coefficients
    /// (as far as the shortest of them goes, as a zip would); `None` if a predictor is not
    /// finite. The values are those of `f64::min` / `f64::max` folds: with no NaN among
    /// the predictors (else `None`) and non-negative coefficients and magnitudes, a
    /// comparison picks the same value (up to the sign of a zero, which no later use
    /// distinguishes). In `FOLD_LANES` independent lanes, so that the folds vectorise.
    #[inline]
    fn of(f1: &[f64], p_tilde: &[f64], candidates: &SideCandidates) -> Option<Self> {
        const L: usize = FOLD_LANES;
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
        let (mut lo, mut hi) = ([f64::INFINITY; L], [f64::NEG_INFINITY; L]);
        let (mut fm, mut im, mut om, mut z) = ([0.0f64; L], [0.0f64; L], [0.0f64; L], [0.0f64; L]);
        // The sums stay 0 while every predictor is finite.
        for (((f, p), i), o) in f1
            .chunks_exact(L)
            .zip(pt.chunks_exact(L))
            .zip(k_in.chunks_exact(L))
            .zip(k_out.chunks_exact(L))
        {
            for l in 0..L {
                lo[l] = lt(p[l], lo[l]);
                hi[l] = gt(p[l], hi[l]);
                fm[l] = gt(f[l].abs(), fm[l]);
                im[l] = gt(i[l], im[l]);
                om[l] = gt(o[l], om[l]);
                z[l] += unless_finite(p[l]);
            }
        }
        let tail = n / L * L;
        let mut e = Self {
            lo: f64::INFINITY,
            hi: f64::NEG_INFINITY,
            f1_max: 0.0,
            k_in_max: 0.0,
            k_out_max: 0.0,
        };
        let mut zero = 0.0;
        for j in tail..n {
            zero += e.add(f1[j], pt[j], k_in[j], k_out[j]);
        }
        for l in 0..L {
            e.lo = lt(lo[l], e.lo);
            e.hi = gt(hi[l], e.hi);
            e.f1_max = gt(fm[l], e.f1_max);
            e.k_in_max = gt(im[l], e.k_in_max);
            e.k_out_max = gt(om[l], e.k_out_max);
            zero += z[l];
        }
        (zero == 0.0).then_some(e)
    }

    /// Takes one candidate into the folds; 0 if its predictor is finite, else NaN.
    #[inline(always)]
    fn add(&mut self, f1: f64, p_tilde: f64, k_in: f64, k_out: f64) -> f64 {
        self.lo = lt(p_tilde, self.lo);
        self.hi = gt(p_tilde, self.hi);
        self.f1_max = gt(f1.abs(), self.f1_max);
        self.k_in_max = gt(k_in, self.k_in_max);
        self.k_out_max = gt(k_out, self.k_out_max);
        unless_finite(p_tilde)
    }
}

/// What [`heun_bounds`] needs of one step: the second stage's gain (`pressure_rate` at
/// the end of the step is `gain * (q - volume_flow)`, bit for bit), and the step's terms.
#[derive(Clone, Copy)]
struct SecondStage {
    p: f64,
    ts: f64,
    half: f64,
    gain: f64,
    volume_flow: f64,
}

impl SecondStage {
    /// `None` when the bounds cannot be computed: the pressure or the rate not finite, a
    /// step that is not positive, or a chamber volume at the end of the step that is not
    /// positive (the rate is monotone in the flow only for a positive volume).
    fn new(step: &ChamberStep) -> Option<Self> {
        let (p, ts, v) = (step.pressure, step.sample_time, step.velocity);
        let x_end = step.position + ts * v;
        let half = 0.5 * ts;
        let gain = step.bulk_modulus / step.model.volume(x_end);
        let volume_flow = step.model.volume_slope * v;
        (p.is_finite() && half > 0.0 && gain > 0.0 && gain.is_finite() && volume_flow.is_finite())
            .then_some(Self {
                p,
                ts,
                half,
                gain,
                volume_flow,
            })
    }
}

/// The grid of [`heun_bounds`] over the range of the predictors, its cells' bounds of the
/// unit flows, and the margin.
struct Grid {
    second: SecondStage,
    lo: f64,
    scale: f64,
    /// The number of cells used, at most `BOUND_CELLS`.
    n: usize,
    grid: [f64; BOUND_CELLS + 1],
    cells: [Cell; BOUND_CELLS],
    margin: f64,
}

impl Grid {
    /// The grid of `n` cells (at most `BOUND_CELLS`) for the extremes `e`; `None` if the
    /// margin is not finite.
    fn new(
        n: usize,
        step: &ChamberStep,
        classes: (&FlowClass, &FlowClass),
        second: SecondStage,
        e: &Extremes,
    ) -> Option<Self> {
        let (inlet, outlet) = classes;
        let (lo, hi) = (e.lo, e.hi);
        // The grid `g[k] = lo + k delta`, ending exactly at `hi`, and on each cell the
        // bounds of the two unit flows.
        let n = n.clamp(1, BOUND_CELLS);
        let delta = (hi - lo) / n as f64;
        let scale = if delta > 0.0 { 1.0 / delta } else { 0.0 };
        let mut grid = [0.0; BOUND_CELLS + 1];
        let mut at_in = [(0.0, 0.0); BOUND_CELLS + 1];
        let mut at_out = [(0.0, 0.0); BOUND_CELLS + 1];
        let (mut u_in_max, mut u_out_max) = (0.0f64, 0.0f64);
        for k in 0..=n {
            let g = if k == n { hi } else { lo + k as f64 * delta };
            grid[k] = g;
            // The inlet's chamber port is Y, the outlet's X.
            let (u, _, d) = inlet.unit_flow_with_slopes(step.supply_pressure, g);
            at_in[k] = (u, d);
            let (v, d, _) = outlet.unit_flow_with_slopes(g, step.tank_pressure);
            at_out[k] = (v, d);
            u_in_max = u_in_max.max(u.abs());
            u_out_max = u_out_max.max(v.abs());
        }
        let kinks_in = inlet.kinks(step.supply_pressure);
        let kinks_out = outlet.kinks(step.tank_pressure);
        let mut cells = [Cell::default(); BOUND_CELLS];
        for (k, cell) in cells.iter_mut().enumerate().take(n) {
            let (g0, g1) = (grid[k], grid[k + 1]);
            let (u_in, s_in, in_lo, in_hi) =
                UnitBound::of(g0, g1, at_in[k], at_in[k + 1], &kinks_in);
            let (u_out, s_out, out_lo, out_hi) =
                UnitBound::of(g0, g1, at_out[k], at_out[k + 1], &kinks_out);
            *cell = Cell {
                start: g0,
                u_in,
                s_in,
                in_lo,
                in_hi,
                u_out,
                s_out,
                out_lo,
                out_hi,
            };
        }
        // One margin for the side, from the largest magnitude of every term of the
        // prediction: it covers any rounding of the exact evaluation and of the bounds (of
        // the order of 1e-16 of these magnitudes; a cell's offsets are at most twice the
        // largest unit flow, see `UnitBound`) with a wide reserve.
        let SecondStage {
            p,
            half,
            gain,
            volume_flow,
            ..
        } = second;
        let flows = e.k_in_max * u_in_max + e.k_out_max * u_out_max + volume_flow.abs();
        let margin = BOUND_MARGIN * (p.abs() + half * (e.f1_max + gain * flows));
        margin.is_finite().then_some(Self {
            second,
            n,
            lo,
            scale,
            grid,
            cells,
            margin,
        })
    }

    /// The bounds `(lower, upper)` of the prediction of a candidate of coefficients
    /// `k_in`, `k_out`, first stage `f1` and predictor `p_tilde` (within the grid's range).
    #[inline(always)]
    fn bound(&self, f1: f64, p_tilde: f64, k_in: f64, k_out: f64) -> (f64, f64) {
        let grid = &self.grid;
        // The cell [g[k], g[k + 1]] holding p~.
        // `(e as usize).min(n - 1)`, bit for bit (NaN and negatives to 0, the cast
        // saturating), through the cheaper signed cast.
        let n = self.n;
        let mut k = (((p_tilde - self.lo) * self.scale) as i64).clamp(0, n as i64 - 1) as usize;
        while k > 0 && p_tilde < grid[k] {
            k -= 1;
        }
        while k + 1 < n && p_tilde > grid[k + 1] {
            k += 1;
        }
        // No change (k < n <= BOUND_CELLS already); it spares the bounds checks below.
        let c = &self.cells[k.min(BOUND_CELLS - 1)];
        let dt = p_tilde - c.start;
        let u_in = c.u_in + c.s_in * dt;
        let u_out = c.u_out + c.s_out * dt;
        // The net flow is increasing in the inflow, decreasing in the outflow.
        let q_hi = k_in * (u_in + c.in_hi) - k_out * (u_out + c.out_lo);
        let q_lo = k_in * (u_in + c.in_lo) - k_out * (u_out + c.out_hi);
        let SecondStage {
            p,
            half,
            gain,
            volume_flow,
            ..
        } = self.second;
        let f2_hi = gain * (q_hi - volume_flow);
        let f2_lo = gain * (q_lo - volume_flow);
        (
            p + half * (f1 + f2_lo) - self.margin,
            p + half * (f1 + f2_hi) + self.margin,
        )
    }
}

/// The cells of the grid for bounding `m` candidates.
fn cells_for(m: usize) -> usize {
    if m <= SMALL_SIDE {
        SMALL_SIDE_CELLS
    } else {
        BOUND_CELLS
    }
}

/// The single flow classes of the side's two DFCUs, if each has one.
fn single_classes(candidates: &SideCandidates) -> Option<(&FlowClass, &FlowClass)> {
    match (
        candidates.inlet.classes.as_slice(),
        candidates.outlet.classes.as_slice(),
    ) {
        ([inlet], [outlet]) => Some((inlet, outlet)),
        _ => None,
    }
}

/// [`Heun::predict_bounds`].
fn heun_bounds(
    step: &ChamberStep,
    candidates: &SideCandidates,
    lower: &mut [f64],
    upper: &mut [f64],
) -> bool {
    let (Some(classes), Some(second)) = (single_classes(candidates), SecondStage::new(step)) else {
        return false;
    };
    let (p, ts) = (second.p, second.ts);
    // The exact first stage, as `predict` computes it, into `lower`; the predictors p~
    // into `upper`, with their range and the magnitudes that set the margin.
    step.rates(candidates, p, step.position, lower);
    if lower.is_empty() {
        return false;
    }
    for (pt, &f1) in upper.iter_mut().zip(lower.iter()) {
        *pt = p + ts * f1;
    }
    let Some(grid) = Extremes::of(lower, upper, candidates)
        .and_then(|e| Grid::new(cells_for(lower.len()), step, classes, second, &e))
    else {
        return false;
    };
    for (((l, u), &k_in), &k_out) in lower
        .iter_mut()
        .zip(upper.iter_mut())
        .zip(&candidates.inlet_coefficients)
        .zip(&candidates.outlet_coefficients)
    {
        (*l, *u) = grid.bound(*l, *u, k_in, k_out);
    }
    true
}

/// Whether every candidate's prediction is surely finite (the promise of
/// [`Estimator::predict_bounds_subset`]), from the largest coefficients of the side's DFCU
/// tables (those of its candidates): with finite inputs, `|f1| <= gain_1 (K_in |u_in| +
/// K_out |u_out| + |V' v|)` at the measured pressure, so `|p~| <= |p| + Ts |f1|`; a unit
/// flow at `p~` is at most `max(|p~|, p_S, p_T, 1)` (`x <= 1`), so the second stage is
/// bounded likewise. Every bound below `1e100` leaves no room for an overflow.
fn every_prediction_finite(
    step: &ChamberStep,
    candidates: &SideCandidates,
    second: &SecondStage,
) -> bool {
    const LIMIT: f64 = 1e100;
    let max_of = |v: &[f64]| v.iter().fold(0.0f64, |m, &k| m.max(k.abs()));
    let (k_in, k_out) = (
        max_of(&candidates.inlet.coefficients),
        max_of(&candidates.outlet.coefficients),
    );
    let (p, ts) = (second.p, second.ts);
    let (ps, pt) = (step.supply_pressure.abs(), step.tank_pressure.abs());
    let gain_1 = step.bulk_modulus / step.model.volume(step.position);
    let flow_at = |pressure: f64| {
        let u = pressure.max(ps).max(pt).max(1.0);
        k_in * u + k_out * u + second.volume_flow.abs()
    };
    let f1 = gain_1.abs() * flow_at(p.abs());
    let p_tilde = p.abs() + ts * f1;
    let f2 = second.gain * flow_at(p_tilde);
    let all = [
        k_in,
        k_out,
        ps,
        pt,
        gain_1,
        f1,
        p_tilde,
        f2,
        p.abs() + ts * (f1 + f2),
    ];
    all.iter().all(|&v| v < LIMIT)
}

/// [`Heun::predict_bounds_subset`]: [`heun_bounds`] of the candidates `indices` only, with
/// the grid over their predictors.
fn heun_bounds_subset(
    step: &ChamberStep,
    candidates: &SideCandidates,
    indices: &[usize],
    lower: &mut [f64],
    upper: &mut [f64],
) -> bool {
    let (Some(classes), Some(second)) = (single_classes(candidates), SecondStage::new(step)) else {
        return false;
    };
    let (p, ts) = (second.p, second.ts);
    if !every_prediction_finite(step, candidates, &second) {
        return false;
    }
    if indices.is_empty() {
        return true;
    }
    let first = FirstStage::new(step, candidates);
    let (k_in, k_out) = (
        &candidates.inlet_coefficients,
        &candidates.outlet_coefficients,
    );
    let mut e = Extremes {
        lo: f64::INFINITY,
        hi: f64::NEG_INFINITY,
        f1_max: 0.0,
        k_in_max: 0.0,
        k_out_max: 0.0,
    };
    let mut zero = 0.0;
    for &j in indices {
        // `rate` of the first stage is bitwise `rates`' (see `FirstStage`).
        let f1 = first.rate(step, candidates, j);
        let pt = p + ts * f1;
        (lower[j], upper[j]) = (f1, pt);
        zero += e.add(f1, pt, k_in[j], k_out[j]);
    }
    if zero != 0.0 {
        return false;
    }
    let Some(grid) = Grid::new(cells_for(indices.len()), step, classes, second, &e) else {
        return false;
    };
    for &j in indices {
        (lower[j], upper[j]) = grid.bound(lower[j], upper[j], k_in[j], k_out[j]);
    }
    true
}

/// One grid cell of [`heun_bounds`]: each unit flow at a pressure `p~` of the cell lies in
/// `[u + s (p~ - start) + lo, u + s (p~ - start) + hi]` (see [`UnitBound::of`]).
#[derive(Debug, Clone, Copy, Default)]
struct Cell {
    /// The cell's first grid pressure.
    start: f64,
    /// The inlet's line (value at `start`, slope) and offsets.
    u_in: f64,
    s_in: f64,
    in_lo: f64,
    in_hi: f64,
    /// The outlet's.
    u_out: f64,
    s_out: f64,
    out_lo: f64,
    out_hi: f64,
}

/// The bounds of a unit flow on one grid cell.
struct UnitBound;

impl UnitBound {
    /// For the unit flow `u(p)` of one DFCU on the cell `[g0, g1]`, from its values and
    /// derivatives at the ends (`(u0, d0)`, `(u1, d1)`) and the law's kinks: a line
    /// `(a, s)` (value at `g0`, slope) and offsets `lo <= 0 <= hi` with
    /// `a + s (p - g0) + lo <= u(p) <= a + s (p - g0) + hi` on the cell, up to rounding of
    /// the order of 1e-16 of the largest `|u|` (which the margin of [`heun_bounds`]
    /// covers). The narrower of:
    ///
    /// * monotone: `s = 0`, `a = u0`, `[a + lo, a + hi] = [min(u0, u1), max(u0, u1)]`.
    ///   Valid on every cell: the flow law is monotone in the chamber pressure.
    /// * chord: `s = (u1 - u0) / h` (`h = g1 - g0`), `a = u0`, only on a cell that no kink
    ///   touches (the kinks widened by 1e-12 of their magnitude, so that rounding of the
    ///   kinks or of the grid never puts one just outside). There `u` is smooth with one
    ///   sign of curvature ([`FlowClass::kinks`](dh_core::FlowClass::kinks)): concave
    ///   where the flow is positive, convex where it is negative (the sign of `u0`, one
    ///   sign on the whole cell since equal pressures are a kink). A concave `u` lies above
    ///   its chord `c` and below each tangent, so `0 <= u - c <= (d0 - s) (p - g0)` and
    ///   `<= (s - d1) (g1 - p)`, both at most `E = h min(|s - d0|, |d1 - s|)`: `[lo, hi] =
    ///   [0, E]`. A convex `u` mirrors it: `[-E, 0]`. `E` is `O(h^2)` where the monotone
    ///   width `|u1 - u0|` is `O(h)`. The chord is taken only when `E < |u1 - u0|`, so
    ///   every offset is at most `|u1 - u0| <= 2 max |u|`, and only when every term is
    ///   finite. The derivatives are computed from the values (`x u / dp`), exact to a few
    ///   units of rounding, which moves `E` by less than 1e-15 of `|u1 - u0|`.
    #[inline]
    fn of(
        g0: f64,
        g1: f64,
        (u0, d0): (f64, f64),
        (u1, d1): (f64, f64),
        kinks: &[f64; 4],
    ) -> (f64, f64, f64, f64) {
        let width = (u1 - u0).abs();
        let monotone = (u0, 0.0, u0.min(u1) - u0, u0.max(u1) - u0);
        let h = g1 - g0;
        let slack = KINK_SLACK * g0.abs().max(g1.abs());
        let touched = kinks.iter().any(|&z| g0 - slack <= z && z <= g1 + slack);
        let s = (u1 - u0) / h;
        let e = h * (s - d0).abs().min((d1 - s).abs());
        // With `h <= 0` or a NaN, `s` is not finite or `e < width` fails.
        if touched || !(h > 0.0 && s.is_finite() && e < width) {
            return monotone;
        }
        if u0 > 0.0 {
            (u0, s, 0.0, e)
        } else {
            (u0, s, -e, 0.0)
        }
    }
}

/// Relative widening of the kinks in [`UnitBound::of`].
const KINK_SLACK: f64 = 1e-12;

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
