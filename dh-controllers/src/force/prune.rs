//! The exhaustive search's exact pruning: rows (A candidates) and columns (B candidates)
//! of the pair table are dropped only when a lower bound of their least eq 8 exceeds an
//! upper bound on the optimum, so the scan of what remains chooses bit for bit what the
//! scan of every pair chooses (see the [parent module](super) and [`super::bounds`]).

use dh_core::{Chamber, ChamberStep, Estimator};

use super::bounds::{least_pair_costs, Buckets, Intervals};
use super::exhaustive::all_pairs_min;
use super::select::{may_reach, select_best, SideProblem, SideSelection};
use super::{pair_cost, Sides};
use dh_core::reserved::Reserved;

/// Candidates kept per side by the eq 7 selection whose best pair gives the exhaustive
/// search a first upper bound (at the first step, and where the last pair's is loose).
pub(super) const HEURISTIC_KEEP: usize = 6;

/// What [`PairPrune::search`] needs besides its buffers.
pub(super) struct PairInputs<'a> {
    pub(super) estimator: &'a dyn Estimator,
    pub(super) step_a: ChamberStep,
    pub(super) step_b: ChamberStep,
    pub(super) force_reference: f64,
    /// The pressure references of eq 6 and the weight `W_up` of eq 7.
    pub(super) references: (f64, f64),
    pub(super) pressure_weight: f64,
    /// Weighted sizes `W_uF b^T u` per candidate.
    pub(super) weighted_a: &'a [f64],
    pub(super) weighted_b: &'a [f64],
}

impl PairInputs<'_> {
    /// Predicts the candidates `indices` (ascending) of `chamber`'s side exactly into its
    /// predictions in `sides`; `false` if the estimator cannot predict a subset.
    fn predict_subset(&self, sides: &mut Sides, chamber: Chamber, indices: &[usize]) -> bool {
        let (step, side, pred) = match chamber {
            Chamber::A => (&self.step_a, &sides.a, &mut sides.pred_a),
            Chamber::B => (&self.step_b, &sides.b, &mut sides.pred_b),
        };
        self.estimator.predict_subset(step, side, indices, pred)
    }

    /// Predicts the A candidate `a` and the B candidate `b` exactly.
    fn predict_exactly(&self, sides: &mut Sides, a: usize, b: usize) -> bool {
        self.predict_pair(sides, Chamber::A, [a, a]) && self.predict_pair(sides, Chamber::B, [b, b])
    }

    /// Predicts the (one or two) candidates `pair` of `chamber`'s side exactly.
    fn predict_pair(&self, sides: &mut Sides, chamber: Chamber, pair: [usize; 2]) -> bool {
        let sorted = [pair[0].min(pair[1]), pair[0].max(pair[1])];
        let n = if sorted[0] == sorted[1] { 1 } else { 2 };
        self.predict_subset(sides, chamber, &sorted[..n])
    }
}

/// The most rows and columns (together) the last pair's bound may leave able to reach it
/// for the search to skip eq 7's first bound (at most a third of them, too): eq 7's
/// selection bounds a few hundred candidates, so beyond that it pays for itself.
const LOOSE_REACHING: usize = 256;

