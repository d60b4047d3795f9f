//! Eq 7, the per-side selection: keep the `n` candidates of least
//! `J_side = |p_ref - p_hat| + W_up b^T u`, predicting exactly only the candidates that the
//! estimator's bounds cannot rule out (see the [parent module](super)).

use dh_core::{ChamberStep, DfcuTable, Estimator, SideCandidates};

use dh_core::reserved::Reserved;

/// Whether a candidate whose cost is at least `least` may still cost at most `bound`: a
/// NaN bound is never ruled out.
#[inline(always)]
pub(super) fn may_reach(least: f64, bound: f64) -> bool {
    least <= bound || least.is_nan()
}

/// Eq 7 for one side candidate: `|p_ref - p_hat| + W_up b^T u`.
#[inline(always)]
pub(super) fn side_cost(p_ref: f64, p_hat: f64, weight: f64, size: f64) -> f64 {
    (p_ref - p_hat).abs() + weight * size
}

/// The least and greatest eq 7 cost of a candidate whose prediction lies in `[lo, hi]`:
/// the cost is monotone in the prediction on each side of the reference, so its extremes
/// are at the ends (or zero distance inside).
#[inline(always)]
fn cost_range(p_ref: f64, lo: f64, hi: f64, weight: f64, size: f64) -> (f64, f64) {
    let (c_lo, c_hi) = (
        side_cost(p_ref, lo, weight, size),
        side_cost(p_ref, hi, weight, size),
    );
    let least = if lo <= p_ref && p_ref <= hi {
        side_cost(p_ref, p_ref, weight, size)
    } else {
        c_lo.min(c_hi)
    };
    (least, c_lo.max(c_hi))
}

/// Inserts `greatest` into the ascending `worst` (its least entries so far, fixed size).
#[inline(always)]
fn insert_worst(worst: &mut [f64], greatest: f64) {
    let n = worst.len();
    if greatest < worst[n - 1] {
        let mut pos = n - 1;
        while pos > 0 && worst[pos - 1] > greatest {
            worst[pos] = worst[pos - 1];
            pos -= 1;
        }
        worst[pos] = greatest;
    }
}

/// The `keep.len()` least costs offered so far, sorted by cost and, on equal cost, by
/// offering order (candidates are offered in ascending index order). Fixed-size insertion:
/// no allocation.
struct Best<'a> {
    keep: &'a mut [usize],
    cost: &'a mut [f64],
    count: usize,
}

impl<'a> Best<'a> {
    fn new(keep: &'a mut [usize], cost: &'a mut [f64]) -> Self {
        debug_assert!(!keep.is_empty() && keep.len() == cost.len());
        Self {
            keep,
            cost,
            count: 0,
        }
    }

    #[inline]
    fn offer(&mut self, j: usize, c: f64) {
        let n = self.keep.len();
        if self.count == n && (c.is_nan() || c >= self.cost[n - 1]) {
            return;
        }
        // First kept entry of greater cost; equal costs stay ahead (lower index).
        let mut pos = self.count.min(n - 1);
        while pos > 0 && self.cost[pos - 1] > c {
            pos -= 1;
        }
        let end = self.count.min(n - 1);
        self.keep.copy_within(pos..end, pos + 1);
        self.cost.copy_within(pos..end, pos + 1);
        self.keep[pos] = j;
        self.cost[pos] = c;
        self.count = (self.count + 1).min(n);
    }
}

/// Keeps the `keep.len()` candidates of least `J_side` in `keep` / `cost`, sorted by cost
/// and, on equal cost, by index. Fixed-size insertion: no allocation.
#[inline]
pub(super) fn select_best(
    pred: &[f64],
    sizes: &[f64],
    p_ref: f64,
    weight: f64,
    keep: &mut [usize],
    cost: &mut [f64],
) {
    let mut best = Best::new(keep, cost);
    for (j, (&p, &s)) in pred.iter().zip(sizes).enumerate() {
        best.offer(j, side_cost(p_ref, p, weight, s));
    }
}

