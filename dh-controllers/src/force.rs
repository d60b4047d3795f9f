//! Model-based force controllers: the pressure references of eq 6, the paper's N_cand
//! search ([`NCandSearch`], eq 7 and 8) and the exhaustive search ([`ExhaustiveSearch`]).
//!
//! ## The algorithm
//!
//! Each sample, both searches
//!
//! 1. compute the pressure references with equal pressure drops over the two metering DFCUs
//!    ([`pressure_references`], eq 6);
//! 2. predict the next pressure `p_hat(k+1)` of every candidate opening of each chamber side
//!    (every pair of an inlet and an outlet opening, [`SideCandidates`]) with the configured
//!    one-step [`Estimator`] (Heun by default, eq 4), once per side candidate;
//! 3. choose the pair of side candidates minimising eq 8,
//!
//!    ```text
//!    J = |F_ref - (p_hatA A_A - p_hatB A_B)| + W_uF b^T (u_PA + u_AT + u_PB + u_BT).
//!    ```
//!
//! [`NCandSearch`] first keeps the `n_cand` best candidates of each side by eq 7,
//! `J_side = |p_ref - p_hat| + W_up b^T (u_in + u_out)`, and evaluates eq 8 over the
//! `n_cand^2` pairs; [`ExhaustiveSearch`] evaluates eq 8 over every pair (every four-way
//! combination). With `n_cand` at least the number of candidates of each side the two give
//! the same command.
//!
//! Ties are broken deterministically: on equal cost the candidate with the lower table index
//! wins (eq 7), and on equal `J` the pair with the lower (A index, B index) wins (eq 8), so
//! the choice does not depend on the order in which candidates are visited.
//!
//! Every table and buffer is built in `prepare`; `step` does not allocate and makes a few
//! virtual calls per side (the estimator), none per candidate.
//!
//! ## Predicting only what the choice needs
//!
//! Most of a step's time is the flow law (a fractional power) in the predictions. When the
//! estimator offers cheap guaranteed bounds on them ([`Estimator::predict_bounds`]; Heun's
//! evaluate the flow law on a small pressure grid), both searches predict exactly
//! ([`Estimator::predict_subset`]) only the candidates that the bounds cannot rule out:
//!
//! * eq 7 keeps a candidate only if its least possible cost is at most the `n_cand`-th
//!   least greatest possible cost; every other candidate costs strictly more than
//!   `n_cand` candidates that are surely kept;
//! * the exhaustive search keeps an upper bound `U` on the least eq 8 (the exact cost of a
//!   good pair) and drops a row (A candidate) or column (B candidate) only when a lower
//!   bound of its least pair cost exceeds `U`, then scans the product of what remains.
//!
//! The rules only ever drop candidates that cannot be (or tie with) the choice, and the
//! remaining ones are predicted and compared with the very expressions of the full search,
//! so the commands and predictions are bit for bit those of predicting every candidate
//! (unit tests compare the two on random and realistic samples; the benchmarks compare
//! them with a from-scratch brute force). Without bounds, or with non-finite inputs, every
//! candidate is predicted.
//!
//! ## Reference
//! Linjama, Huova, Huhtala (2016), eq 6-8.

use serde::{Deserialize, Serialize};

use dh_core::error::{check_non_negative, check_positive};
use dh_core::{
    build_tables, Chamber, ChamberModel, ChamberStep, ControlContext, DhError, Estimator,
    ForceController, Measurements, Prediction, Result, SideCandidates, ValveCommand,
};

use crate::bounds::{least_pair_costs, Buckets, Intervals};
use crate::estimators::Heun;

/// The largest number of four-way combinations (A-side x B-side candidates) an
/// [`ExhaustiveSearch`] may evaluate per sample: 2^26 (about 67 million, some tens of
/// milliseconds per sample). Larger valves are refused in `prepare` with
/// [`DhError::TooLarge`].
pub const MAX_EXHAUSTIVE_COMBINATIONS: u128 = 1 << 26;

/// Pressure references (Pa) of chambers A and B for the force reference `force` (N), eq 6:
/// the force `pA_ref A_A - pB_ref A_B = F_ref` with equal pressure drops over the two
/// metering DFCUs, `pP - pA_ref = pB_ref - pT`:
///
/// ```text
/// pA_ref = ( F_ref + (pP + pT) A_B) / (A_A + A_B)
/// pB_ref = (-F_ref + (pP + pT) A_A) / (A_A + A_B)
/// ```
///
/// ```
/// let (a_a, a_b) = (1.2566e-3, 9.4248e-4);
/// let (pa, pb) = dh_controllers::pressure_references(1000.0, 10e6, 0.0, a_a, a_b);
/// assert!((pa * a_a - pb * a_b - 1000.0).abs() < 1e-6);
/// assert!(((10e6 - pa) - (pb - 0.0)).abs() < 1e-6);
/// ```
#[inline]
pub fn pressure_references(
    force: f64,
    supply_pressure: f64,
    tank_pressure: f64,
    area_a: f64,
    area_b: f64,
) -> (f64, f64) {
    let sum = supply_pressure + tank_pressure;
    let total = area_a + area_b;
    (
        (force + sum * area_b) / total,
        (-force + sum * area_a) / total,
    )
}

fn default_n_cand() -> usize {
    6
}
fn default_bulk_modulus() -> f64 {
    1.5e9
}
fn default_pressure_weight() -> f64 {
    1e4
}
fn default_force_weight() -> f64 {
    2.0
}
fn default_estimator() -> Box<dyn Estimator> {
    Box::new(Heun {})
}

/// The state both searches share: the candidate tables of the two sides, the chamber
/// models and the prediction buffers. Built in `prepare`.
#[derive(Debug, Clone)]
struct Sides {
    a: SideCandidates,
    b: SideCandidates,
    model_a: ChamberModel,
    model_b: ChamberModel,
    area_a: f64,
    area_b: f64,
    sample_time: f64,
    /// Predicted pressures of every A-side / B-side candidate.
    pred_a: Vec<f64>,
    pred_b: Vec<f64>,
}

impl Sides {
    fn build(ctx: &ControlContext<'_>) -> Result<Self> {
        check_positive("sample_time", ctx.sample_time)?;
        ctx.geometry.validate("geometry")?;
        let t = build_tables(ctx.valve, "valve")?;
        let a = SideCandidates::build(Chamber::A, t.pa, t.at)?;
        let b = SideCandidates::build(Chamber::B, t.pb, t.bt)?;
        Ok(Self {
            pred_a: vec![0.0; a.len()],
            pred_b: vec![0.0; b.len()],
            a,
            b,
            model_a: ctx.geometry.chamber(Chamber::A),
            model_b: ctx.geometry.chamber(Chamber::B),
            area_a: ctx.geometry.area_a(),
            area_b: ctx.geometry.area_b(),
            sample_time: ctx.sample_time,
        })
    }