/// The buffers of [`PairPrune::search`], sized when the search is built.
#[derive(Debug, Clone)]
pub(super) struct PairPrune {
    /// Eq 7 per side, with the bounds on the predictions of every candidate.
    select_a: SideSelection,
    select_b: SideSelection,
    /// Intervals of `y_a = -d_a = p_hatA A_A - F_ref` of the rows and of `f_b = p_hatB A_B`
    /// of the columns taking part in the first bounds.
    y_lo: Reserved<f64>,
    y_hi: Reserved<f64>,
    f_lo: Reserved<f64>,
    f_hi: Reserved<f64>,
    /// Lower bounds of the least eq 8 of those rows (A candidates) and columns (B
    /// candidates), and the partner that gave each (an index into the other list).
    least_a: Vec<f64>,
    arg_a: Vec<usize>,
    least_b: Vec<f64>,
    arg_b: Vec<usize>,
    /// The rows and columns that may hold the optimum, ascending.
    rows: Reserved<usize>,
    cols: Reserved<usize>,
    /// Their exact terms: `y = -d` and weighted sizes of the rows, `f` and weighted sizes
    /// of the columns.
    row_y: Reserved<f64>,
    row_c: Reserved<f64>,
    col_f: Reserved<f64>,
    col_c: Reserved<f64>,
    /// Scratch: query intervals, bounds and partners, sort order, pair terms.
    q_lo: Reserved<f64>,
    q_hi: Reserved<f64>,
    least: Reserved<f64>,
    arg: Reserved<usize>,
    order: Buckets,
    /// The rows and the columns as sites, all of them.
    sites_a: Buckets,
    sites_b: Buckets,
    d: Reserved<f64>,
    /// The last pair chosen, whose exact cost is the next step's first `U`, and its cost
    /// then.
    last: Option<(usize, usize)>,
    last_cost: f64,
    /// Searches that bounded only the candidates able to reach the last pair's cost.
    pub(super) subset_bounded: u64,
}

impl PairPrune {
    pub(super) fn new(na: usize, nb: usize) -> Self {
        let n = na.max(nb);
        Self {
            select_a: SideSelection::new(HEURISTIC_KEEP.min(na), na),
            select_b: SideSelection::new(HEURISTIC_KEEP.min(nb), nb),
            y_lo: Reserved::with_capacity(na),
            y_hi: Reserved::with_capacity(na),
            f_lo: Reserved::with_capacity(nb),
            f_hi: Reserved::with_capacity(nb),
            least_a: vec![0.0; na],
            arg_a: vec![0; na],
            least_b: vec![0.0; nb],
            arg_b: vec![0; nb],
            rows: Reserved::with_capacity(na),
            cols: Reserved::with_capacity(nb),
            row_y: Reserved::with_capacity(na),
            row_c: Reserved::with_capacity(na),
            col_f: Reserved::with_capacity(nb),
            col_c: Reserved::with_capacity(nb),
            q_lo: Reserved::with_capacity(n),
            q_hi: Reserved::with_capacity(n),
            least: Reserved::with_capacity(n),
            arg: Reserved::with_capacity(n),
            order: Buckets::new(n),
            sites_a: Buckets::new(na),
            sites_b: Buckets::new(nb),
            d: Reserved::with_capacity(na),
            last: None,
            last_cost: f64::INFINITY,
            subset_bounded: 0,
        }
    }

    /// The exhaustive search's pair `(A index, B index)`, bit for bit the one the scan of
    /// every pair ([`all_pairs_min`]) chooses, computing few predictions and pair costs
    /// exactly. `None` when an input is not finite (the caller then scans every pair).
    ///
    /// Every step keeps a valid upper bound `U` (the exact eq 8 of some pair) and drops
    /// only rows or columns whose lower bound exceeds it, so every pair of least eq 8 (which
    /// costs at most `U`) survives:
    ///
    /// 1. `U`: the exact cost now of the last pair chosen (in a run, often near the
    ///    optimum: the state moves little in a sample). Every pair costs at least
    ///    `c_a + c_b`, so only the rows and columns that reach `U` with the cheapest
    ///    partner take part; where they are few, only they are bounded
    ///    ([`Estimator::predict_bounds_subset`]); where they are many, first the same for
    ///    a guessed `U`, twice the last step's least cost (its least pair is the optimum
    ///    if it costs no more than that, else its cost is a tighter `U`). Otherwise bounds
    ///    on every prediction ([`Estimator::predict_bounds`]; without them, the exact
    ///    predictions, as intervals of zero width), and where `U` leaves more than a third
    ///    of the rows and columns, or more than `LOOSE_REACHING`, able to reach it (and at
    ///    the first step) the best exact pair of the candidates an N_cand search (eq 7,
    ///    `HEURISTIC_KEEP` per side) keeps. Each only prunes, so the choice is the same;
    ///    only the work differs.
    /// 2. A lower bound of the least eq 8 of every row over all columns
    ///    ([`least_pair_costs`]), with the partner that gave it; the exact pair of the row
    ///    of least bound may lower `U`, and the rows above `U` are dropped. Then the same for
    ///    every column over the rows left (an optimal pair's row is among them).
    /// 3. The rows are predicted exactly and the columns bounded again against them alone;
    ///    then the columns exactly, the rows against them (now nearly their exact least
    ///    costs; each row's partner lowers `U` to about the optimum), and the columns again.
    /// 4. The product of what remains keeps the lexicographic order of (A index, B index),
    ///    so its scan breaks ties as the full scan does.
    pub(super) fn search(
        &mut self,
        sides: &mut Sides,
        x: &PairInputs<'_>,
    ) -> Option<(usize, usize)> {
        if !x.force_reference.is_finite() {
            return None;
        }
        let (best, least) = match self.search_few(sides, x) {
            Ok(found) => {
                self.subset_bounded += 1;
                found
            }
            Err(bound) => self.search_wide(sides, x, bound)?,
        };
        self.last = Some(best);
        self.last_cost = least;
        Some(best)
    }

