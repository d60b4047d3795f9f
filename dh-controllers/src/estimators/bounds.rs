//! Heun's cheap bounds on its predictions ([`super::Heun`]'s `predict_bounds` and
//! `predict_bounds_subset`) and its batched first stage: the pressure grid, the flow law's
//! chord-and-tangent brackets on the grid's cells, the margins and their proofs.

use dh_core::{ChamberStep, FlowClass, SideCandidates};
/// The first Heun stage of single candidates, bitwise equal to [`ChamberStep::rates`]:
/// with one flow class per DFCU the two unit flows at the measured pressure are shared.
pub(super) struct FirstStage {
    units: Option<(f64, f64)>,
}

impl FirstStage {
    pub(super) fn new(step: &ChamberStep, candidates: &SideCandidates) -> Self {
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
    pub(super) fn rate(&self, step: &ChamberStep, candidates: &SideCandidates, j: usize) -> f64 {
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

/// Cells of the grid of [`Heun`]'s bounds of a subset ([`heun_bounds_subset`]): the
/// N_cand search's warm start bounds only the candidates its size terms and its boxes
/// ([`heun_bounds_boxes`]) leave (about 36 of the paper's 289 a side), whose bounds need to
/// settle only the few near the kept ones. Each grid point costs two evaluations of the
/// flow law (more than an exact prediction); on the paper's 250 kg tracking run one cell
/// predicts 6.92 candidates a side and step exactly (4 cells, before the boxes: 6.89), and
/// on the `ncand6_equal_4x16` bench 1, 2 and 3 cells cost 51.0k, 52.5k and 53.7k
/// instructions a step (callgrind, before the grid's capacity became a parameter).
const SUBSET_CELLS: usize = 1;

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
    /// The start of the folds: no candidate yet.
    const EMPTY: Self = Self {
        lo: f64::INFINITY,
        hi: f64::NEG_INFINITY,
        f1_max: 0.0,
        k_in_max: 0.0,
        k_out_max: 0.0,
    };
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
        let mut e = Self::EMPTY;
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
/// unit flows, and the margin; of at most `C` cells (the grid point `g[k]` is the start of
/// cell `k`, the last one the predictors' greatest), so that a grid of few cells is small
/// to build and move.
struct Grid<const C: usize> {
    second: SecondStage,
    lo: f64,
    scale: f64,
    /// The number of cells used, at most `C`.
    n: usize,
    cells: [Cell; C],
    margin: f64,
}

impl<const C: usize> Grid<C> {
    /// The grid of `n` cells (at most `C`) for the extremes `e`; `None` if the margin is
    /// not finite. Not inlined: inlined into [`heun_bounds`], it made that function's
    /// per-candidate passes slower (callgrind, the exhaustive search's step).
    #[inline(never)]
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
        let n = n.clamp(1, C);
        let delta = (hi - lo) / n as f64;
        let scale = if delta > 0.0 { 1.0 / delta } else { 0.0 };
        let kinks_in = inlet.kinks(step.supply_pressure);
        let kinks_out = outlet.kinks(step.tank_pressure);
        let mut cells = [Cell::default(); C];
        let (mut u_in_max, mut u_out_max) = (0.0f64, 0.0f64);
        let mut last = (0.0, (0.0, 0.0), (0.0, 0.0));
        for k in 0..=n {
            let g = if k == n { hi } else { lo + k as f64 * delta };
            // The inlet's chamber port is Y, the outlet's X.
            let (u, _, d) = inlet.unit_flow_with_slopes(step.supply_pressure, g);
            let at_in = (u, d);
            let (v, d, _) = outlet.unit_flow_with_slopes(g, step.tank_pressure);
            let at_out = (v, d);
            u_in_max = u_in_max.max(u.abs());
            u_out_max = u_out_max.max(v.abs());
            if k > 0 {
                let (g0, in0, out0) = last;
                let (u_in, s_in, in_lo, in_hi) = UnitBound::of(g0, g, in0, at_in, &kinks_in);
                let (u_out, s_out, out_lo, out_hi) = UnitBound::of(g0, g, out0, at_out, &kinks_out);
                cells[(k - 1).min(C - 1)] = Cell {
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
            last = (g, at_in, at_out);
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
            cells,
            margin,
        })
    }

    /// The bounds `(lower, upper)` of the prediction of a candidate of coefficients
    /// `k_in`, `k_out`, first stage `f1` and predictor `p_tilde` (within the grid's range).
    #[inline(always)]
    fn bound(&self, f1: f64, p_tilde: f64, k_in: f64, k_out: f64) -> (f64, f64) {
        let [in_lo, in_hi, out_lo, out_hi] = self.units_at(p_tilde);
        // The net flow is increasing in the inflow, decreasing in the outflow.
        let q_hi = k_in * in_hi - k_out * out_lo;
        let q_lo = k_in * in_lo - k_out * out_hi;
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

    /// The brackets `[in_lo, in_hi, out_lo, out_hi]` of the inlet's and the outlet's unit
    /// flows at `p_tilde` (within the grid's range), up to the rounding the margin covers.
    #[inline(always)]
    fn units_at(&self, p_tilde: f64) -> [f64; 4] {
        let c = self.cell(p_tilde);
        let dt = p_tilde - c.start;
        let u_in = c.u_in + c.s_in * dt;
        let u_out = c.u_out + c.s_out * dt;
        [
            u_in + c.in_lo,
            u_in + c.in_hi,
            u_out + c.out_lo,
            u_out + c.out_hi,
        ]
    }

    /// The cell `[g[k], g[k + 1]]` holding `p_tilde` (`g[k]` is the start of cell `k`).
    #[inline(always)]
    fn cell(&self, p_tilde: f64) -> &Cell {
        // `(e as usize).min(n - 1)`, bit for bit (NaN and negatives to 0, the cast
        // saturating), through the cheaper signed cast. `min(C)`: no change (`n <= C`
        // already); it spares the bounds checks below.
        let n = self.n.min(C);
        let mut k = (((p_tilde - self.lo) * self.scale) as i64).clamp(0, n as i64 - 1) as usize;
        while k > 0 && p_tilde < self.cells[k].start {
            k -= 1;
        }
        while k + 1 < n && p_tilde > self.cells[k + 1].start {
            k += 1;
        }
        &self.cells[k.min(C - 1)]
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

/// What every bound of the side needs: its DFCUs' single flow classes and the step's
/// [`SecondStage`]; `None` if either is missing (then the side has no bounds).
fn bounds_inputs<'a>(
    step: &ChamberStep,
    candidates: &'a SideCandidates,
) -> Option<((&'a FlowClass, &'a FlowClass), SecondStage)> {
    Some((single_classes(candidates)?, SecondStage::new(step)?))
}

/// [`Heun::predict_bounds`].
pub(super) fn heun_bounds(
    step: &ChamberStep,
    candidates: &SideCandidates,
    lower: &mut [f64],
    upper: &mut [f64],
) -> bool {
    let Some((classes, second)) = bounds_inputs(step, candidates) else {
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
        .and_then(|e| Grid::<BOUND_CELLS>::new(cells_for(lower.len()), step, classes, second, &e))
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
pub(super) fn heun_bounds_subset(
    step: &ChamberStep,
    candidates: &SideCandidates,
    indices: &[usize],
    lower: &mut [f64],
    upper: &mut [f64],
) -> bool {
    let Some((classes, second)) = bounds_inputs(step, candidates) else {
        return false;
    };
    if !every_prediction_finite(step, candidates, &second) {
        return false;
    }
    if indices.is_empty() {
        return true;
    }
    let (p, ts) = (second.p, second.ts);
    let first = FirstStage::new(step, candidates);
    let (k_in, k_out) = (
        &candidates.inlet_coefficients,
        &candidates.outlet_coefficients,
    );
    let mut e = Extremes::EMPTY;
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
    let Some(grid) = Grid::<SUBSET_CELLS>::new(
        SUBSET_CELLS.min(cells_for(indices.len())),
        step,
        classes,
        second,
        &e,
    ) else {
        return false;
    };
    for &j in indices {
        (lower[j], upper[j]) = grid.bound(lower[j], upper[j], k_in[j], k_out[j]);
    }
    true
}

/// Cells of the grid of [`heun_bounds_boxes`]: its bounds need to rule out only the boxes
/// far from the kept candidates, and each grid point costs two evaluations of the flow
/// law; on the `ncand6_equal_4x16` bench 1, 2 and 4 cells cost 55.0k, 55.9k and 58.4k
/// instructions a step (callgrind, with 4 cells for the subset's bounds).
const BOX_CELLS: usize = 1;

/// [`Heun::predict_bounds_boxes`]: interval bounds of boxes of coefficients.
///
/// With one flow class per DFCU, the first stage of a candidate of coefficients
/// `(k_in, k_out)` is `f1 = c (k_in u_in - k_out u_out - w)` ([`FirstStage::rate`]), every
/// operation of which is monotone in each coefficient (a rounded product by a fixed factor
/// and a rounded difference are monotone): the first stages of the candidates of a box lie
/// between the values at the box's corners, bit for bit, and so do their predictors
/// `p~ = p + Ts f1`. The second stage's unit flows are monotone in the chamber pressure
/// `p~`, so over the box's predictors they lie between their brackets at the two ends of
/// the predictors' range (from the grid of [`heun_bounds`] over every box's predictors), and
/// their products with the non-negative coefficients between the products of the ends.
/// Every later operation is monotone in the flows; the margin is the one of
/// [`heun_bounds`], of the largest magnitudes of every box.
pub(super) fn heun_bounds_boxes(
    step: &ChamberStep,
    candidates: &SideCandidates,
    boxes: &[[f64; 4]],
    lower: &mut [f64],
    upper: &mut [f64],
) -> bool {
    let Some((classes, second)) = bounds_inputs(step, candidates) else {
        return false;
    };
    let Some((u_in, u_out)) = FirstStage::new(step, candidates).units else {
        return false;
    };
    if boxes.is_empty() || lower.len() < boxes.len() || upper.len() < boxes.len() {
        return boxes.is_empty();
    }
    let (p, ts) = (second.p, second.ts);
    let rate = |q: f64| {
        step.model
            .pressure_rate(step.bulk_modulus, q, step.position, step.velocity)
    };
    // The range of the first stage of each box, into `lower` / `upper`.
    let mut e = Extremes::EMPTY;
    let mut zero = 0.0;
    for ((b, lo), hi) in boxes.iter().zip(lower.iter_mut()).zip(upper.iter_mut()) {
        let &[i0, i1, o0, o1] = b;
        if !(0.0 <= i0 && i0 <= i1 && 0.0 <= o0 && o0 <= o1) {
            return false;
        }
        // The net flow's extremes over the box, at its corners.
        let (a0, a1) = (i0 * u_in, i1 * u_in);
        let (b0, b1) = (o0 * u_out, o1 * u_out);
        let q_lo = lt(a0, a1) - gt(b0, b1);
        let q_hi = gt(a0, a1) - lt(b0, b1);
        let (r0, r1) = (rate(q_lo), rate(q_hi));
        let (f_lo, f_hi) = (lt(r0, r1), gt(r0, r1));
        (*lo, *hi) = (f_lo, f_hi);
        zero += e.add(f_lo, p + ts * f_lo, i1, o1);
        zero += e.add(f_hi, p + ts * f_hi, i1, o1);
    }
    // With at least one box and every predictor finite, `e.lo <= e.hi`.
    if zero != 0.0 {
        return false;
    }
    let Some(grid) = Grid::<BOX_CELLS>::new(BOX_CELLS, step, classes, second, &e) else {
        return false;
    };
    let SecondStage {
        half,
        gain,
        volume_flow,
        ..
    } = second;
    for ((b, lo), hi) in boxes.iter().zip(lower.iter_mut()).zip(upper.iter_mut()) {
        let &[i0, i1, o0, o1] = b;
        let (f_lo, f_hi) = (*lo, *hi);
        let [il0, ih0, ol0, oh0] = grid.units_at(p + ts * f_lo);
        let [il1, ih1, ol1, oh1] = grid.units_at(p + ts * f_hi);
        let (in_lo, in_hi) = (lt(il0, il1), gt(ih0, ih1));
        let (out_lo, out_hi) = (lt(ol0, ol1), gt(oh0, oh1));
        // Products of non-negative coefficients and flows of either sign.
        let flow_in_lo = lt(i0 * in_lo, i1 * in_lo);
        let flow_in_hi = gt(i0 * in_hi, i1 * in_hi);
        let flow_out_lo = lt(o0 * out_lo, o1 * out_lo);
        let flow_out_hi = gt(o0 * out_hi, o1 * out_hi);
        let f2_lo = gain * (flow_in_lo - flow_out_hi - volume_flow);
        let f2_hi = gain * (flow_in_hi - flow_out_lo - volume_flow);
        *lo = p + half * (f_lo + f2_lo) - grid.margin;
        *hi = p + half * (f_hi + f2_hi) + grid.margin;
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