/// One side's eq 7 problem: the estimator, the chamber's one-step inputs, the side's
/// candidates, the pressure reference `p_ref` (Pa, eq 6) and the weight `W_up`.
#[derive(Clone, Copy)]
pub(super) struct SideProblem<'a> {
    pub(super) estimator: &'a dyn Estimator,
    pub(super) step: &'a ChamberStep,
    pub(super) side: &'a SideCandidates,
    pub(super) p_ref: f64,
    pub(super) weight: f64,
}

/// Eq 7's selection for one side: the kept candidates and the buffers of the bounded
/// selection, sized once ([`new`](Self::new)); run it with
/// [`SearchCore::select`](super::SearchCore::select).
#[derive(Debug, Clone)]
pub struct SideSelection {
    /// Kept candidate indices (sorted by cost, then index) and their costs.
    pub(super) keep: Vec<usize>,
    pub(super) cost: Vec<f64>,
    /// Bounds on every candidate's prediction, and on its cost (`least`: by candidate
    /// after [`select_bounded`](Self::select_bounded); the warm start keeps it by position
    /// in its list of bounded candidates).
    pub(super) lower: Vec<f64>,
    pub(super) upper: Vec<f64>,
    pub(super) least: Vec<f64>,
    /// The candidates the bounds could not rule out, ascending.
    pub(super) open: Reserved<usize>,
    /// The candidates whose size term does not rule them out (warm start), ascending, in
    /// a prefix (one entry per candidate).
    sized: Vec<usize>,
    /// Per candidate, the stamp (selection count) of the last warm start that held it.
    warm: Vec<u64>,
    /// The side's candidates in boxes of coefficients (empty: not grouped).
    groups: Groups,
    /// Selections made, and those the bounds settled (the fast path).
    selections: u64,
    bounded: u64,
    /// Candidates predicted exactly by the selections.
    predicted: u64,
}

impl SideSelection {
    /// The buffers to keep the `n_keep` best of `n` candidates (`n_keep` is clamped to
    /// `1..=n`).
    pub fn new(n_keep: usize, n: usize) -> Self {
        let n_keep = n_keep.clamp(1, n.max(1));
        Self {
            keep: (0..n_keep).collect(),
            cost: vec![0.0; n_keep],
            lower: vec![0.0; n],
            upper: vec![0.0; n],
            least: vec![0.0; n],
            open: Reserved::with_capacity(n),
            sized: vec![0; n],
            warm: vec![u64::MAX; n],
            groups: Groups::default(),
            selections: 0,
            bounded: 0,
            predicted: 0,
        }
    }

    /// [`new`](Self::new) for the candidates of `side`, [grouped](Self::group): eq 7's
    /// fastest path. Regroup (`group`) after the side's tables change (e.g. after
    /// [`SearchCore::set_conditions`](super::SearchCore::set_conditions)).
    pub fn for_side(n_keep: usize, side: &SideCandidates) -> Self {
        let mut s = Self::new(n_keep, side.len());
        s.group(side);
        s
    }

    /// Groups the candidates of `side` (the side this selection selects from) into boxes
    /// of coefficients, so that the warm start rules most of them out a box at a time
    /// ([`Estimator::predict_bounds_boxes`]); call it again whenever the side's tables
    /// change (e.g. after [`SideCandidates::refresh`]), or with a side it does not apply
    /// to, to stop grouping. Boxes of tables refreshed since (or of the other side) are
    /// never used: the selection then bounds the candidates one by one, still exactly.
    /// Only sides whose DFCUs each have one flow class and finite, non-negative
    /// coefficients are grouped; the selections are the same either way, bit for bit.
    /// Allocates only the first time (or when the side's size changes).
    pub fn group(&mut self, side: &SideCandidates) {
        self.groups.build(side, GROUP_OPENINGS);
        if self.groups.of.len() != self.warm.len() {
            self.groups.clear();
        }
    }

    /// Counters of the selections made so far: (selections, selections settled by the
    /// estimator's bounds, candidates predicted exactly).
    pub fn counts(&self) -> (u64, u64, u64) {
        (self.selections, self.bounded, self.predicted)
    }

    /// The kept candidates (indices into the side's tables), by ascending cost and, on
    /// equal cost, ascending index.
    #[inline]
    pub fn kept(&self) -> &[usize] {
        &self.keep
    }