    /// Step 1 where few candidates need bounds. Every pair costs at least `c_a + c_b`, so
    /// only the rows and columns that can reach `U` with the cheapest partner take part;
    /// `U` is the exact cost now of the last step's pair, and where that leaves many, the
    /// least exact cost of the pairs that cost at most twice the last step's least (a
    /// guess: the state moves little in a sample, and the least cost with it). Returns the
    /// pair and its cost, or `Err` with the least exact pair cost found (infinity if none)
    /// where the rows and columns to bound are not few.
    fn search_few(
        &mut self,
        sides: &mut Sides,
        x: &PairInputs<'_>,
    ) -> Result<((usize, usize), f64), f64> {
        let Some((a, b)) = self.last else {
            return Err(f64::INFINITY);
        };
        if !x.predict_exactly(sides, a, b) {
            return Err(f64::INFINITY);
        }
        let bound = exact_cost(sides, x, a, b);
        if !bound.is_finite() {
            return Err(f64::INFINITY);
        }
        if let Some(found) = self.search_reaching(sides, x, bound) {
            return Ok(found);
        }
        let guess = 2.0 * self.last_cost;
        if guess.is_nan() || guess >= bound {
            return Err(bound);
        }
        // The least pair among those that may cost at most `guess` is the optimum if it
        // does (every pair of least cost is then among them); otherwise its exact cost is
        // a tighter U.
        match self.search_reaching(sides, x, guess) {
            Some((pair, least)) if least <= guess => Ok((pair, least)),
            Some((_, least)) => {
                let bound = bound.min(least);
                self.search_reaching(sides, x, bound).ok_or(bound)
            }
            None => Err(bound),
        }
    }

    /// The search over the rows and columns that can reach `bound` by their sizes alone
    /// (every pair of cost at most `bound` is among them), bounding only them; `None` if
    /// they are not few, the estimator has no bounds of a subset, or no pair survives.
    fn search_reaching(
        &mut self,
        sides: &mut Sides,
        x: &PairInputs<'_>,
        bound: f64,
    ) -> Option<((usize, usize), f64)> {
        self.keep_reaching_sizes(x, bound);
        if self.loose(x) || !self.bound_subsets(sides, x) {
            return None;
        }
        self.search_rest(sides, x, bound, true)
    }

