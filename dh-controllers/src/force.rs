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
//! Every table and buffer is built in `prepare`; `step` does not allocate and makes one
//! virtual call per side (the estimator), none per candidate.
//!
//! ## Reference
//! Linjama, Huova, Huhtala (2016), eq 6-8.

use serde::{Deserialize, Serialize};

use dh_core::error::{check_non_negative, check_positive};
use dh_core::{
    build_tables, Chamber, ChamberModel, ChamberStep, ControlContext, DhError, Estimator,
    ForceController, Measurements, Prediction, Result, SideCandidates, ValveCommand,
};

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

    /// Predicts both sides into `pred_a` / `pred_b` and returns the pressure references.
    fn predict(
        &mut self,
        estimator: &dyn Estimator,
        m: &Measurements,
        bulk_modulus: f64,
        force_reference: f64,
    ) -> (f64, f64) {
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
        let (step_a, step_b) = (
            step(self.model_a, m.pressure_a),
            step(self.model_b, m.pressure_b),
        );
        estimator.predict(&step_a, &self.a, &mut self.pred_a);
        estimator.predict(&step_b, &self.b, &mut self.pred_b);
        pressure_references(
            force_reference,
            m.supply_pressure,
            m.tank_pressure,
            self.area_a,
            self.area_b,
        )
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
    /// Kept candidate indices per side (sorted by cost, then index) and their costs.
    keep_a: Vec<usize>,
    keep_b: Vec<usize>,
    cost_a: Vec<f64>,
    cost_b: Vec<f64>,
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
    let n = keep.len();
    let mut count = 0;
    for (j, (&p, &s)) in pred.iter().zip(sizes).enumerate() {
        let c = (p_ref - p).abs() + weight * s;
        if count == n && (c.is_nan() || c >= cost[n - 1]) {
            continue;
        }
        // First kept entry of greater cost; equal costs stay ahead (lower index).
        let mut pos = count.min(n - 1);
        while pos > 0 && cost[pos - 1] > c {
            pos -= 1;
        }
        let end = count.min(n - 1);
        keep.copy_within(pos..end, pos + 1);
        cost.copy_within(pos..end, pos + 1);
        keep[pos] = j;
        cost[pos] = c;
        count = (count + 1).min(n);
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
            keep_a: (0..na).collect(),
            keep_b: (0..nb).collect(),
            cost_a: vec![0.0; na],
            cost_b: vec![0.0; nb],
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
        let refs = sides.predict(
            self.estimator.as_ref(),
            m,
            self.bulk_modulus_estimate,
            force_reference,
        );
        // Eq 7; when every candidate is kept the selection is the identity (set in prepare).
        if rt.keep_a.len() < sides.a.len() {
            select_best(
                &sides.pred_a,
                &sides.a.sizes,
                refs.0,
                self.pressure_weight,
                &mut rt.keep_a,
                &mut rt.cost_a,
            );
        }
        if rt.keep_b.len() < sides.b.len() {
            select_best(
                &sides.pred_b,
                &sides.b.sizes,
                refs.1,
                self.pressure_weight,
                &mut rt.keep_b,
                &mut rt.cost_b,
            );
        }
        // Eq 8 over the kept pairs.
        let (mut best, mut best_a, mut best_b) = (f64::INFINITY, 0, 0);
        for &ia in &rt.keep_a {
            let d = force_reference - sides.pred_a[ia] * sides.area_a;
            let c_a = rt.weighted_a[ia];
            for &ib in &rt.keep_b {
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
    prediction: Prediction,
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
        let refs = sides.predict(
            self.estimator.as_ref(),
            m,
            self.bulk_modulus_estimate,
            force_reference,
        );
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
}