    /// Eq 7: predicts what the selection needs into `pred` and keeps the `keep.len()`
    /// candidates of least `J_side`, sorted by (cost, index). Every kept candidate's entry of
    /// `pred` is its exact prediction; other entries may be stale.
    ///
    /// When the estimator has cheap bounds ([`Estimator::predict_bounds`]), only the
    /// candidates whose least possible cost is at most the `keep.len()`-th least greatest
    /// possible cost are predicted exactly ([`Estimator::predict_subset`]): every other
    /// candidate costs strictly more than `keep.len()` candidates that are surely kept
    /// before it, so the kept set, its order and its predictions are those of the full
    /// search, bit for bit. Without bounds (or with non-finite inputs) every candidate is
    /// predicted.
    pub(super) fn select(&mut self, q: &SideProblem<'_>, pred: &mut [f64]) {
        let n = q.side.len();
        self.selections += 1;
        if self.keep.len() >= n {
            // Every candidate is kept: the selection is the identity (set in `new`).
            q.estimator.predict(q.step, q.side, pred);
            self.predicted += n as u64;
            return;
        }
        if let Some(predicted) = self.select_warm(q, pred) {
            self.bounded += 1;
            self.predicted += predicted as u64;
            return;
        }
        if q.estimator
            .predict_bounds(q.step, q.side, &mut self.lower, &mut self.upper)
            && self.select_bounded(q, pred)
        {
            self.bounded += 1;
            self.predicted += self.open.len() as u64;
            return;
        }
        q.estimator.predict(q.step, q.side, pred);
        self.predicted += n as u64;
        select_best(
            pred,
            &q.side.sizes,
            q.p_ref,
            q.weight,
            &mut self.keep,
            &mut self.cost,
        );
    }

    /// The selection from the bounds in `lower` / `upper` (left unchanged): predicts only
    /// the candidates that may be kept, exactly, and keeps the best. Returns `false` if the
    /// inputs or bounds are not finite or the estimator cannot predict a subset.
    pub(super) fn select_bounded(&mut self, q: &SideProblem<'_>, pred: &mut [f64]) -> bool {
        if !(q.p_ref.is_finite() && q.weight.is_finite() && self.predict_open(q, pred)) {
            return false;
        }
        let mut best = Best::new(&mut self.keep, &mut self.cost);
        for &j in &self.open {
            best.offer(j, side_cost(q.p_ref, pred[j], q.weight, q.side.sizes[j]));
        }
        true
    }