    /// Step 1 on whole sides: bounds on every prediction, `U` the least of `bound` (an
    /// exact pair cost, or infinity), the last pair's exact cost and, where that leaves
    /// many rows and columns, eq 7's candidates' best pair; then the rest of the search.
    fn search_wide(
        &mut self,
        sides: &mut Sides,
        x: &PairInputs<'_>,
        bound: f64,
    ) -> Option<((usize, usize), f64)> {
        let bounded = self.bound_predictions(sides, x)?;
        let mut bound = bound;
        if let Some((a, b)) = self.last {
            if bounded && !x.predict_exactly(sides, a, b) {
                return None;
            }
            bound = bound.min(exact_cost(sides, x, a, b));
        }
        self.keep_reaching_sizes(x, bound);
        // If U leaves more than a third of the rows and columns or more than
        // LOOSE_REACHING able to reach it (no last pair, or one far from the optimum now),
        // U from the N_cand candidates of eq 7 too (their predictions exact). Measured on
        // the benches' valves (4 x 3 ... 4 x 8 bits, 4 x 16 equal) against a half, a
        // quarter, no cap and eq 7 always; any choice gives the same result, only the work
        // differs.
        if self.loose(x) {
            if bounded && !self.select_heuristic(sides, x) {
                return None;
            }
            for &a in &self.select_a.keep {
                for &b in &self.select_b.keep {
                    bound = bound.min(exact_cost(sides, x, a, b));
                }
            }
            self.keep_reaching_sizes(x, bound);
        }
        if !bound.is_finite() {
            return None;
        }
        self.search_rest(sides, x, bound, bounded)
    }

