//! The exhaustive search: eq 8 over every four-way combination, pruned exactly.

use serde::{Deserialize, Serialize};

use dh_core::{
    Chamber, ControlContext, DhError, Diagnostics, ForceController, Measurements, Prediction,
    Result, ValveCommand,
};

use super::prune::{PairInputs, PairPrune};
use super::{flat_search_file, pair_cost, search_controller_config, SearchCore, SearchSettings};

/// The largest number of four-way combinations (A-side x B-side candidates) an
/// [`ExhaustiveSearch`] may evaluate per sample: 2^32 (about 4.3 billion, the 4 x 8-bit
/// binary valve). Larger valves are refused when building with [`DhError::TooLarge`].
///
/// What bounds it is the time per control step (memory grows with the candidates of each
/// side, not with their combinations, and those are bounded by
/// [`MAX_SIDE_CANDIDATES`](dh_core::control::MAX_SIDE_CANDIDATES)): a 4-s `dh simulate`
/// of the 4 x 8 binary valve (2^32) took about 2.2 ms of CPU a step, within the paper's
/// Ts = 4 ms, and 20 MB; the 4 x 9 one (2^36) about 11 ms a step, beyond Ts. Figures and
/// commands: docs/PERFORMANCE.md, "Layout limits".
pub const MAX_EXHAUSTIVE_COMBINATIONS: u128 = 1 << 32;

/// Exhaustive search: minimises eq 8 over every four-way combination, every A-side
/// candidate with every B-side candidate (2^16 for the 4 x 4 binary valve, 289^2 = 83521 for
/// the paper's 4 x 16 equal valve). Builds an [`ExhaustiveSearch`]; refused above
/// [`MAX_EXHAUSTIVE_COMBINATIONS`].
///
/// The shared `pressure_weight` (`W_up` of eq 7) does not change the exhaustive search's
/// choice, which minimises eq 8 only; it is kept so that one configuration serves both
/// searches (and it orders the candidates whose best pair gives the pruning a first bound
/// at the first step, and where the last pair chosen gives a loose one).
///
/// ```toml
/// type = "exhaustive_search"
/// bulk_modulus_estimate = 1.5e9
/// force_weight = 2.0
/// [estimator]
/// type = "heun"
/// ```
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
#[serde(from = "ExhaustiveFile", into = "ExhaustiveFile")]
pub struct ExhaustiveSearchConfig {
    /// The settings shared with the N_cand search (keys of the controller table).
    pub settings: SearchSettings,
}

flat_search_file!(
    /// The scenario-file form of [`ExhaustiveSearchConfig`].
    ExhaustiveFile {}
);

impl From<ExhaustiveFile> for ExhaustiveSearchConfig {
    fn from(f: ExhaustiveFile) -> Self {
        Self {
            settings: f.settings(),
        }
    }
}

impl From<ExhaustiveSearchConfig> for ExhaustiveFile {
    fn from(c: ExhaustiveSearchConfig) -> Self {
        ExhaustiveFile::with_settings(c.settings)
    }
}

impl ExhaustiveSearchConfig {
    /// The paper's settings ([`SearchSettings::paper`]).
    pub fn paper() -> Self {
        Self::default()
    }

    /// Validates the description and builds the search.
    pub fn build_search(&self, ctx: &ControlContext<'_>) -> Result<ExhaustiveSearch> {
        let core = self.settings.build(ctx)?;
        Ok(ExhaustiveSearch {
            pairs: ExactPairSearch::new(&core)?,
            core,
            steps: 0,
        })
    }
}

search_controller_config!(ExhaustiveSearchConfig, "exhaustive_search");

/// The exhaustive search, built by [`ExhaustiveSearchConfig`]: [`ExactPairSearch`] on a
/// [`SearchCore`].
#[derive(Debug, Clone)]
pub struct ExhaustiveSearch {
    core: SearchCore,
    pairs: ExactPairSearch,
    /// Steps taken.
    steps: u64,
}

impl ForceController for ExhaustiveSearch {
    fn step(&mut self, m: &Measurements, force_reference: f64, command: &mut ValveCommand) {
        self.steps += 1;
        let (ia, ib) = self.pairs.best_pair(&mut self.core, m, force_reference);
        let references = self.core.references(m, force_reference);
        self.core.apply(ia, ib, references, command);
    }

    fn prediction(&self) -> Prediction {
        self.core.prediction
    }

    fn set_valve_conditions(&mut self, conditions: &dh_core::ValveConditions) -> bool {
        self.core.set_conditions(conditions);
        true
    }

    fn set_wear_levelling(&mut self, on: bool) -> bool {
        self.core.set_wear_levelling(on);
        true
    }

    fn diagnostics(&self) -> Diagnostics {
        let n = self.core.side(Chamber::A).len() * self.core.side(Chamber::B).len();
        vec![
            ("steps".to_owned(), self.steps as f64),
            ("full_scans".to_owned(), self.pairs.full_scans() as f64),
            ("combinations".to_owned(), n as f64),
        ]
    }
}