    /// The selection from a warm start: the candidates kept last (any `keep.len()` distinct
    /// candidates would do) are predicted exactly, and the greatest of their costs, `t0`,
    /// bounds the `keep.len()`-th least cost. A candidate whose size term `W_up b^T u`
    /// alone exceeds `t0` costs more than `keep.len()` candidates (`|p_ref - p_hat| >= 0`,
    /// and the rounded sum is at least the rounded size term), so only the others are
    /// bounded ([`Estimator::predict_bounds_subset`], whose `true` also promises that
    /// every prediction is finite, so that no candidate left out has a NaN cost) and the
    /// selection proceeds as [`select_bounded`](Self::select_bounded) does among them.
    /// Where the side is grouped ([`group`](Self::group)), a box of candidates whose least
    /// cost, from the estimator's bounds of the box ([`Estimator::predict_bounds_boxes`]),
    /// exceeds `t0` is left out whole, by the same argument.
    /// Returns the number of candidates predicted exactly, or `None` (nothing selected) if
    /// the estimator cannot bound or predict a subset or an input is not finite.
    fn select_warm(&mut self, q: &SideProblem<'_>, pred: &mut [f64]) -> Option<usize> {
        let &SideProblem {
            estimator,
            step,
            side,
            p_ref,
            weight,
        } = q;
        let n = side.len();
        if !(p_ref.is_finite() && weight.is_finite()) || self.sized.len() != n {
            return None;
        }
        // The warm start, ascending, in `open`; marked in `warm` with this selection's
        // stamp (no clearing needed).
        let stamp = self.selections;
        self.open.clear();
        self.open.extend_from_slice(&self.keep);
        self.open.sort_unstable();
        if !estimator.predict_subset(step, side, &self.open, pred) {
            return None;
        }
        let mut t0 = f64::NEG_INFINITY;
        for &j in &self.open {
            t0 = t0.max(side_cost(p_ref, pred[j], weight, side.sizes[j]));
            self.warm[j] = stamp;
        }
        if !t0.is_finite() {
            return None;
        }
        // The candidates whose size term does not rule them out, ascending, into the
        // first `m` entries of `sized` (branchless compaction; `sized` has one entry per
        // candidate); where the side is grouped, only those of the boxes whose bounds do
        // not rule them out either.
        let sized = &mut self.sized[..n];
        let mut m = 0;
        if self.groups.filter(q, t0) {
            m = self.groups.compact(side, weight, t0, sized);
        } else {
            for (j, &size) in side.sizes.iter().enumerate().take(n) {
                sized[m] = j;
                m += usize::from(weight * size <= t0);
            }
        }
        let sized = &mut sized[..m];
        if !estimator.predict_bounds_subset(step, side, sized, &mut self.lower, &mut self.upper) {
            return None;
        }
        let n_keep = self.keep.len();
        let worst = &mut self.cost;
        worst.fill(f64::INFINITY);
        // `least` by position in `sized`, not by candidate.
        let least = &mut self.least[..m];
        for (l, &j) in least.iter_mut().zip(sized.iter()) {
            let greatest;
            (*l, greatest) = cost_range(p_ref, self.lower[j], self.upper[j], weight, side.sizes[j]);
            insert_worst(worst, greatest);
        }
        let bound = worst[n_keep - 1].min(t0);
        if !bound.is_finite() {
            return None;
        }
        // The open candidates not yet predicted (not in the warm start), ascending, to the
        // front of `sized` (in place: the write position never passes the read one).
        let mut todo = 0;
        for k in 0..m {
            let j = sized[k];
            sized[todo] = j;
            todo += usize::from(may_reach(least[k], bound) & (self.warm[j] != stamp));
        }
        let todo = &sized[..todo];
        if !todo.is_empty() && !estimator.predict_subset(step, side, todo, pred) {
            return None;
        }
        let predicted = self.open.len() + todo.len();
        let mut best = Best::new(&mut self.keep, &mut self.cost);
        // Both lists ascending; merged, every candidate that may be kept is offered in
        // ascending index order, as the full selection offers them.
        let (a, b) = (&self.open[..], todo);
        let (mut x, mut y) = (0, 0);
        while x < a.len() || y < b.len() {
            let j = if y == b.len() || (x < a.len() && a[x] < b[y]) {
                x += 1;
                a[x - 1]
            } else {
                y += 1;
                b[y - 1]
            };
            best.offer(j, side_cost(p_ref, pred[j], weight, side.sizes[j]));
        }
        Some(predicted)
    }

    /// From the bounds, finds the candidates that may be kept and predicts them exactly.
    /// Returns `false` if the bounds are unusable or the estimator cannot predict a subset.
    fn predict_open(&mut self, q: &SideProblem<'_>, pred: &mut [f64]) -> bool {
        // The cost is monotone in the prediction on each side of the reference, so its
        // extremes over [lower, upper] are at the ends (or zero distance inside).
        let n_keep = self.keep.len();
        let worst = &mut self.cost;
        worst.fill(f64::INFINITY);
        for (((least, &lo), &hi), &size) in self
            .least
            .iter_mut()
            .zip(&self.lower)
            .zip(&self.upper)
            .zip(&q.side.sizes)
        {
            let greatest;
            (*least, greatest) = cost_range(q.p_ref, lo, hi, q.weight, size);
            insert_worst(worst, greatest);
        }
        let bound = worst[n_keep - 1];
        if !bound.is_finite() {
            return false;
        }
        self.open.clear();
        for (j, &least) in self.least.iter().enumerate() {
            // NaN is never ruled out.
            if may_reach(least, bound) {
                self.open.push(j);
            }
        }
        q.estimator.predict_subset(q.step, q.side, &self.open, pred)
    }
}

/// Openings of each DFCU per box of [`SideSelection::group`] (consecutive by coefficient):
/// on the `ncand6_equal_4x16` bench (the paper's 17 openings a DFCU) runs of 2, 3, 4 and 6
/// cost 60.8k, 55.0k, 56.7k and 63.1k instructions a step (callgrind, one-cell box grid,
/// 4 cells for the subset's bounds).
const GROUP_OPENINGS: usize = 3;