    /// The one-step prediction inputs of both chambers for the measurements `m`.
    fn steps(&self, m: &Measurements, bulk_modulus: f64) -> (ChamberStep, ChamberStep) {
        let step = |model, pressure| ChamberStep {
            model,
            pressure,
            supply_pressure: m.supply_pressure,
            tank_pressure: m.tank_pressure,
            position: m.position,
            velocity: m.velocity,
            sample_time: self.sample_time,
            bulk_modulus,
        };
        (
            step(self.model_a, m.pressure_a),
            step(self.model_b, m.pressure_b),
        )
    }

    /// The pressure references (eq 6) of `force_reference`.
    fn references(&self, m: &Measurements, force_reference: f64) -> (f64, f64) {
        pressure_references(
            force_reference,
            m.supply_pressure,
            m.tank_pressure,
            self.area_a,
            self.area_b,
        )
    }

    /// Predicts both sides into `pred_a` / `pred_b` and returns the pressure references.
    fn predict(
        &mut self,
        estimator: &dyn Estimator,
        m: &Measurements,
        bulk_modulus: f64,
        force_reference: f64,
    ) -> (f64, f64) {
        let (step_a, step_b) = self.steps(m, bulk_modulus);
        estimator.predict(&step_a, &self.a, &mut self.pred_a);
        estimator.predict(&step_b, &self.b, &mut self.pred_b);
        self.references(m, force_reference)
    }

    /// Writes the codes of the pair (`ia`, `ib`) and returns its prediction.
    fn apply(
        &self,
        ia: usize,
        ib: usize,
        refs: (f64, f64),
        command: &mut ValveCommand,
    ) -> Prediction {
        let (pa, at) = self.a.codes(ia);
        let (pb, bt) = self.b.codes(ib);
        *command = ValveCommand { pa, at, pb, bt };
        let (p_a, p_b) = (self.pred_a[ia], self.pred_b[ib]);
        Prediction {
            pressure_a: p_a,
            pressure_b: p_b,
            pressure_a_ref: refs.0,
            pressure_b_ref: refs.1,
            force: p_a * self.area_a - p_b * self.area_b,
        }
    }
}

/// Eq 8 for one pair, from its per-side terms: `d = F_ref - p_hatA A_A`, `f_b = p_hatB A_B`
/// and the weighted sizes `c_a = W_uF b^T u_A`, `c_b = W_uF b^T u_B`. Both searches use this
/// one expression, so they agree to the bit.
#[inline(always)]
fn pair_cost(d: f64, f_b: f64, c_a: f64, c_b: f64) -> f64 {
    (d + f_b).abs() + (c_a + c_b)
}

fn validate_weights(
    bulk_modulus: f64,
    pressure_weight: Option<f64>,
    force_weight: f64,
) -> Result<()> {
    check_positive("controller.bulk_modulus_estimate", bulk_modulus)?;
    if let Some(w) = pressure_weight {
        check_non_negative("controller.pressure_weight", w)?;
    }
    check_non_negative("controller.force_weight", force_weight)
}

/// The paper's force controller (eq 7 and 8): per side keep the `n_cand` candidates of least
/// `J_side = |p_ref - p_hat| + W_up b^T u`, then apply the pair of least
/// `J = |F_ref - F_hat| + W_uF b^T u` among the `n_cand^2` pairs.
///
/// An `n_cand` above a side's number of candidates is clamped to it, so
/// `n_cand = usize::MAX` (or any value at least the candidate count, 289 for the paper's
/// 4 x 16 equal valve) is the exhaustive search.
///
/// ```toml
/// type = "n_cand_search"
/// n_cand = 6
/// bulk_modulus_estimate = 1.5e9
/// pressure_weight = 1e4
/// force_weight = 2.0
/// [estimator]
/// type = "heun"
/// ```
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct NCandSearch {
    /// Candidates kept per side, `N_cand` (>= 1). Paper: 6. Clamped to each side's count.
    #[serde(default = "default_n_cand")]
    pub n_cand: usize,
    /// The controller's bulk modulus estimate `B_hat` (Pa). Paper: 1.5e9.
    #[serde(default = "default_bulk_modulus")]
    pub bulk_modulus_estimate: f64,
    /// Weight `W_up` of the opening size in eq 7 (Pa per unit of `b^T u`, >= 0). Paper: 1e4
    /// (0.01 MPa).
    #[serde(default = "default_pressure_weight")]
    pub pressure_weight: f64,
    /// Weight `W_uF` of the opening size in eq 8 (N per unit of `b^T u`, >= 0). Paper: 2.
    #[serde(default = "default_force_weight")]
    pub force_weight: f64,
    /// The one-step pressure estimator. Default (and paper): [`Heun`].
    #[serde(default = "default_estimator")]
    pub estimator: Box<dyn Estimator>,
    #[serde(skip)]
    runtime: Option<Box<NCandRuntime>>,
}

#[derive(Debug, Clone)]
struct NCandRuntime {
    sides: Sides,
    /// Eq 7 per side: the kept candidates and the selection's buffers.
    select_a: SideSelection,
    select_b: SideSelection,
    /// Weighted sizes `W_uF b^T u` per candidate.
    weighted_a: Vec<f64>,
    weighted_b: Vec<f64>,
    prediction: Prediction,
}

impl NCandSearch {
    /// The paper's configuration: N_cand = 6, B_hat = 1500 MPa, W_up = 0.01 MPa, W_uF = 2 N,
    /// Heun's estimator.
    pub fn paper() -> Self {
        Self::new(default_n_cand())
    }

    /// The paper's weights and estimator with `n_cand` candidates per side.
    pub fn new(n_cand: usize) -> Self {
        Self {
            n_cand,
            bulk_modulus_estimate: default_bulk_modulus(),
            pressure_weight: default_pressure_weight(),
            force_weight: default_force_weight(),
            estimator: default_estimator(),
            runtime: None,
        }
    }

    /// Whether [`prepare`](ForceController::prepare) has built the tables.
    pub fn is_prepared(&self) -> bool {
        self.runtime.is_some()
    }
}

impl Default for NCandSearch {
    fn default() -> Self {
        Self::paper()
    }
}

/// Whether a candidate whose cost is at least `least` may still cost at most `bound`: a
/// NaN bound is never ruled out.
#[inline(always)]
fn may_reach(least: f64, bound: f64) -> bool {
    least <= bound || least.is_nan()
}