    /// Steps 2 to 4 on the rows and columns kept, whose bounds are in `select_a` /
    /// `select_b`, with `bound` at least the least cost of the pairs they hold: the pair
    /// of least eq 8 among them and its cost (`bounded`: the predictions are bounds, not
    /// exact). `None` if none survives or a value is not finite.
    fn search_rest(
        &mut self,
        sides: &mut Sides,
        x: &PairInputs<'_>,
        mut bound: f64,
        bounded: bool,
    ) -> Option<((usize, usize), f64)> {
        let (area_a, area_b) = (sides.area_a, sides.area_b);
        let cost = |sides: &Sides, a: usize, b: usize| exact_cost(sides, x, a, b);
        // With a `bound` below every pair's cost (a guess), the rows or the columns may
        // all be dropped; with one some pair costs, never (an optimal pair survives).
        let none_left = |s: &Self| s.rows.is_empty() || s.cols.is_empty();
        if none_left(self) {
            return None;
        }
        // Their intervals: d = F_ref - p A_A and f = p A_B are monotone in p, also as
        // rounded; y = -d.
        let (sa, sb) = (&self.select_a, &self.select_b);
        self.y_lo.clear();
        self.y_hi.clear();
        self.row_c.clear();
        for &a in &self.rows {
            self.y_lo.push(-(x.force_reference - sa.lower[a] * area_a));
            self.y_hi.push(-(x.force_reference - sa.upper[a] * area_a));
            self.row_c.push(x.weighted_a[a]);
        }
        self.f_lo.clear();
        self.f_hi.clear();
        self.col_c.clear();
        for &b in &self.cols {
            self.f_lo.push(sb.lower[b] * area_b);
            self.f_hi.push(sb.upper[b] * area_b);
            self.col_c.push(x.weighted_b[b]);
        }
        // Rows against every column, with their partners (measured only where they may
        // reach U); the partner of the row of least bound may lower U.
        let nr = self.rows.len();
        let cols = intervals(&self.f_lo, &self.f_hi, &self.col_c);
        let rows = intervals(&self.y_lo, &self.y_hi, &self.row_c);
        let (least_a, arg_a) = (&mut self.least_a[..nr], &mut self.arg_a[..nr]);
        if least_pair_costs(cols, rows, bound, &mut self.sites_b, least_a, arg_a) {
            let k = first_min(&self.least_a[..nr]);
            let (a, b) = (self.rows[k], self.cols[self.arg_a[k]]);
            if bounded && !x.predict_exactly(sides, a, b) {
                return None;
            }
            bound = bound.min(cost(sides, a, b));
            // The rows that may reach U, with their intervals.
            let mut kept = 0;
            for k in 0..nr {
                if may_reach(self.least_a[k], bound) {
                    self.rows[kept] = self.rows[k];
                    self.y_lo[kept] = self.y_lo[k];
                    self.y_hi[kept] = self.y_hi[k];
                    self.row_c[kept] = self.row_c[k];
                    kept += 1;
                }
            }
            self.rows.truncate(kept);
            for v in [&mut self.y_lo, &mut self.y_hi, &mut self.row_c] {
                v.truncate(kept);
            }
            if none_left(self) {
                return None;
            }
        }
        // The columns against the rows left (an optimal pair's row is among them), and
        // the partner of the column of least bound.
        let nc = self.cols.len();
        let cols = intervals(&self.f_lo, &self.f_hi, &self.col_c);
        let rows = intervals(&self.y_lo, &self.y_hi, &self.row_c);
        let (least_b, arg_b) = (&mut self.least_b[..nc], &mut self.arg_b[..nc]);
        if least_pair_costs(rows, cols, bound, &mut self.sites_a, least_b, arg_b) {
            let k = first_min(&self.least_b[..nc]);
            let (a, b) = (self.rows[self.arg_b[k]], self.cols[k]);
            if bounded && !x.predict_exactly(sides, a, b) {
                return None;
            }
            bound = bound.min(cost(sides, a, b));
            keep_reaching(&mut self.cols, &self.least_b, bound);
            if none_left(self) {
                return None;
            }
        }

        // 3. Rows exactly; columns against them.
        if bounded && !x.predict_subset(sides, Chamber::A, &self.rows) {
            return None;
        }
        self.compact_rows(sides, x);
        if self.refine_cols_against_rows(false, x.weighted_b, bound, area_b) {
            // The column of least bound, exactly, with its partner row.
            let k = first_min(&self.least);
            let (b, a) = (self.cols[k], self.rows[self.arg[k]]);
            if bounded && !x.predict_subset(sides, Chamber::B, std::slice::from_ref(&b)) {
                return None;
            }
            bound = bound.min(cost(sides, a, b));
            keep_reaching(&mut self.cols, &self.least, bound);
            if none_left(self) {
                return None;
            }
        }
        // Columns exactly; rows against them, each with its partner.
        if bounded && !x.predict_subset(sides, Chamber::B, &self.cols) {
            return None;
        }
        self.compact_cols(sides, x);
        if self.refine_rows_against_cols(bound) {
            for (k, &a) in self.rows.iter().enumerate() {
                bound = bound.min(cost(sides, a, self.cols[self.arg[k]]));
            }
            keep_reaching(&mut self.rows, &self.least, bound);
            if none_left(self) {
                return None;
            }
            self.compact_rows(sides, x);
            if self.refine_cols_against_rows(true, x.weighted_b, bound, area_b) {
                keep_reaching(&mut self.cols, &self.least, bound);
                self.compact_cols(sides, x);
            }
        }
        if self.rows.is_empty()
            || self.cols.is_empty()
            || !self.row_y.iter().chain(&self.col_f).all(|v| v.is_finite())
        {
            return None;
        }
        self.d.clear();
        self.d.extend(self.row_y.iter().map(|y| -y));
        let (least, flat) = all_pairs_min(&self.d, &self.row_c, &self.col_f, &self.col_c);
        let nc = self.cols.len();
        Some(((self.rows[flat / nc], self.cols[flat % nc]), least))
    }

    /// Whether more than a third of the rows and columns, or more than `LOOSE_REACHING`,
    /// are kept.
    fn loose(&self, x: &PairInputs<'_>) -> bool {
        let total = x.weighted_a.len() + x.weighted_b.len();
        self.rows.len() + self.cols.len() > (total / 3).min(LOOSE_REACHING)
    }