/// Eq 8 over every pair of a [`SearchCore`]'s side candidates (every four-way
/// combination), exactly and fast: the exhaustive search's building block, public so that
/// a search of your own (e.g. one that searches every pair only in some samples, or checks
/// a heuristic's choice) gets its speed.
///
/// [`best_pair`](Self::best_pair) returns bit for bit the pair that predicting every
/// candidate ([`SearchCore::predict_all`]) and scanning every pair with [`pair_cost`]
/// (lower `(A index, B index)` on equal cost) returns, but predicts exactly only the
/// candidates that the estimator's bounds ([`Estimator::predict_bounds`](dh_core::Estimator::predict_bounds))
/// cannot rule out and evaluates few pair costs (the [module's](super) "Predicting only
/// what the choice needs"). With non-finite inputs, or an estimator without bounds, it
/// predicts every candidate and scans every pair, with the scan's `NaN` rules.
///
/// ```
/// use dh_controllers::force::{ExactPairSearch, SearchSettings};
/// use dh_core::{Chamber, ControlContext, CylinderGeometry, Measurements, ValveCommand};
///
/// let (geometry, valve) = (CylinderGeometry::paper(), dh_valves::paper_equal_4x16());
/// let ctx = ControlContext { geometry: &geometry, valve: &valve, sample_time: 4e-3 };
/// let mut core = SearchSettings::paper().build(&ctx).unwrap();
/// let mut pairs = ExactPairSearch::new(&core).unwrap(); // buffers: build time
///
/// let m = Measurements {
///     position: 0.2, pressure_a: 4e6, pressure_b: 5e6, supply_pressure: 10e6,
///     ..Default::default()
/// };
/// let f_ref = 5_000.0;
/// let (a, b) = pairs.best_pair(&mut core, &m, f_ref); // no allocation
/// let mut command = ValveCommand::default();
/// core.apply(a, b, core.references(&m, f_ref), &mut command); // records the pair's prediction
/// assert!(a < core.side(Chamber::A).len() && b < core.side(Chamber::B).len());
/// assert!(core.prediction().force.is_finite());
/// ```
#[derive(Debug, Clone)]
pub struct ExactPairSearch {
    /// `F_ref - p_hatA A_A` per A-side candidate, refreshed every step (non-finite inputs).
    force_a: Vec<f64>,
    /// `p_hatB A_B` per B-side candidate, refreshed every step (non-finite inputs).
    force_b: Vec<f64>,
    /// The buffers of the bounded search.
    prune: PairPrune,
    /// Steps that scanned every pair (non-finite inputs or no bounds).
    full_scans: u64,
}

impl ExactPairSearch {
    /// The buffers for `core`'s candidates (allocates: call it when building). Refused
    /// with [`DhError::TooLarge`] when the pairs exceed [`MAX_EXHAUSTIVE_COMBINATIONS`].
    pub fn new(core: &SearchCore) -> Result<Self> {
        let (na, nb) = (core.sides.a.len(), core.sides.b.len());
        let count = na as u128 * nb as u128;
        if count > MAX_EXHAUSTIVE_COMBINATIONS {
            return Err(DhError::TooLarge {
                field: String::new(),
                what: format!("pairs of side candidates ({na} x {nb}) to search"),
                advice: "; search N_cand candidates a side instead: `type = \"n_cand_search\"` \
                         (`--set controller.type=n_cand_search`)"
                    .to_owned(),
                count,
                limit: MAX_EXHAUSTIVE_COMBINATIONS,
            });
        }
        Ok(Self {
            force_a: vec![0.0; na],
            force_b: vec![0.0; nb],
            prune: PairPrune::new(na, nb),
            full_scans: 0,
        })
    }

    /// The pair `(A index, B index)` of least eq 8 over every pair of `core`'s candidates
    /// for the measurements `m` and `force_reference` (N), lowest `(A, B)` on ties. The
    /// core's predictions ([`SearchCore::prediction_of`]) are then exact for the pair
    /// returned (others may be stale), so [`SearchCore::apply`] records its prediction.
    /// `core` must be the one (or a clone of the one) this was made for. No allocation.
    pub fn best_pair(
        &mut self,
        core: &mut SearchCore,
        m: &Measurements,
        force_reference: f64,
    ) -> (usize, usize) {
        let sides = &mut core.sides;
        let estimator = core.estimator.as_ref();
        let (step_a, step_b) = sides.steps(m);
        let inputs = PairInputs {
            estimator,
            step_a,
            step_b,
            force_reference,
            references: sides.references(m, force_reference),
            pressure_weight: core.pressure_weight,
            weighted_a: &core.weighted_a,
            weighted_b: &core.weighted_b,
        };
        if let Some(pair) = self.prune.search(sides, &inputs) {
            return pair;
        }
        // Non-finite inputs: every pair, with its NaN rules.
        self.full_scans += 1;
        sides.predict_all(estimator, &step_a, &step_b);
        for (d, p) in self.force_a.iter_mut().zip(&sides.pred_a) {
            *d = force_reference - p * sides.area_a;
        }
        for (f, p) in self.force_b.iter_mut().zip(&sides.pred_b) {
            *f = p * sides.area_b;
        }
        let (_, flat) = all_pairs_min(
            &self.force_a,
            &core.weighted_a,
            &self.force_b,
            &core.weighted_b,
        );
        let nb = sides.b.len();
        (flat / nb, flat % nb)
    }

    /// How many calls of [`best_pair`](Self::best_pair) predicted every candidate and
    /// scanned every pair (non-finite inputs, or an estimator without bounds).
    pub fn full_scans(&self) -> u64 {
        self.full_scans
    }

    /// How many calls of [`best_pair`](Self::best_pair) bounded only the candidates able to
    /// reach the last pair's cost (for tests of that path).
    #[cfg(test)]
    pub(super) fn subset_bounded(&self) -> u64 {
        self.prune.subset_bounded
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
pub(super) fn all_pairs_min(d: &[f64], c_a: &[f64], f_b: &[f64], c_b: &[f64]) -> (f64, usize) {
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