/// Eq 7 for one side candidate: `|p_ref - p_hat| + W_up b^T u`.
#[inline(always)]
fn side_cost(p_ref: f64, p_hat: f64, weight: f64, size: f64) -> f64 {
    (p_ref - p_hat).abs() + weight * size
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
fn select_best(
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

/// The buffers of eq 7 for one side, sized in `prepare`.
#[derive(Debug, Clone)]
struct SideSelection {
    /// Kept candidate indices (sorted by cost, then index) and their costs.
    keep: Vec<usize>,
    cost: Vec<f64>,
    /// Bounds on every candidate's prediction, and on its cost.
    lower: Vec<f64>,
    upper: Vec<f64>,
    least: Vec<f64>,
    /// The candidates the bounds could not rule out, ascending.
    open: Vec<usize>,
}

impl SideSelection {
    fn new(n_keep: usize, n: usize) -> Self {
        Self {
            keep: (0..n_keep).collect(),
            cost: vec![0.0; n_keep],
            lower: vec![0.0; n],
            upper: vec![0.0; n],
            least: vec![0.0; n],
            open: Vec::with_capacity(n),
        }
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
    fn select(
        &mut self,
        estimator: &dyn Estimator,
        step: &ChamberStep,
        side: &SideCandidates,
        p_ref: f64,
        weight: f64,
        pred: &mut [f64],
    ) {
        let n = side.len();
        if self.keep.len() >= n {
            // Every candidate is kept: the selection is the identity (set in prepare).
            estimator.predict(step, side, pred);
            return;
        }
        if estimator.predict_bounds(step, side, &mut self.lower, &mut self.upper)
            && self.select_bounded(estimator, step, side, p_ref, weight, pred)
        {
            return;
        }
        estimator.predict(step, side, pred);
        select_best(
            pred,
            &side.sizes,
            p_ref,
            weight,
            &mut self.keep,
            &mut self.cost,
        );
    }

    /// The selection from the bounds in `lower` / `upper` (left unchanged): predicts only
    /// the candidates that may be kept, exactly, and keeps the best. Returns `false` if the
    /// inputs or bounds are not finite or the estimator cannot predict a subset.
    fn select_bounded(
        &mut self,
        estimator: &dyn Estimator,
        step: &ChamberStep,
        side: &SideCandidates,
        p_ref: f64,
        weight: f64,
        pred: &mut [f64],
    ) -> bool {
        if !(p_ref.is_finite()
            && weight.is_finite()
            && self.predict_open(estimator, step, side, p_ref, weight, pred))
        {
            return false;
        }
        let mut best = Best::new(&mut self.keep, &mut self.cost);
        for &j in &self.open {
            best.offer(j, side_cost(p_ref, pred[j], weight, side.sizes[j]));
        }
        true
    }

    /// From the bounds, finds the candidates that may be kept and predicts them exactly.
    /// Returns `false` if the bounds are unusable or the estimator cannot predict a subset.
    fn predict_open(
        &mut self,
        estimator: &dyn Estimator,
        step: &ChamberStep,
        side: &SideCandidates,
        p_ref: f64,
        weight: f64,
        pred: &mut [f64],
    ) -> bool {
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
            .zip(&side.sizes)
        {
            let (c_lo, c_hi) = (
                side_cost(p_ref, lo, weight, size),
                side_cost(p_ref, hi, weight, size),
            );
            let greatest = c_lo.max(c_hi);
            *least = if lo <= p_ref && p_ref <= hi {
                side_cost(p_ref, p_ref, weight, size)
            } else {
                c_lo.min(c_hi)
            };
            if greatest < worst[n_keep - 1] {
                let mut pos = n_keep - 1;
                while pos > 0 && worst[pos - 1] > greatest {
                    worst[pos] = worst[pos - 1];
                    pos -= 1;
                }
                worst[pos] = greatest;
            }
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
        estimator.predict_subset(step, side, &self.open, pred)
    }
}

#[typetag::serde(name = "n_cand_search")]
impl ForceController for NCandSearch {
    fn prepare(&mut self, ctx: &ControlContext<'_>) -> Result<()> {
        self.runtime = None;
        if self.n_cand == 0 {
            return Err(DhError::InvalidParameter {
                field: "controller.n_cand".to_owned(),
                value: 0.0,
                reason: "must be at least 1".to_owned(),
            });
        }
        validate_weights(
            self.bulk_modulus_estimate,
            Some(self.pressure_weight),
            self.force_weight,
        )?;
        let sides = Sides::build(ctx)?;
        let (na, nb) = (
            self.n_cand.min(sides.a.len()),
            self.n_cand.min(sides.b.len()),
        );
        let w = self.force_weight;
        self.runtime = Some(Box::new(NCandRuntime {
            select_a: SideSelection::new(na, sides.a.len()),
            select_b: SideSelection::new(nb, sides.b.len()),
            weighted_a: sides.a.sizes.iter().map(|s| w * s).collect(),
            weighted_b: sides.b.sizes.iter().map(|s| w * s).collect(),
            sides,
            prediction: Prediction::default(),
        }));
        Ok(())
    }

    fn step(&mut self, m: &Measurements, force_reference: f64, command: &mut ValveCommand) {
        let Some(rt) = self.runtime.as_deref_mut() else {
            *command = ValveCommand::default();
            return;
        };
        let sides = &mut rt.sides;
        let estimator = self.estimator.as_ref();
        let (step_a, step_b) = sides.steps(m, self.bulk_modulus_estimate);
        let refs = sides.references(m, force_reference);
        // Eq 7, predicting only what it needs.
        rt.select_a.select(
            estimator,
            &step_a,
            &sides.a,
            refs.0,
            self.pressure_weight,
            &mut sides.pred_a,
        );
        rt.select_b.select(
            estimator,
            &step_b,
            &sides.b,
            refs.1,
            self.pressure_weight,
            &mut sides.pred_b,
        );
        // Eq 8 over the kept pairs.
        let (mut best, mut best_a, mut best_b) = (f64::INFINITY, 0, 0);
        for &ia in &rt.select_a.keep {
            let d = force_reference - sides.pred_a[ia] * sides.area_a;
            let c_a = rt.weighted_a[ia];
            for &ib in &rt.select_b.keep {
                let j = pair_cost(d, sides.pred_b[ib] * sides.area_b, c_a, rt.weighted_b[ib]);
                if j < best || (j == best && (ia, ib) < (best_a, best_b)) {
                    (best, best_a, best_b) = (j, ia, ib);
                }
            }
        }
        rt.prediction = sides.apply(best_a, best_b, refs, command);
    }

    fn prediction(&self) -> Prediction {
        self.runtime
            .as_ref()
            .map(|rt| rt.prediction)
            .unwrap_or_default()
    }
}

/// Exhaustive search: minimises eq 8 over every four-way combination, every A-side
/// candidate with every B-side candidate (2^16 for the 4 x 4 binary valve, 289^2 = 83521 for
/// the paper's 4 x 16 equal valve). Each side's pressures are predicted once per side
/// candidate; the pair loop scans flat `f64` tables. Refused in `prepare` above
/// [`MAX_EXHAUSTIVE_COMBINATIONS`].
///
/// ```toml
/// type = "exhaustive_search"
/// bulk_modulus_estimate = 1.5e9
/// force_weight = 2.0
/// [estimator]
/// type = "heun"
/// ```
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ExhaustiveSearch {
    /// The controller's bulk modulus estimate `B_hat` (Pa). Paper: 1.5e9.
    #[serde(default = "default_bulk_modulus")]
    pub bulk_modulus_estimate: f64,
    /// Weight `W_up` of eq 7 (Pa per unit of `b^T u`, >= 0). Paper: 1e4. The exhaustive
    /// search minimises eq 8 only, so this weight does not change its choice; it is kept so
    /// that one configuration serves both searches.
    #[serde(default = "default_pressure_weight")]
    pub pressure_weight: f64,
    /// Weight `W_uF` of the opening size in eq 8 (N per unit of `b^T u`, >= 0). Paper: 2.
    #[serde(default = "default_force_weight")]
    pub force_weight: f64,
    /// The one-step pressure estimator. Default (and paper): [`Heun`].
    #[serde(default = "default_estimator")]
    pub estimator: Box<dyn Estimator>,
    #[serde(skip)]
    runtime: Option<Box<ExhaustiveRuntime>>,
}

#[derive(Debug, Clone)]
struct ExhaustiveRuntime {
    sides: Sides,
    /// Weighted sizes `W_uF b^T u` per candidate.
    weighted_a: Vec<f64>,
    weighted_b: Vec<f64>,
    /// `F_ref - p_hatA A_A` per A-side candidate, refreshed every step.
    force_a: Vec<f64>,
    /// `p_hatB A_B` per B-side candidate, refreshed every step.
    force_b: Vec<f64>,
    /// The buffers of the bounded search.
    prune: PairPrune,
    prediction: Prediction,
}

/// Candidates kept per side by the eq 7 selection whose best pair gives the exhaustive
/// search its first upper bound.
const HEURISTIC_KEEP: usize = 6;

/// What [`PairPrune::search`] needs besides its buffers.
struct PairInputs<'a> {
    estimator: &'a dyn Estimator,
    step_a: ChamberStep,
    step_b: ChamberStep,
    force_reference: f64,
    /// The pressure references of eq 6 and the weight `W_up` of eq 7.
    references: (f64, f64),
    pressure_weight: f64,
    /// Weighted sizes `W_uF b^T u` per candidate.
    weighted_a: &'a [f64],
    weighted_b: &'a [f64],
}

/// The buffers of [`PairPrune::search`], sized in `prepare`.
#[derive(Debug, Clone)]
struct PairPrune {
    /// Eq 7 per side, with the bounds on the predictions of every candidate.
    select_a: SideSelection,
    select_b: SideSelection,
    /// Intervals of `y_a = -d_a = p_hatA A_A - F_ref` of the rows and of `f_b = p_hatB A_B`
    /// of the columns taking part in the first bounds.
    y_lo: Vec<f64>,
    y_hi: Vec<f64>,
    f_lo: Vec<f64>,
    f_hi: Vec<f64>,
    /// Lower bounds of the least eq 8 of those rows (A candidates) and columns (B
    /// candidates), and the partner that gave each (an index into the other list).
    least_a: Vec<f64>,
    arg_a: Vec<usize>,
    least_b: Vec<f64>,
    arg_b: Vec<usize>,
    /// The rows and columns that may hold the optimum, ascending.
    rows: Vec<usize>,
    cols: Vec<usize>,
    /// Their exact terms: `y = -d` and weighted sizes of the rows, `f` and weighted sizes
    /// of the columns.
    row_y: Vec<f64>,
    row_c: Vec<f64>,
    col_f: Vec<f64>,
    col_c: Vec<f64>,
    /// Scratch: query intervals, bounds and partners, sort order, pair terms.
    q_lo: Vec<f64>,
    q_hi: Vec<f64>,
    least: Vec<f64>,
    arg: Vec<usize>,
    order: Buckets,
    /// The rows and the columns as sites, all of them.
    sites_a: Buckets,
    sites_b: Buckets,
    d: Vec<f64>,
}

impl PairPrune {
    fn new(na: usize, nb: usize) -> Self {
        let n = na.max(nb);
        Self {
            select_a: SideSelection::new(HEURISTIC_KEEP.min(na), na),
            select_b: SideSelection::new(HEURISTIC_KEEP.min(nb), nb),
            y_lo: Vec::with_capacity(na),
            y_hi: Vec::with_capacity(na),
            f_lo: Vec::with_capacity(nb),
            f_hi: Vec::with_capacity(nb),
            least_a: vec![0.0; na],
            arg_a: vec![0; na],
            least_b: vec![0.0; nb],
            arg_b: vec![0; nb],
            rows: Vec::with_capacity(na),
            cols: Vec::with_capacity(nb),
            row_y: Vec::with_capacity(na),
            row_c: Vec::with_capacity(na),
            col_f: Vec::with_capacity(nb),
            col_c: Vec::with_capacity(nb),
            q_lo: Vec::with_capacity(n),
            q_hi: Vec::with_capacity(n),
            least: Vec::with_capacity(n),
            arg: Vec::with_capacity(n),
            order: Buckets::new(n),
            sites_a: Buckets::new(na),
            sites_b: Buckets::new(nb),
            d: Vec::with_capacity(na),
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
    /// 1. Bounds on every prediction ([`Estimator::predict_bounds`]; without them, the exact
    ///    predictions, as intervals of zero width). `U`: the best exact pair of the
    ///    candidates an N_cand search (eq 7, `HEURISTIC_KEEP` per side) keeps.
    /// 2. A lower bound of the least eq 8 of every row over all columns and of every column
    ///    over all rows ([`least_pair_costs`]), with the partners that gave them, whose
    ///    exact pairs may lower `U`. Rows and columns above `U` are dropped.
    /// 3. The rows are predicted exactly and the columns bounded again against them alone;
    ///    then the columns exactly, the rows against them (now nearly their exact least
    ///    costs; each row's partner lowers `U` to about the optimum), and the columns again.
    /// 4. The product of what remains keeps the lexicographic order of (A index, B index),
    ///    so its scan breaks ties as the full scan does.
    fn search(&mut self, sides: &mut Sides, x: &PairInputs<'_>) -> Option<(usize, usize)> {
        if !x.force_reference.is_finite() {
            return None;
        }
        let bounded = self.bound_predictions(sides, x)?;
        let (area_a, area_b) = (sides.area_a, sides.area_b);
        let cost = |sides: &Sides, a: usize, b: usize| {
            pair_cost(
                x.force_reference - sides.pred_a[a] * area_a,
                sides.pred_b[b] * area_b,
                x.weighted_a[a],
                x.weighted_b[b],
            )
        };
        // U from the N_cand candidates (their predictions are exact).
        let mut bound = f64::INFINITY;
        for &a in &self.select_a.keep {
            for &b in &self.select_b.keep {
                bound = bound.min(cost(sides, a, b));
            }
        }
        if !bound.is_finite() {
            return None;
        }
        // Every pair costs at least c_a + c_b: only rows and columns that can reach U with
        // the cheapest partner take part.
        let least_c_a = x.weighted_a.iter().fold(f64::INFINITY, |m, &c| m.min(c));
        let least_c_b = x.weighted_b.iter().fold(f64::INFINITY, |m, &c| m.min(c));
        self.rows.clear();
        self.rows.extend(
            (0..x.weighted_a.len()).filter(|&a| may_reach(x.weighted_a[a] + least_c_b, bound)),
        );
        self.cols.clear();
        self.cols.extend(
            (0..x.weighted_b.len()).filter(|&b| may_reach(x.weighted_b[b] + least_c_a, bound)),
        );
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
        let rows = Intervals {
            lo: &self.y_lo,
            hi: &self.y_hi,
            cost: &self.row_c,
        };
        let cols = Intervals {
            lo: &self.f_lo,
            hi: &self.f_hi,
            cost: &self.col_c,
        };
        // Bounds of every row against the columns and of every column against the rows,
        // with their partners (measured only where they may reach U). Too few distinct
        // sites to bucket: keep them all.
        let (nr, nc) = (self.rows.len(), self.cols.len());
        let bounded_pairs = least_pair_costs(
            cols,
            rows,
            bound,
            &mut self.sites_b,
            &mut self.least_a[..nr],
            &mut self.arg_a[..nr],
        ) && least_pair_costs(
            rows,
            cols,
            bound,
            &mut self.sites_a,
            &mut self.least_b[..nc],
            &mut self.arg_b[..nc],
        );
        if bounded_pairs {
            // The partners of the row and of the column of least bound may lower U.
            let k0 = first_min(&self.least_a[..nr]);
            let k1 = first_min(&self.least_b[..nc]);
            let (a0, b0) = (self.rows[k0], self.cols[self.arg_a[k0]]);
            let (a1, b1) = (self.rows[self.arg_b[k1]], self.cols[k1]);
            if bounded
                && !(predict_pair(
                    x.estimator,
                    &x.step_a,
                    &sides.a,
                    [a0, a1],
                    &mut sides.pred_a,
                ) && predict_pair(
                    x.estimator,
                    &x.step_b,
                    &sides.b,
                    [b0, b1],
                    &mut sides.pred_b,
                ))
            {
                return None;
            }
            bound = bound.min(cost(sides, a0, b0)).min(cost(sides, a1, b1));
            let mut k = 0;
            let least = &self.least_a;
            self.rows.retain(|_| {
                k += 1;
                may_reach(least[k - 1], bound)
            });
            let mut k = 0;
            let least = &self.least_b;
            self.cols.retain(|_| {
                k += 1;
                may_reach(least[k - 1], bound)
            });
        }

        // 3. Rows exactly; columns against them.
        if bounded
            && !x
                .estimator
                .predict_subset(&x.step_a, &sides.a, &self.rows, &mut sides.pred_a)
        {
            return None;
        }
        self.compact_rows(sides, x);
        if self.refine_cols_against_rows(false, x.weighted_b, bound, area_b) {
            // The column of least bound, exactly, with its partner row.
            let k = first_min(&self.least);
            let (b, a) = (self.cols[k], self.rows[self.arg[k]]);
            if bounded
                && !x.estimator.predict_subset(
                    &x.step_b,
                    &sides.b,
                    std::slice::from_ref(&b),
                    &mut sides.pred_b,
                )
            {
                return None;
            }
            bound = bound.min(cost(sides, a, b));
            self.keep_cols(bound);
        }
        // Columns exactly; rows against them, each with its partner.
        if bounded
            && !x
                .estimator
                .predict_subset(&x.step_b, &sides.b, &self.cols, &mut sides.pred_b)
        {
            return None;
        }
        self.compact_cols(sides, x);
        if self.refine_rows_against_cols(bound) {
            for (k, &a) in self.rows.iter().enumerate() {
                bound = bound.min(cost(sides, a, self.cols[self.arg[k]]));
            }
            self.keep_rows(bound);
            self.compact_rows(sides, x);
            if self.refine_cols_against_rows(true, x.weighted_b, bound, area_b) {
                self.keep_cols(bound);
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
        let (_, flat) = all_pairs_min(&self.d, &self.row_c, &self.col_f, &self.col_c);
        let nc = self.cols.len();
        Some((self.rows[flat / nc], self.cols[flat % nc]))
    }

    /// Step 1: the bounds of every prediction into `select_a` / `select_b` and the eq 7
    /// selections there (exact predictions of the kept candidates). Returns whether the
    /// estimator gave bounds (else every prediction is exact), `None` on failure.
    fn bound_predictions(&mut self, sides: &mut Sides, x: &PairInputs<'_>) -> Option<bool> {
        let (sa, sb) = (&mut self.select_a, &mut self.select_b);
        let (est, step_a, step_b) = (x.estimator, &x.step_a, &x.step_b);
        let bounded = est.predict_bounds(step_a, &sides.a, &mut sa.lower, &mut sa.upper)
            && est.predict_bounds(step_b, &sides.b, &mut sb.lower, &mut sb.upper);
        if bounded {
            let (ra, rb) = x.references;
            let w = x.pressure_weight;
            let kept = sa.select_bounded(est, step_a, &sides.a, ra, w, &mut sides.pred_a)
                && sb.select_bounded(est, step_b, &sides.b, rb, w, &mut sides.pred_b);
            return kept.then_some(true);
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
        self.least.clear();
        self.least.resize(self.cols.len(), 0.0);
        self.arg.clear();
        self.arg.resize(self.cols.len(), 0);
        least_pair_costs(
            Intervals {
                lo: &self.row_y,
                hi: &self.row_y,
                cost: &self.row_c,
            },
            Intervals {
                lo: &self.q_lo,
                hi: &self.q_hi,
                cost: &self.col_c,
            },
            cutoff,
            &mut self.order,
            &mut self.least,
            &mut self.arg,
        )
    }

    /// Bounds every kept row (exact) against the kept columns (exact) into `least` / `arg`
    /// (indices into `cols`). Returns `false` if the bounds cannot be computed.
    fn refine_rows_against_cols(&mut self, cutoff: f64) -> bool {
        self.least.clear();
        self.least.resize(self.rows.len(), 0.0);
        self.arg.clear();
        self.arg.resize(self.rows.len(), 0);
        least_pair_costs(
            Intervals {
                lo: &self.col_f,
                hi: &self.col_f,
                cost: &self.col_c,
            },
            Intervals {
                lo: &self.row_y,
                hi: &self.row_y,
                cost: &self.row_c,
            },
            cutoff,
            &mut self.order,
            &mut self.least,
            &mut self.arg,
        )
    }

    /// Keeps the columns whose bound in `least` is at most `bound`.
    fn keep_cols(&mut self, bound: f64) {
        let mut k = 0;
        let least = &self.least;
        self.cols.retain(|_| {
            let keep = may_reach(least[k], bound);
            k += 1;
            keep
        });
    }

    /// Keeps the rows whose bound in `least` is at most `bound`.
    fn keep_rows(&mut self, bound: f64) {
        let mut k = 0;
        let least = &self.least;
        self.rows.retain(|_| {
            let keep = may_reach(least[k], bound);
            k += 1;
            keep
        });
    }
}

/// Predicts the (one or two) candidates `pair` exactly.
fn predict_pair(
    estimator: &dyn Estimator,
    step: &ChamberStep,
    side: &SideCandidates,
    pair: [usize; 2],
    pred: &mut [f64],
) -> bool {
    let sorted = [pair[0].min(pair[1]), pair[0].max(pair[1])];
    let n = if sorted[0] == sorted[1] { 1 } else { 2 };
    estimator.predict_subset(step, side, &sorted[..n], pred)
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

impl ExhaustiveSearch {
    /// The paper's weights (B_hat = 1500 MPa, W_uF = 2 N) and Heun's estimator.
    pub fn paper() -> Self {
        Self {
            bulk_modulus_estimate: default_bulk_modulus(),
            pressure_weight: default_pressure_weight(),
            force_weight: default_force_weight(),
            estimator: default_estimator(),
            runtime: None,
        }
    }

    /// Whether [`prepare`](ForceController::prepare) has built the tables.
    pub fn is_prepared(&self) -> bool {
        self.runtime.is_some()
    }
}

impl Default for ExhaustiveSearch {
    fn default() -> Self {
        Self::paper()
    }
}

/// Independent accumulators of the vectorised pair scans.
const LANES: usize = 8;

/// The flat index `ia * n_b + ib` and the cost of the least eq 8 over every pair, lowest
/// index on ties, where row `ia` has `d = F_ref - p_hatA A_A` (`d[ia]`) and weighted size
/// `c_a[ia]`, and column `ib` has `f_b[ib] = p_hatB A_B` and `c_b[ib]`.
///
/// Two passes over flat slices, both written as `LANES` independent lanes so that they
/// vectorise: the first finds the least cost (compare-and-select, a `NaN` cost never
/// wins), the second the first pair in the lexicographic (row, column) order whose cost
/// equals it, stopping there. Both evaluate the same expression, so the second pass finds
/// the first pass's minimum bit for bit. If every cost is `NaN` the first pair is returned.
#[inline]
fn all_pairs_min(d: &[f64], c_a: &[f64], f_b: &[f64], c_b: &[f64]) -> (f64, usize) {
    let nb = f_b.len().min(c_b.len());
    let (f_b, c_b) = (&f_b[..nb], &c_b[..nb]);
    let tail = nb / LANES * LANES;
    let mut lanes = [f64::INFINITY; LANES];
    let mut least = f64::INFINITY;
    for (&d, &c_a) in d.iter().zip(c_a) {
        for (f, c) in f_b.chunks_exact(LANES).zip(c_b.chunks_exact(LANES)) {
            for l in 0..LANES {
                let j = pair_cost(d, f[l], c_a, c[l]);
                lanes[l] = if j < lanes[l] { j } else { lanes[l] };
            }
        }
        for ib in tail..nb {
            let j = pair_cost(d, f_b[ib], c_a, c_b[ib]);
            least = if j < least { j } else { least };
        }
    }
    for v in lanes {
        least = if v < least { v } else { least };
    }
    if least == f64::INFINITY {
        return (least, 0);
    }
    for (ia, (&d, &c_a)) in d.iter().zip(c_a).enumerate() {
        for (k, (f, c)) in f_b
            .chunks_exact(LANES)
            .zip(c_b.chunks_exact(LANES))
            .enumerate()
        {
            let mut hit = false;
            for l in 0..LANES {
                hit |= pair_cost(d, f[l], c_a, c[l]) == least;
            }
            if hit {
                let l = (0..LANES)
                    .position(|l| pair_cost(d, f[l], c_a, c[l]) == least)
                    .unwrap_or(0);
                return (least, ia * nb + k * LANES + l);
            }
        }
        for ib in tail..nb {
            if pair_cost(d, f_b[ib], c_a, c_b[ib]) == least {
                return (least, ia * nb + ib);
            }
        }
    }
    (least, 0)
}

#[typetag::serde(name = "exhaustive_search")]
impl ForceController for ExhaustiveSearch {
    fn prepare(&mut self, ctx: &ControlContext<'_>) -> Result<()> {
        self.runtime = None;
        validate_weights(
            self.bulk_modulus_estimate,
            Some(self.pressure_weight),
            self.force_weight,
        )?;
        let sides = Sides::build(ctx)?;
        let count = sides.a.len() as u128 * sides.b.len() as u128;
        if count > MAX_EXHAUSTIVE_COMBINATIONS {
            return Err(DhError::TooLarge {
                field: "controller".to_owned(),
                count,
                limit: MAX_EXHAUSTIVE_COMBINATIONS,
            });
        }
        let w = self.force_weight;
        let weighted_b: Vec<f64> = sides.b.sizes.iter().map(|s| w * s).collect();
        self.runtime = Some(Box::new(ExhaustiveRuntime {
            weighted_a: sides.a.sizes.iter().map(|s| w * s).collect(),
            weighted_b,
            force_a: vec![0.0; sides.a.len()],
            force_b: vec![0.0; sides.b.len()],
            prune: PairPrune::new(sides.a.len(), sides.b.len()),
            sides,
            prediction: Prediction::default(),
        }));
        Ok(())
    }

    fn step(&mut self, m: &Measurements, force_reference: f64, command: &mut ValveCommand) {
        let Some(rt) = self.runtime.as_deref_mut() else {
            *command = ValveCommand::default();
            return;
        };
        let sides = &mut rt.sides;
        let estimator = self.estimator.as_ref();
        let (step_a, step_b) = sides.steps(m, self.bulk_modulus_estimate);
        let references = sides.references(m, force_reference);
        let inputs = PairInputs {
            estimator,
            step_a,
            step_b,
            force_reference,
            references,
            pressure_weight: self.pressure_weight,
            weighted_a: &rt.weighted_a,
            weighted_b: &rt.weighted_b,
        };
        if let Some((ia, ib)) = rt.prune.search(sides, &inputs) {
            rt.prediction = sides.apply(ia, ib, references, command);
            return;
        }
        // Non-finite inputs: every pair, with its NaN rules.
        let refs = sides.predict(estimator, m, self.bulk_modulus_estimate, force_reference);
        for (d, p) in rt.force_a.iter_mut().zip(&sides.pred_a) {
            *d = force_reference - p * sides.area_a;
        }
        for (f, p) in rt.force_b.iter_mut().zip(&sides.pred_b) {
            *f = p * sides.area_b;
        }
        let (_, flat) = all_pairs_min(&rt.force_a, &rt.weighted_a, &rt.force_b, &rt.weighted_b);
        let nb = sides.b.len();
        rt.prediction = sides.apply(flat / nb, flat % nb, refs, command);
    }

    fn prediction(&self) -> Prediction {
        self.runtime
            .as_ref()
            .map(|rt| rt.prediction)
            .unwrap_or_default()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use dh_core::CylinderGeometry;

    fn measurements(pa: f64, pb: f64, x: f64, v: f64) -> Measurements {
        Measurements {
            time: 0.0,
            position: x,
            velocity: v,
            pressure_a: pa,
            pressure_b: pb,
            supply_pressure: 10e6,
            tank_pressure: 0.0,
        }
    }

    #[test]
    fn pressure_references_reproduce_force_and_equal_drops() {
        let g = CylinderGeometry::paper();
        let (aa, ab) = (g.area_a(), g.area_b());
        for f in [-10e3, -1234.5, 0.0, 2e3, 9e3] {
            for (pp, pt) in [(10e6, 0.0), (21e6, 0.3e6)] {
                let (pa, pb) = pressure_references(f, pp, pt, aa, ab);
                assert!((pa * aa - pb * ab - f).abs() < 1e-8 * pp * aa, "{f}");
                assert!(((pp - pa) - (pb - pt)).abs() < 1e-8 * pp, "{f}");
            }
        }
    }

    #[test]
    fn select_best_keeps_least_costs_with_index_tie_break() {
        let pred = [5.0, 1.0, 3.0, 1.0, 0.0, 3.0, 9.0];
        let sizes = [0.0; 7];
        let mut keep = [0usize; 3];
        let mut cost = [0.0; 3];
        select_best(&pred, &sizes, 0.0, 1.0, &mut keep, &mut cost);
        assert_eq!(keep, [4, 1, 3]);
        assert_eq!(cost, [0.0, 1.0, 1.0]);
        let mut keep = [0usize; 1];
        let mut cost = [0.0; 1];
        select_best(&pred, &sizes, 3.0, 1.0, &mut keep, &mut cost);
        assert_eq!(keep, [2]);
        // Sizes enter with their weight.
        let sizes = [0.0, 0.0, 0.0, 0.0, 10.0, 0.0, 0.0];
        let mut keep = [0usize; 2];
        let mut cost = [0.0; 2];
        select_best(&pred, &sizes, 0.0, 1.0, &mut keep, &mut cost);
        assert_eq!(keep, [1, 3]);
    }

    #[test]
    fn select_best_matches_a_sort() {
        let pred: Vec<f64> = (0..289).map(|j| ((j * 7919) % 101) as f64).collect();
        let sizes = vec![0.0; pred.len()];
        for n in [1, 2, 6, 17, 288] {
            let mut keep = vec![0usize; n];
            let mut cost = vec![0.0; n];
            select_best(&pred, &sizes, 50.0, 0.0, &mut keep, &mut cost);
            let mut all: Vec<usize> = (0..pred.len()).collect();
            all.sort_by(|&a, &b| {
                let (ca, cb) = ((50.0 - pred[a]).abs(), (50.0 - pred[b]).abs());
                ca.partial_cmp(&cb).unwrap().then(a.cmp(&b))
            });
            assert_eq!(keep, all[..n], "n = {n}");
        }
    }

    #[test]
    fn all_pairs_min_matches_scalar_scan() {
        for (na, nb) in [(1, 1), (3, 7), (2, 8), (5, 9), (4, 16), (3, 17), (2, 289)] {
            let f: Vec<f64> = (0..nb).map(|j| ((j * 37) % 11) as f64 * 100.0).collect();
            let c: Vec<f64> = (0..nb).map(|j| (j % 3) as f64).collect();
            let d: Vec<f64> = (0..na).map(|i| -(((i * 53) % 13) as f64) * 90.0).collect();
            let ca: Vec<f64> = (0..na).map(|i| (i % 2) as f64).collect();
            let got = all_pairs_min(&d, &ca, &f, &c);
            let mut best = (f64::INFINITY, 0);
            for i in 0..na {
                for j in 0..nb {
                    let v = pair_cost(d[i], f[j], ca[i], c[j]);
                    if v < best.0 {
                        best = (v, i * nb + j);
                    }
                }
            }
            assert_eq!(got, best, "{na} x {nb}");
        }
        // NaN never wins; all-NaN falls back to the first pair.
        assert_eq!(
            all_pairs_min(&[f64::NAN, 0.0], &[0.0; 2], &[1.0; 9], &[0.0; 9]).1,
            9
        );
        assert_eq!(
            all_pairs_min(&[f64::NAN], &[0.0], &[1.0; 9], &[0.0; 9]).1,
            0
        );
    }

    #[test]
    fn closes_valves_before_prepare_and_rejects_bad_fields() {
        let mut c = NCandSearch::paper();
        let mut cmd = ValveCommand {
            pa: 3,
            at: 1,
            pb: 7,
            bt: 1,
        };
        c.step(&measurements(5e6, 5e6, 0.2, 0.0), 1e3, &mut cmd);
        assert_eq!(cmd, ValveCommand::default());
        let mut e = ExhaustiveSearch::paper();
        cmd.pa = 5;
        e.step(&measurements(5e6, 5e6, 0.2, 0.0), 1e3, &mut cmd);
        assert_eq!(cmd, ValveCommand::default());

        let g = CylinderGeometry::paper();
        let valve = dh_valves::paper_equal_4x16();
        let ctx = ControlContext {
            geometry: &g,
            valve: &valve,
            sample_time: 4e-3,
        };
        let msg = |r: Result<()>| r.unwrap_err().to_string();
        c.n_cand = 0;
        assert!(msg(c.prepare(&ctx)).contains("controller.n_cand"));
        c = NCandSearch::paper();
        c.bulk_modulus_estimate = -1.0;
        assert!(msg(c.prepare(&ctx)).contains("controller.bulk_modulus_estimate"));
        c = NCandSearch::paper();
        c.pressure_weight = f64::NAN;
        assert!(msg(c.prepare(&ctx)).contains("controller.pressure_weight"));
        e.force_weight = -2.0;
        assert!(msg(e.prepare(&ctx)).contains("controller.force_weight"));
        assert!(!e.is_prepared());
        let bad_ts = ControlContext {
            sample_time: 0.0,
            ..ctx
        };
        assert!(msg(NCandSearch::paper().prepare(&bad_ts)).contains("sample_time"));
    }

    #[test]
    fn exhaustive_refuses_too_many_combinations() {
        let g = CylinderGeometry::paper();
        // 7-bit binary DFCUs: 2^7 x 2^7 = 2^14 candidates per side.
        let big = dh_valves::Binary {
            bits: 7,
            unit: dh_valves::ValveSpec::paper(),
        };
        let valve = dh_core::PerPath::from_fn(|_| Box::new(big.clone()) as Box<dyn dh_core::Valve>);
        let ctx = ControlContext {
            geometry: &g,
            valve: &valve,
            sample_time: 4e-3,
        };
        // 2^14 x 2^14 = 2^28 four-way combinations.
        let err = ExhaustiveSearch::paper().prepare(&ctx).unwrap_err();
        assert!(matches!(err, DhError::TooLarge { ref field, .. } if field == "controller"));
        // The N_cand search handles it.
        let mut n = NCandSearch::paper();
        n.prepare(&ctx).unwrap();
        let mut cmd = ValveCommand::default();
        n.step(&measurements(5e6, 5e6, 0.2, 0.0), 2e3, &mut cmd);
        assert!(n.prediction().force.is_finite());
    }

    #[test]
    fn tracks_a_force_reference_in_the_right_direction() {
        let g = CylinderGeometry::paper();
        let valve = dh_valves::paper_equal_4x16();
        let ctx = ControlContext {
            geometry: &g,
            valve: &valve,
            sample_time: 4e-3,
        };
        let mut c = NCandSearch::paper();
        c.prepare(&ctx).unwrap();
        let m = measurements(4e6, 4e6, 0.2, 0.0);
        let f_now = g.force(4e6, 4e6);
        let mut cmd = ValveCommand::default();
        c.step(&m, f_now + 3e3, &mut cmd);
        assert!(cmd.pa > 0 && cmd.bt > 0, "{cmd:?}");
        let p = c.prediction();
        assert!(p.force > f_now);
        let (ra, rb) = pressure_references(f_now + 3e3, 10e6, 0.0, g.area_a(), g.area_b());
        assert_eq!((p.pressure_a_ref, p.pressure_b_ref), (ra, rb));
        c.step(&m, f_now - 3e3, &mut cmd);
        assert!(cmd.at > 0 && cmd.pb > 0, "{cmd:?}");
        assert!(c.prediction().force < f_now);
    }

    /// Heun without bounds: the searches take their paths that predict every candidate.
    #[derive(Debug, Clone, Serialize, Deserialize)]
    struct Unbounded;

    #[typetag::serde(name = "test_unbounded_heun")]
    impl Estimator for Unbounded {
        fn predict(&self, step: &ChamberStep, candidates: &SideCandidates, out: &mut [f64]) {
            Heun {}.predict(step, candidates, out);
        }

        fn order(&self) -> u32 {
            2
        }
    }

    /// Samples over the whole range (pressures 0 ... 10 MPa, the stroke, +-0.3 m/s,
    /// +-10 kN) and near the balanced pressures with small forces, as in a tracking run.
    fn samples(n: usize) -> Vec<(Measurements, f64)> {
        let mut state = 0x5eed_u64;
        let mut unit = move || {
            state = state
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (state >> 11) as f64 / (1u64 << 53) as f64
        };
        (0..n)
            .map(|k| {
                if k % 2 == 0 {
                    let m = measurements(
                        10e6 * unit(),
                        10e6 * unit(),
                        0.5 * unit(),
                        0.6 * unit() - 0.3,
                    );
                    (m, 20e3 * unit() - 10e3)
                } else {
                    let m = measurements(
                        4.29e6 + 1e6 * (unit() - 0.5),
                        5.71e6 + 1e6 * (unit() - 0.5),
                        0.2 + 0.12 * unit(),
                        0.45 * unit() - 0.225,
                    );
                    (m, 2e3 * unit() - 1e3)
                }
            })
            .collect()
    }

    fn context_for<'a>(
        g: &'a CylinderGeometry,
        valve: &'a dh_core::FourWayValve,
    ) -> ControlContext<'a> {
        ControlContext {
            geometry: g,
            valve,
            sample_time: 4e-3,
        }
    }

    #[test]
    fn bounded_n_cand_search_equals_the_full_one() {
        let g = CylinderGeometry::paper();
        for valve in [dh_valves::paper_equal_4x16(), dh_valves::binary_4x4()] {
            let ctx = context_for(&g, &valve);
            for n in [1, 2, 6, 17] {
                let mut fast = NCandSearch::new(n);
                let mut full = NCandSearch::new(n);
                full.estimator = Box::new(Unbounded);
                fast.prepare(&ctx).unwrap();
                full.prepare(&ctx).unwrap();
                let (mut c1, mut c2) = (ValveCommand::default(), ValveCommand::default());
                for (k, (m, f)) in samples(300).iter().enumerate() {
                    fast.step(m, *f, &mut c1);
                    full.step(m, *f, &mut c2);
                    assert_eq!(c1, c2, "n = {n}, sample {k}");
                    assert_eq!(fast.prediction(), full.prediction(), "n = {n}, sample {k}");
                }
            }
        }
    }

    #[test]
    fn bounded_exhaustive_search_equals_the_scan_of_every_pair() {
        let g = CylinderGeometry::paper();
        for valve in [dh_valves::binary_4x4(), dh_valves::paper_equal_4x16()] {
            let ctx = context_for(&g, &valve);
            let mut fast = ExhaustiveSearch::paper();
            let mut exact = ExhaustiveSearch::paper();
            exact.estimator = Box::new(Unbounded);
            fast.prepare(&ctx).unwrap();
            exact.prepare(&ctx).unwrap();
            let mut sides = Sides::build(&ctx).unwrap();
            let w: Vec<f64> = sides.a.sizes.iter().map(|s| 2.0 * s).collect();
            let wb: Vec<f64> = sides.b.sizes.iter().map(|s| 2.0 * s).collect();
            let (mut c1, mut c2) = (ValveCommand::default(), ValveCommand::default());
            let count = if valve.pa.openings("v").unwrap().len() == 16 {
                300
            } else {
                40
            };
            for (k, (m, f)) in samples(count).iter().enumerate() {
                fast.step(m, *f, &mut c1);
                exact.step(m, *f, &mut c2);
                // The reference: every prediction, every pair.
                let refs = sides.predict(&Heun {}, m, 1.5e9, *f);
                let d: Vec<f64> = sides.pred_a.iter().map(|p| f - p * sides.area_a).collect();
                let fb: Vec<f64> = sides.pred_b.iter().map(|p| p * sides.area_b).collect();
                let (_, flat) = all_pairs_min(&d, &w, &fb, &wb);
                let nb = sides.b.len();
                let mut expected = ValveCommand::default();
                let p = sides.apply(flat / nb, flat % nb, refs, &mut expected);
                assert_eq!(c1, expected, "sample {k}");
                assert_eq!(c2, expected, "sample {k}");
                assert_eq!(fast.prediction(), p, "sample {k}");
                assert_eq!(exact.prediction(), p, "sample {k}");
            }
        }
    }
}