    /// Step 1: the bounds of every prediction into `select_a` / `select_b`. Returns whether
    /// the estimator gave bounds; if not, every prediction is made exactly and the eq 7
    /// selections (of exact predictions) are made too.
    fn bound_predictions(&mut self, sides: &mut Sides, x: &PairInputs<'_>) -> Option<bool> {
        let (sa, sb) = (&mut self.select_a, &mut self.select_b);
        let (est, step_a, step_b) = (x.estimator, &x.step_a, &x.step_b);
        let bounded = est.predict_bounds(step_a, &sides.a, &mut sa.lower, &mut sa.upper)
            && est.predict_bounds(step_b, &sides.b, &mut sb.lower, &mut sb.upper);
        if bounded {
            return Some(true);
        }
        est.predict(step_a, &sides.a, &mut sides.pred_a);
        est.predict(step_b, &sides.b, &mut sides.pred_b);
        for (side, sel, pred, p_ref) in [
            (&sides.a, sa, &sides.pred_a, x.references.0),
            (&sides.b, sb, &sides.pred_b, x.references.1),
        ] {
            sel.lower.copy_from_slice(pred);
            sel.upper.copy_from_slice(pred);
            select_best(
                pred,
                &side.sizes,
                p_ref,
                x.pressure_weight,
                &mut sel.keep,
                &mut sel.cost,
            );
        }
        Some(false)
    }

    /// Step 1 on the rows and columns kept by [`keep_reaching_sizes`](Self::keep_reaching_sizes)
    /// alone: their bounds into `select_a` / `select_b` (the other entries are left as
    /// they are, and nothing reads them). `false` if the estimator has no bounds of a
    /// subset.
    fn bound_subsets(&mut self, sides: &Sides, x: &PairInputs<'_>) -> bool {
        let (sa, sb) = (&mut self.select_a, &mut self.select_b);
        let est = x.estimator;
        est.predict_bounds_subset(
            &x.step_a,
            &sides.a,
            &self.rows,
            &mut sa.lower,
            &mut sa.upper,
        ) && est.predict_bounds_subset(
            &x.step_b,
            &sides.b,
            &self.cols,
            &mut sb.lower,
            &mut sb.upper,
        )
    }

    /// Every pair costs at least `c_a + c_b`: the rows and columns that can reach `bound`
    /// with the cheapest partner, into `rows` and `cols`.
    fn keep_reaching_sizes(&mut self, x: &PairInputs<'_>, bound: f64) {
        let least = |c: &[f64]| c.iter().fold(f64::INFINITY, |m, &c| m.min(c));
        let (least_c_a, least_c_b) = (least(x.weighted_a), least(x.weighted_b));
        let reaching = |c: &[f64], partner: f64, list: &mut Vec<usize>| {
            list.clear();
            list.extend((0..c.len()).filter(|&k| may_reach(c[k] + partner, bound)));
        };
        reaching(x.weighted_a, least_c_b, &mut self.rows);
        reaching(x.weighted_b, least_c_a, &mut self.cols);
    }

    /// The eq 7 selections of the bounded predictions (exact predictions of the kept
    /// candidates); `false` on failure.
    fn select_heuristic(&mut self, sides: &mut Sides, x: &PairInputs<'_>) -> bool {
        let (ra, rb) = x.references;
        let problem = |step, side, p_ref| SideProblem {
            estimator: x.estimator,
            step,
            side,
            p_ref,
            weight: x.pressure_weight,
        };
        let (sa, sb) = (&mut self.select_a, &mut self.select_b);
        sa.select_bounded(&problem(&x.step_a, &sides.a, ra), &mut sides.pred_a)
            && sb.select_bounded(&problem(&x.step_b, &sides.b, rb), &mut sides.pred_b)
    }

    /// The exact `y = -d = -(F_ref - p_hatA A_A)` and weighted sizes of the kept rows.
    fn compact_rows(&mut self, sides: &Sides, x: &PairInputs<'_>) {
        self.row_y.clear();
        self.row_c.clear();
        for &a in &self.rows {
            self.row_y
                .push(-(x.force_reference - sides.pred_a[a] * sides.area_a));
            self.row_c.push(x.weighted_a[a]);
        }
    }

    /// The exact `f = p_hatB A_B` and weighted sizes of the kept columns.
    fn compact_cols(&mut self, sides: &Sides, x: &PairInputs<'_>) {
        self.col_f.clear();
        self.col_c.clear();
        for &b in &self.cols {
            self.col_f.push(sides.pred_b[b] * sides.area_b);
            self.col_c.push(x.weighted_b[b]);
        }
    }