/// A side's candidates in boxes: the inlet's openings sorted by coefficient and cut into
/// runs of consecutive ones, the outlet's likewise, and a box per pair of runs.
#[derive(Debug, Clone, Default)]
struct Groups {
    /// Per box, `[inlet_lo, inlet_hi, outlet_lo, outlet_hi]` (the coefficients' ranges).
    boxes: Vec<[f64; 4]>,
    /// Per box, its candidates' least size.
    sizes: Vec<f64>,
    /// Per candidate, its box.
    of: Vec<u32>,
    /// Per box, whether its bounds leave it in the selection (see [`filter`](Self::filter)).
    alive: Vec<bool>,
    /// The boxes bounded (those their sizes leave), their indices and their bounds.
    list: Vec<[f64; 4]>,
    index: Vec<usize>,
    lower: Vec<f64>,
    upper: Vec<f64>,
    /// Buffers of [`build`](Self::build): openings sorted by coefficient, and per opening
    /// its run.
    order: Vec<usize>,
    run_in: Vec<u32>,
    run_out: Vec<u32>,
    /// Per run, `(coefficient lo, hi, least size)`.
    runs_in: Vec<(f64, f64, f64)>,
    runs_out: Vec<(f64, f64, f64)>,
    /// The side the boxes were built from, and its revision then
    /// ([`SideCandidates::revision`]): boxes of another side, or of tables refreshed since,
    /// are not used (the selection then bounds every candidate, still exactly).
    built_from: Option<(dh_core::Chamber, u64)>,
    /// Whether both DFCUs' openings are in ascending order of coefficient already (then
    /// each run is a range of openings, starting at `starts_*[r]`, ending at
    /// `starts_*[r + 1]`).
    ranges: bool,
    starts_in: Vec<usize>,
    starts_out: Vec<usize>,
}

impl Groups {
    /// No boxes: the selection proceeds candidate by candidate.
    fn clear(&mut self) {
        self.built_from = None;
        self.boxes.clear();
        self.sizes.clear();
        self.of.clear();
    }

    /// The boxes of `side`, runs of `per_run` openings; none (cleared) if a DFCU has
    /// several flow classes or a coefficient or size is not finite or is negative.
    fn build(&mut self, side: &SideCandidates, per_run: usize) {
        self.clear();
        let ok = |t: &DfcuTable| {
            t.classes.len() == 1
                && t.coefficients.len() == t.len()
                && t.sizes.len() == t.len()
                && t.coefficients
                    .iter()
                    .chain(&t.sizes)
                    .all(|&v| v >= 0.0 && v.is_finite())
        };
        if !(ok(&side.inlet) && ok(&side.outlet)) || side.len() > u32::MAX as usize {
            return;
        }
        let per_run = per_run.max(1);
        let ranges_in = Self::runs(
            &side.inlet,
            per_run,
            &mut self.order,
            &mut self.run_in,
            &mut self.runs_in,
            &mut self.starts_in,
        );
        let ranges_out = Self::runs(
            &side.outlet,
            per_run,
            &mut self.order,
            &mut self.run_out,
            &mut self.runs_out,
            &mut self.starts_out,
        );
        self.ranges = ranges_in && ranges_out;
        let n_out = self.runs_out.len();
        for &(i0, i1, si) in &self.runs_in {
            for &(o0, o1, so) in &self.runs_out {
                self.boxes.push([i0, i1, o0, o1]);
                // A candidate's size is the rounded sum of its openings' (monotone in each).
                self.sizes.push(si + so);
            }
        }
        let n_boxes = self.boxes.len();
        for &ri in &self.run_in {
            for &ro in &self.run_out {
                self.of.push(ri * n_out as u32 + ro);
            }
        }
        for v in [&mut self.lower, &mut self.upper] {
            v.clear();
            v.resize(n_boxes, 0.0);
        }
        self.alive.clear();
        self.alive.resize(n_boxes, true);
        self.list.clear();
        self.list.resize(n_boxes, [0.0; 4]);
        self.index.clear();
        self.index.resize(n_boxes, 0);
        self.built_from = Some((side.chamber, side.revision()));
    }

