//! The paper's N_cand search (eq 7, then eq 8 over the kept pairs).

use serde::{Deserialize, Serialize};

use dh_core::error::check_at_least_one;
use dh_core::{
    Chamber, ControlContext, Diagnostics, ForceController, Measurements, Prediction, Result,
    ValveCommand, ValveConditions,
};

use super::select::SideSelection;
use super::{flat_search_file, pair_cost, search_controller_config, SearchCore, SearchSettings};

/// The paper's force controller (eq 7 and 8): per side keep the `n_cand` candidates of least
/// `J_side = |p_ref - p_hat| + W_up b^T u`, then apply the pair of least
/// `J = |F_ref - F_hat| + W_uF b^T u` among the `n_cand^2` pairs. Builds an
/// [`NCandSearch`].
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
#[serde(from = "NCandFile", into = "NCandFile")]
pub struct NCandSearchConfig {
    /// Candidates kept per side, `N_cand` (>= 1). Paper: 6. Clamped to each side's count.
    pub n_cand: usize,
    /// The settings shared with the exhaustive search (keys of the controller table).
    pub settings: SearchSettings,
}

flat_search_file!(
    /// The scenario-file form of [`NCandSearchConfig`].
    NCandFile { n_cand: usize = 6 }
);

impl From<NCandFile> for NCandSearchConfig {
    fn from(f: NCandFile) -> Self {
        let n_cand = f.n_cand;
        Self {
            n_cand,
            settings: f.settings(),
        }
    }
}

impl From<NCandSearchConfig> for NCandFile {
    fn from(c: NCandSearchConfig) -> Self {
        NCandFile::with_settings(c.settings, c.n_cand)
    }
}

impl NCandSearchConfig {
    /// The paper's configuration: N_cand = 6 and [`SearchSettings::paper`].
    pub fn paper() -> Self {
        Self::new(6)
    }

    /// The paper's settings with `n_cand` candidates per side.
    pub fn new(n_cand: usize) -> Self {
        Self {
            n_cand,
            settings: SearchSettings::paper(),
        }
    }

    /// Validates the description and builds the search.
    pub fn build_search(&self, ctx: &ControlContext<'_>) -> Result<NCandSearch> {
        check_at_least_one("n_cand", self.n_cand)?;
        let core = self.settings.build(ctx)?;
        let (a, b) = (core.sides.a.len(), core.sides.b.len());
        let mut search = NCandSearch {
            select_a: SideSelection::new(self.n_cand.min(a), a),
            select_b: SideSelection::new(self.n_cand.min(b), b),
            core,
        };
        search.group();
        Ok(search)
    }
}

impl Default for NCandSearchConfig {
    fn default() -> Self {
        Self::paper()
    }
}

search_controller_config!(NCandSearchConfig, "n_cand_search");

/// The N_cand search, built by [`NCandSearchConfig`]: the per-side tables, eq 7's kept
/// candidates and the prediction buffers.
#[derive(Debug, Clone)]
pub struct NCandSearch {
    core: SearchCore,
    /// Eq 7 per side: the kept candidates and the selection's buffers.
    select_a: SideSelection,
    select_b: SideSelection,
}

impl NCandSearch {
    /// Groups both sides' candidates for eq 7's warm start (again after their tables
    /// change).
    fn group(&mut self) {
        self.select_a.group(self.core.side(Chamber::A));
        self.select_b.group(self.core.side(Chamber::B));
    }
}

impl ForceController for NCandSearch {
    fn step(&mut self, m: &Measurements, force_reference: f64, command: &mut ValveCommand) {
        let core = &mut self.core;
        let refs = core.references(m, force_reference);
        let (step_a, step_b) = core.steps(m);
        // Eq 7, predicting only what it needs.
        core.select(Chamber::A, &mut self.select_a, &step_a, refs.0);
        core.select(Chamber::B, &mut self.select_b, &step_b, refs.1);
        // Eq 8 over the kept pairs.
        let (mut best, mut best_a, mut best_b) = (f64::INFINITY, 0, 0);
        for &ia in self.select_a.kept() {
            let d = force_reference - core.force_a(ia);
            let c_a = core.weighted_size(Chamber::A, ia);
            for &ib in self.select_b.kept() {
                let j = pair_cost(d, core.force_b(ib), c_a, core.weighted_size(Chamber::B, ib));
                if j < best || (j == best && (ia, ib) < (best_a, best_b)) {
                    (best, best_a, best_b) = (j, ia, ib);
                }
            }
        }
        core.apply(best_a, best_b, refs, command);
    }

    fn prediction(&self) -> Prediction {
        self.core.prediction()
    }

    fn set_valve_conditions(&mut self, conditions: &ValveConditions) -> bool {
        self.core.set_conditions(conditions);
        self.group();
        true
    }

    fn set_wear_levelling(&mut self, on: bool) -> bool {
        self.core.set_wear_levelling(on);
        true
    }

    fn diagnostics(&self) -> Diagnostics {
        let (sa, ba, pa) = self.select_a.counts();
        let (_, bb, pb) = self.select_b.counts();
        vec![
            ("steps".to_owned(), sa as f64),
            ("exact_predictions".to_owned(), (pa + pb) as f64),
            ("bounded_selections".to_owned(), (ba + bb) as f64),
            (
                "candidates_per_side".to_owned(),
                (self.core.side(Chamber::A).len() + self.core.side(Chamber::B).len()) as f64 / 2.0,
            ),
        ]
    }
}