    /// Bounds every kept column against the kept rows (exact points) into `least` / `arg`
    /// (indices into `rows`); the columns are points (`exact`, from `col_f`) or their
    /// intervals. Returns `false` if the bounds cannot be computed.
    fn refine_cols_against_rows(
        &mut self,
        exact: bool,
        weighted_b: &[f64],
        cutoff: f64,
        area_b: f64,
    ) -> bool {
        self.q_lo.clear();
        self.q_hi.clear();
        if exact {
            self.q_lo.extend_from_slice(&self.col_f);
            self.q_hi.extend_from_slice(&self.col_f);
        } else {
            let sb = &self.select_b;
            self.q_lo
                .extend(self.cols.iter().map(|&b| sb.lower[b] * area_b));
            self.q_hi
                .extend(self.cols.iter().map(|&b| sb.upper[b] * area_b));
            self.col_c.clear();
            self.col_c.extend(self.cols.iter().map(|&b| weighted_b[b]));
        }
        let cols = intervals(&self.q_lo, &self.q_hi, &self.col_c);
        let rows = points(&self.row_y, &self.row_c);
        let out = (&mut *self.least, &mut *self.arg);
        least_pair_costs_into(rows, cols, cutoff, &mut self.order, out)
    }

    /// Bounds every kept row (exact) against the kept columns (exact) into `least` / `arg`
    /// (indices into `cols`). Returns `false` if the bounds cannot be computed.
    fn refine_rows_against_cols(&mut self, cutoff: f64) -> bool {
        let cols = points(&self.col_f, &self.col_c);
        let rows = points(&self.row_y, &self.row_c);
        let out = (&mut *self.least, &mut *self.arg);
        least_pair_costs_into(cols, rows, cutoff, &mut self.order, out)
    }
}

/// Eq 8 of the pair `(a, b)` from the predictions in `sides` (exact for the pair).
fn exact_cost(sides: &Sides, x: &PairInputs<'_>, a: usize, b: usize) -> f64 {
    pair_cost(
        x.force_reference - sides.pred_a[a] * sides.area_a,
        sides.pred_b[b] * sides.area_b,
        x.weighted_a[a],
        x.weighted_b[b],
    )
}

/// The intervals `[lo[i], hi[i]]` with costs `cost[i]`.
fn intervals<'a>(lo: &'a [f64], hi: &'a [f64], cost: &'a [f64]) -> Intervals<'a> {
    Intervals { lo, hi, cost }
}

/// Intervals of zero width: the exact `values`, with their costs.
fn points<'a>(values: &'a [f64], cost: &'a [f64]) -> Intervals<'a> {
    intervals(values, values, cost)
}

/// [`least_pair_costs`] of each of `q` against the sites `s`, into `least` / `arg` (resized
/// to `q`'s length).
fn least_pair_costs_into(
    s: Intervals<'_>,
    q: Intervals<'_>,
    cutoff: f64,
    scratch: &mut Buckets,
    (least, arg): (&mut Vec<f64>, &mut Vec<usize>),
) -> bool {
    least.clear();
    least.resize(q.lo.len(), 0.0);
    arg.clear();
    arg.resize(q.lo.len(), 0);
    least_pair_costs(s, q, cutoff, scratch, least, arg)
}

/// Keeps the entries of `list` whose bound (the entry of `least` at the same place) is at
/// most `bound`.
fn keep_reaching(list: &mut Vec<usize>, least: &[f64], bound: f64) {
    let mut k = 0;
    list.retain(|_| {
        let keep = may_reach(least[k], bound);
        k += 1;
        keep
    });
}

/// Index of the first least value (NaN never least; 0 if all are NaN).
fn first_min(v: &[f64]) -> usize {
    let (mut best, mut arg) = (f64::INFINITY, 0);
    for (j, &x) in v.iter().enumerate() {
        if x < best {
            (best, arg) = (x, j);
        }
    }
    arg
}