    /// The runs of `per_run` openings of `t` consecutive by coefficient: per opening its
    /// run, per run its coefficients' range, least size and first opening (`starts`, with
    /// the number of openings last). Returns whether the openings are in ascending order
    /// of coefficient already (each run a range of openings).
    fn runs(
        t: &DfcuTable,
        per_run: usize,
        order: &mut Vec<usize>,
        run_of: &mut Vec<u32>,
        runs: &mut Vec<(f64, f64, f64)>,
        starts: &mut Vec<usize>,
    ) -> bool {
        let k = &t.coefficients;
        order.clear();
        order.extend(0..t.len());
        order.sort_unstable_by(|&a, &b| k[a].total_cmp(&k[b]).then(a.cmp(&b)));
        run_of.clear();
        run_of.resize(t.len(), 0);
        runs.clear();
        starts.clear();
        for (r, chunk) in order.chunks(per_run).enumerate() {
            let least = chunk.iter().fold(f64::INFINITY, |m, &o| m.min(t.sizes[o]));
            runs.push((k[chunk[0]], k[chunk[chunk.len() - 1]], least));
            starts.push(r * per_run);
            for &o in chunk {
                run_of[o] = r as u32;
            }
        }
        starts.push(t.len());
        order.iter().enumerate().all(|(r, &o)| r == o)
    }

    /// The candidates of the boxes left `alive` whose size term is at most `t0`,
    /// ascending, into the front of `sized` (one entry per candidate); returns their
    /// number.
    fn compact(&self, side: &SideCandidates, weight: f64, t0: f64, sized: &mut [usize]) -> usize {
        let n = side.len().min(sized.len());
        let mut m = 0;
        if !self.ranges {
            let of = &self.of[..n];
            for ((j, &size), &g) in side.sizes[..n].iter().enumerate().zip(of) {
                sized[m] = j;
                m += usize::from((weight * size <= t0) & self.alive[g as usize]);
            }
            return m;
        }
        // Runs are ranges of openings: row by row (inlet opening), the alive boxes' ranges
        // of outlet openings, ascending.
        let (n_out, n_runs) = (side.outlet.len(), self.runs_out.len());
        let sizes = &side.sizes[..n];
        for (r, w) in self.starts_in.windows(2).enumerate() {
            let alive = &self.alive[r * n_runs..(r + 1) * n_runs];
            for i in w[0]..w[1] {
                let row = i * n_out;
                for (o, &live) in self.starts_out.windows(2).zip(alive) {
                    if live {
                        let first = row + o[0];
                        for (j, &size) in (first..).zip(&sizes[first..row + o[1]]) {
                            sized[m] = j;
                            m += usize::from(weight * size <= t0);
                        }
                    }
                }
            }
        }
        m
    }

    /// Marks in `alive` the boxes that may hold a candidate costing at most `t0`: those
    /// whose least size term is at most `t0` and whose least cost, from the estimator's
    /// bounds of the box ([`Estimator::predict_bounds_boxes`]), is at most `t0` (any box,
    /// if the estimator has no such bounds). `false` if the side is not grouped.
    fn filter(&mut self, q: &SideProblem<'_>, t0: f64) -> bool {
        if self.boxes.is_empty() || self.built_from != Some((q.side.chamber, q.side.revision())) {
            return false;
        }
        let mut m = 0;
        for (k, ((b, &size), alive)) in self
            .boxes
            .iter()
            .zip(&self.sizes)
            .zip(self.alive.iter_mut())
            .enumerate()
        {
            *alive = q.weight * size <= t0;
            if *alive {
                self.list[m] = *b;
                self.index[m] = k;
                m += 1;
            }
        }
        if q.estimator.predict_bounds_boxes(
            q.step,
            q.side,
            &self.list[..m],
            &mut self.lower,
            &mut self.upper,
        ) {
            for ((&k, &lo), &hi) in self.index[..m].iter().zip(&self.lower).zip(&self.upper) {
                let (least, _) = cost_range(q.p_ref, lo, hi, q.weight, self.sizes[k]);
                // A NaN bound rules nothing out (`cost_range`'s `min` would skip it).
                self.alive[k] = may_reach(least, t0) | lo.is_nan() | hi.is_nan();
            }
        }
        true
    }
}
