//! Model-based force controllers: the paper's N_cand search ([`NCandSearchConfig`] builds
//! [`NCandSearch`], eq 7 and 8) and the exhaustive search ([`ExhaustiveSearchConfig`] builds
//! [`ExhaustiveSearch`]).
//!
//! ## The algorithm
//!
//! Each sample, both searches
//!
//! 1. compute the pressure references with equal pressure drops over the two metering DFCUs
//!    ([`dh_core::pressure_references`], eq 6);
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
//! Every table and buffer is built in `build`; `step` does not allocate and makes a few
//! virtual calls per side (the estimator), none per candidate.
//!
//! ## Where the code is
//!
//! | file | what |
//! |---|---|
//! | `force/mod.rs` | the settings both searches share, the per-side tables, eq 8's pair cost |
//! | `force/ncand.rs` | the N_cand search (eq 7, then eq 8 over the kept pairs) |
//! | `force/exhaustive.rs` | the exhaustive search (eq 8 over every pair): [`ExactPairSearch`], public for custom searches, on a [`SearchCore`] |
//! | `force/select.rs` | eq 7's selection, with its exact fast path |
//! | `force/prune.rs`, `force/bounds.rs` | the exhaustive search's exact pruning |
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
//!   Every pair costs at least its two weighted sizes, so where `U` (the last pair's cost
//!   now) leaves few candidates able to reach it, only those are bounded
//!   ([`Estimator::predict_bounds_subset`]).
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

use dh_core::error::{check_non_negative, check_positive};
use dh_core::{
    build_tables, pressure_references, Chamber, ChamberModel, ChamberStep, ControlContext,
    DfcuRealisation, DhError, Estimator, EstimatorConfig, Measurements, Path, PerPath, Prediction,
    Result, SideCandidates, ValveCommand, ValveConditions, Within,
};

use crate::estimators::HeunConfig;

mod bounds;
mod exhaustive;
mod ncand;
mod prune;
mod realised;
mod select;
#[cfg(test)]
mod switching_tests;
#[cfg(test)]
mod tests;

pub use exhaustive::{
    ExactPairSearch, ExhaustiveSearch, ExhaustiveSearchConfig, MAX_EXHAUSTIVE_COMBINATIONS,
};
pub use ncand::{NCandSearch, NCandSearchConfig};
use select::SideProblem;
pub use select::SideSelection;

/// The largest `bulk_modulus_estimate` (Pa) a search accepts: 1e12, far above any liquid's
/// (the paper's oil 1.2 to 1.5e9, water 2.2e9, steel itself 2e11), so that a study of a
/// wrong estimate is never refused; above it the one-step predictions would overflow.
pub const MAX_BULK_MODULUS_ESTIMATE: f64 = 1e12;

/// The settings both searches share: the controller's model of the oil, the weights of
/// eq 7 and 8 and the one-step estimator. In a built-in search's scenario table they are
/// keys of the controller table itself (`controller.bulk_modulus_estimate`, ...); a custom
/// search may embed the struct as a sub-table (it is serde with defaults and
/// `deny_unknown_fields`).
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SearchSettings {
    /// The controller's bulk modulus estimate `B_hat` (Pa, > 0). Paper: 1.5e9.
    pub bulk_modulus_estimate: f64,
    /// Weight `W_up` of the opening size in eq 7 (Pa per unit of `b^T u`, >= 0). Paper: 1e4
    /// (0.01 MPa).
    pub pressure_weight: f64,
    /// Weight `W_uF` of the opening size in eq 8 (N per unit of `b^T u`, >= 0). Paper: 2.
    pub force_weight: f64,
    /// Weight `W_s` of a valve switching (N per valve whose state differs from the previous
    /// command, >= 0), added to eq 8's `J` through its per-side costs. Not in the paper;
    /// default 0, the paper's controller bit for bit.
    pub switch_weight: f64,
    /// The one-step pressure estimator. Default (and paper): [`HeunConfig`].
    pub estimator: Box<dyn EstimatorConfig>,
}

impl SearchSettings {
    /// The paper's settings: B_hat = 1500 MPa, W_up = 0.01 MPa, W_uF = 2 N, Heun.
    pub fn paper() -> Self {
        Self {
            bulk_modulus_estimate: 1.5e9,
            pressure_weight: 1e4,
            force_weight: 2.0,
            switch_weight: 0.0,
            estimator: Box::new(HeunConfig {}),
        }
    }

    /// Validates the settings (`bulk_modulus_estimate` positive and at most
    /// [`MAX_BULK_MODULUS_ESTIMATE`], the weights non-negative) and builds the estimator and
    /// the per-side tables: the
    /// machinery of a search, for the built-in searches and for custom ones.
    pub fn build(&self, ctx: &ControlContext<'_>) -> Result<SearchCore> {
        check_positive("bulk_modulus_estimate", self.bulk_modulus_estimate)?;
        if self.bulk_modulus_estimate > MAX_BULK_MODULUS_ESTIMATE {
            return Err(DhError::InvalidConfig {
                field: "bulk_modulus_estimate".to_owned(),
                reason: format!(
                    "{} Pa is above {MAX_BULK_MODULUS_ESTIMATE:e} Pa, far beyond any liquid's \
                     (oil about 1.5e9, steel itself 2e11); the predictions would overflow",
                    dh_core::error::Number(self.bulk_modulus_estimate)
                ),
            });
        }
        check_non_negative("pressure_weight", self.pressure_weight)?;
        check_non_negative("force_weight", self.force_weight)?;
        check_non_negative("switch_weight", self.switch_weight)?;
        let estimator = self.estimator.build(ctx).within("estimator")?;
        let sides = Sides::build(ctx, self.bulk_modulus_estimate)?;
        let w = self.force_weight;
        let sized_a: Vec<f64> = sides.a.sizes.iter().map(|s| w * s).collect();
        let sized_b: Vec<f64> = sides.b.sizes.iter().map(|s| w * s).collect();
        let mut core = SearchCore {
            estimator,
            pressure_weight: self.pressure_weight,
            force_weight: w,
            weighted_a: sized_a.clone(),
            weighted_b: sized_b.clone(),
            switching: Switching {
                weight: self.switch_weight,
                sized_a,
                sized_b,
                previous: ValveCommand::default(),
            },
            sides,
            prediction: Prediction::default(),
        };
        // The valves start closed: the first step's switchings count from there.
        core.note_command(&ValveCommand::default());
        Ok(core)
    }
}

impl Default for SearchSettings {
    fn default() -> Self {
        Self::paper()
    }
}

/// The flat file form of a search: `n_cand` (for the N_cand search only) beside the shared
/// settings, so that scenario keys stay `controller.n_cand`, `controller.force_weight`, ...
/// (`#[serde(flatten)]` would lose `deny_unknown_fields`).
macro_rules! flat_search_file {
    ($(#[$meta:meta])* $name:ident { $($(#[$fmeta:meta])* $field:ident: $ty:ty = $default:expr),* }) => {
        $(#[$meta])*
        #[derive(serde::Serialize, serde::Deserialize)]
        #[serde(deny_unknown_fields, default)]
        pub(crate) struct $name {
            $($(#[$fmeta])* $field: $ty,)*
            bulk_modulus_estimate: f64,
            pressure_weight: f64,
            force_weight: f64,
            switch_weight: f64,
            estimator: Box<dyn dh_core::EstimatorConfig>,
        }

        impl Default for $name {
            fn default() -> Self {
                let s = $crate::force::SearchSettings::paper();
                Self {
                    $($field: $default,)*
                    bulk_modulus_estimate: s.bulk_modulus_estimate,
                    pressure_weight: s.pressure_weight,
                    force_weight: s.force_weight,
                    switch_weight: s.switch_weight,
                    estimator: s.estimator,
                }
            }
        }

        impl $name {
            fn settings(self) -> $crate::force::SearchSettings {
                $crate::force::SearchSettings {
                    bulk_modulus_estimate: self.bulk_modulus_estimate,
                    pressure_weight: self.pressure_weight,
                    force_weight: self.force_weight,
                    switch_weight: self.switch_weight,
                    estimator: self.estimator,
                }
            }

            fn with_settings(s: $crate::force::SearchSettings, $($field: $ty),*) -> Self {
                Self {
                    $($field,)*
                    bulk_modulus_estimate: s.bulk_modulus_estimate,
                    pressure_weight: s.pressure_weight,
                    force_weight: s.force_weight,
                    switch_weight: s.switch_weight,
                    estimator: s.estimator,
                }
            }
        }
    };
}
pub(crate) use flat_search_file;

/// The plug-in impl of a search's description, registered under `$tag`: `build` is the
/// description's own `build_search`, boxed.
macro_rules! search_controller_config {
    ($config:ty, $tag:literal) => {
        #[typetag::serde(name = $tag)]
        impl dh_core::ForceControllerConfig for $config {
            fn build(
                &self,
                ctx: &dh_core::ControlContext<'_>,
            ) -> dh_core::Result<Box<dyn dh_core::ForceController>> {
                Ok(Box::new(self.build_search(ctx)?))
            }
        }
    };
}
pub(crate) use search_controller_config;

/// The machinery both searches share, and the building blocks of a custom search: the
/// estimator, the weights, the per-side candidate tables ([`SideCandidates`]) with their
/// prediction buffers, and the last prediction. Built once by [`SearchSettings::build`];
/// nothing here allocates after that.
///
/// A search step built on it (this is [`NCandSearch`]'s whole step):
///
/// ```
/// use dh_controllers::force::{pair_cost, SearchSettings, SideSelection};
/// use dh_core::{Chamber, ControlContext, CylinderGeometry, Measurements, ValveCommand};
///
/// let (geometry, valve) = (CylinderGeometry::paper(), dh_valves::paper_equal_4x16());
/// let ctx = ControlContext { geometry: &geometry, valve: &valve, sample_time: 4e-3 };
/// let mut core = SearchSettings::paper().build(&ctx).unwrap();
/// let (mut keep_a, mut keep_b) = (
///     SideSelection::new(6, core.side(Chamber::A).len()),
///     SideSelection::new(6, core.side(Chamber::B).len()),
/// );
/// let m = Measurements {
///     position: 0.2, pressure_a: 4e6, pressure_b: 5e6, supply_pressure: 10e6,
///     ..Default::default()
/// };
/// let f_ref = 2000.0;
/// let refs = core.references(&m, f_ref); // eq 6
/// let (step_a, step_b) = core.steps(&m);
/// core.select(Chamber::A, &mut keep_a, &step_a, refs.0); // eq 7, exact fast path
/// core.select(Chamber::B, &mut keep_b, &step_b, refs.1);
/// let (mut best, mut pair) = (f64::INFINITY, (0, 0));
/// for &a in keep_a.kept() {
///     let d = f_ref - core.force_a(a);
///     for &b in keep_b.kept() {
///         let j = pair_cost(d, core.force_b(b), core.weighted_size(Chamber::A, a),
///                           core.weighted_size(Chamber::B, b)); // eq 8
///         if j < best || (j == best && (a, b) < pair) {
///             (best, pair) = (j, (a, b));
///         }
///     }
/// }
/// let mut command = ValveCommand::default();
/// core.apply(pair.0, pair.1, refs, &mut command);
/// assert!(command.pa > 0 && core.prediction().force.is_finite());
/// ```
#[derive(Debug, Clone)]
pub struct SearchCore {
    estimator: Box<dyn Estimator>,
    /// `W_up` of eq 7.
    pressure_weight: f64,
    /// `W_uF` of eq 8.
    force_weight: f64,
    /// Eq 8's per-side costs per candidate: the weighted sizes `W_uF b^T u`, plus `W_s`
    /// times the candidate's switchings from the previous command when `W_s > 0`.
    weighted_a: Vec<f64>,
    weighted_b: Vec<f64>,
    /// The switching penalty's state.
    switching: Switching,
    sides: Sides,
    /// The prediction behind the last command.
    prediction: Prediction,
}

/// The switching penalty (`switch_weight`, not in the paper): its weight, the previous
/// command and the static part of the per-side costs.
#[derive(Debug, Clone)]
struct Switching {
    /// `W_s` (N per switching valve).
    weight: f64,
    /// `W_uF b^T u` per candidate.
    sized_a: Vec<f64>,
    sized_b: Vec<f64>,
    /// The command the switchings count from.
    previous: ValveCommand,
}

impl SearchCore {
    /// The estimator the searches predict with.
    pub fn estimator(&self) -> &dyn Estimator {
        self.estimator.as_ref()
    }

    /// The candidate tables of `chamber`'s side (candidate `j` pairs inlet opening
    /// `j / n_outlet` with outlet opening `j % n_outlet`).
    pub fn side(&self, chamber: Chamber) -> &SideCandidates {
        match chamber {
            Chamber::A => &self.sides.a,
            Chamber::B => &self.sides.b,
        }
    }

    /// The one-step prediction inputs of both chambers for the measurements `m` (with the
    /// controller's `B_hat` and sample time).
    #[inline]
    pub fn steps(&self, m: &Measurements) -> (ChamberStep, ChamberStep) {
        self.sides.steps(m)
    }

    /// The pressure references (Pa) of A and B for `force_reference` (eq 6).
    #[inline]
    pub fn references(&self, m: &Measurements, force_reference: f64) -> (f64, f64) {
        self.sides.references(m, force_reference)
    }

    /// Eq 7 on `chamber`'s side: keeps in `selection` the candidates of least
    /// `|p_ref - p_hat| + W_up b^T u`, sorted by (cost, index), predicting exactly only
    /// the candidates the estimator's bounds cannot rule out. Afterwards
    /// [`prediction_of`](Self::prediction_of) is exact for every kept candidate (other
    /// entries may be stale). Bit for bit the selection of predicting every candidate.
    #[inline]
    pub fn select(
        &mut self,
        chamber: Chamber,
        selection: &mut SideSelection,
        step: &ChamberStep,
        p_ref: f64,
    ) {
        let (side, pred) = match chamber {
            Chamber::A => (&self.sides.a, &mut self.sides.pred_a),
            Chamber::B => (&self.sides.b, &mut self.sides.pred_b),
        };
        let problem = SideProblem {
            estimator: self.estimator.as_ref(),
            step,
            side,
            p_ref,
            weight: self.pressure_weight,
        };
        selection.select(&problem, pred);
    }

    /// Predicts every candidate of both sides exactly (no bounds).
    pub fn predict_all(&mut self, step_a: &ChamberStep, step_b: &ChamberStep) {
        self.sides
            .predict_all(self.estimator.as_ref(), step_a, step_b);
    }

    /// Predicts the candidates `indices` (ascending, each below the side's
    /// [`len`](SideCandidates::len)) of `chamber`'s side exactly into the core's predictions
    /// ([`prediction_of`](Self::prediction_of)), bitwise as
    /// [`predict_all`](Self::predict_all) would. Returns `false` if the estimator cannot
    /// predict a subset ([`Estimator::predict_subset`]); then call `predict_all`. No
    /// allocation.
    pub fn predict_subset(
        &mut self,
        chamber: Chamber,
        step: &ChamberStep,
        indices: &[usize],
    ) -> bool {
        let (side, pred) = match chamber {
            Chamber::A => (&self.sides.a, &mut self.sides.pred_a),
            Chamber::B => (&self.sides.b, &mut self.sides.pred_b),
        };
        self.estimator.predict_subset(step, side, indices, pred)
    }

    /// The last prediction `p_hat(k+1)` (Pa) of candidate `j` of `chamber`'s side.
    #[inline]
    pub fn prediction_of(&self, chamber: Chamber, j: usize) -> f64 {
        match chamber {
            Chamber::A => self.sides.pred_a[j],
            Chamber::B => self.sides.pred_b[j],
        }
    }

    /// `p_hatA A_A` (N) of A-side candidate `j`: eq 8's `d = F_ref - force_a(j)`.
    #[inline]
    pub fn force_a(&self, j: usize) -> f64 {
        self.sides.pred_a[j] * self.sides.area_a
    }

    /// `p_hatB A_B` (N) of B-side candidate `j`: eq 8's `f_b`.
    #[inline]
    pub fn force_b(&self, j: usize) -> f64 {
        self.sides.pred_b[j] * self.sides.area_b
    }

    /// Eq 8's per-side cost (N) of candidate `j` of `chamber`'s side: the size term
    /// `W_uF b^T u`, plus `W_s` times the number of the side's valves whose state differs
    /// from the previous command when the search has a switch weight.
    #[inline]
    pub fn weighted_size(&self, chamber: Chamber, j: usize) -> f64 {
        match chamber {
            Chamber::A => self.weighted_a[j],
            Chamber::B => self.weighted_b[j],
        }
    }

    /// Writes the four codes of the pair (A candidate `ia`, B candidate `ib`) into
    /// `command` and records its prediction (with the references `refs` of eq 6).
    ///
    /// The prediction recorded is the core's own ([`prediction_of`](Self::prediction_of)
    /// of `ia` and `ib`), which [`select`](Self::select) (for the kept candidates),
    /// [`predict_all`](Self::predict_all), [`predict_subset`](Self::predict_subset) and
    /// [`ExactPairSearch::best_pair`] (for its pair) make exact. A search that predicts into
    /// buffers of its own (with [`estimator`](Self::estimator) directly) must first predict
    /// the pair into the core, e.g. `core.predict_subset(Chamber::A, &step_a, &[ia])`, or the
    /// trace's predicted pressures and force are stale (zeros when never predicted).
    #[inline]
    pub fn apply(&mut self, ia: usize, ib: usize, refs: (f64, f64), command: &mut ValveCommand) {
        self.prediction = self.sides.apply(ia, ib, refs, command);
        self.note_command(command);
    }

    /// Makes `command` the one the next step's switchings count from, and with a switch
    /// weight recomputes every candidate's switching term in eq 8's per-side costs
    /// ([`weighted_size`](Self::weighted_size)): the valves whose state the candidate's
    /// command would change from `command`, counted on the valves that would realise it
    /// once valve conditions or wear levelling are asked for
    /// ([`DfcuRealisation::switches`](dh_core::faults::DfcuRealisation::switches)).
    /// [`apply`](Self::apply) calls it; a search that writes its command another way calls
    /// it itself. Without a switch weight it only records the command. No allocation.
    pub fn note_command(&mut self, command: &ValveCommand) {
        let sw = &mut self.switching;
        sw.previous = *command;
        if sw.weight <= 0.0 {
            return;
        }
        let w = sw.weight;
        let realise = self.sides.realise.as_deref();
        for (side, prev, sized, weighted, realised) in [
            (
                &self.sides.a,
                (command.pa, command.at),
                &sw.sized_a,
                &mut self.weighted_a,
                realise.map(|r| (&r.pa, &r.at)),
            ),
            (
                &self.sides.b,
                (command.pb, command.bt),
                &sw.sized_b,
                &mut self.weighted_b,
                realise.map(|r| (&r.pb, &r.bt)),
            ),
        ] {
            let n_out = side.outlet.len();
            for (j, (c, &s)) in weighted.iter_mut().zip(sized).enumerate() {
                // The valves the candidate's command would switch: once valve conditions
                // or wear levelling are asked for, the command names the valves that
                // realise it (re-selected around faults, circulated), not its nominal
                // codes.
                let n = match realised {
                    None => {
                        let (inlet, outlet) = side.codes(j);
                        (inlet ^ prev.0).count_ones() + (outlet ^ prev.1).count_ones()
                    }
                    Some((inlet, outlet)) => {
                        inlet.switches(j / n_out, prev.0) + outlet.switches(j % n_out, prev.1)
                    }
                };
                *c = s + w * f64::from(n);
            }
        }
    }

    /// The command the next step's switchings count from (the last one applied; all
    /// closed before the first).
    pub fn previous_command(&self) -> ValveCommand {
        self.switching.previous
    }

    /// `W_s`, the switch weight (N per switching valve; 0: the paper's controller).
    pub fn switch_weight(&self) -> f64 {
        self.switching.weight
    }

    /// The prediction behind the last [`apply`](Self::apply).
    pub fn prediction(&self) -> Prediction {
        self.prediction
    }

    /// Takes the condition of every valve into account from now on
    /// ([`dh_core::faults`]): every candidate's coefficients and size become those of the
    /// valves that realise it (stuck and slow valves never commanded, stuck-open valves in
    /// every prediction, degraded ones with their factor), and [`apply`](Self::apply)
    /// commands those valves. The first call (or
    /// [`set_wear_levelling`](Self::set_wear_levelling)) allocates the realisation's
    /// tables; later calls do not allocate. With every valve healthy the search chooses bit
    /// for bit as before.
    pub fn set_conditions(&mut self, conditions: &ValveConditions) {
        let sides = &mut self.sides;
        sides.realisation();
        let Some(r) = sides.realise.as_deref_mut() else {
            return;
        };
        r.pa.set_conditions(&mut sides.a.inlet, &conditions.pa);
        r.at.set_conditions(&mut sides.a.outlet, &conditions.at);
        r.pb.set_conditions(&mut sides.b.inlet, &conditions.pb);
        r.bt.set_conditions(&mut sides.b.outlet, &conditions.bt);
        sides.a.refresh();
        sides.b.refresh();
        let w = self.force_weight;
        let sw = &mut self.switching;
        for (c, s) in sw.sized_a.iter_mut().zip(&sides.a.sizes) {
            *c = w * s;
        }
        for (c, s) in sw.sized_b.iter_mut().zip(&sides.b.sizes) {
            *c = w * s;
        }
        self.weighted_a.copy_from_slice(&sw.sized_a);
        self.weighted_b.copy_from_slice(&sw.sized_b);
        // The switching terms on top of the new sizes.
        let previous = sw.previous;
        self.note_command(&previous);
    }

    /// Turns the circulating assignment of identical valves (wear levelling,
    /// [`DfcuRealisation`]) on or off: the same flows, the same number of switches, spread
    /// over the valves.
    pub fn set_wear_levelling(&mut self, on: bool) {
        let r = self.sides.realisation();
        for p in Path::ALL {
            r.get_mut(p).set_rotation(on);
        }
        // The switching terms as the circulated command would switch.
        let previous = self.switching.previous;
        self.note_command(&previous);
    }
}

/// The candidate tables of the two sides, the chamber models and the prediction buffers.
#[derive(Debug, Clone)]
struct Sides {
    a: SideCandidates,
    b: SideCandidates,
    model_a: ChamberModel,
    model_b: ChamberModel,
    area_a: f64,
    area_b: f64,
    sample_time: f64,
    /// The controller's `B_hat` (Pa).
    bulk_modulus: f64,
    /// Predicted pressures of every A-side / B-side candidate.
    pred_a: Vec<f64>,
    pred_b: Vec<f64>,
    /// How each path's openings are realised, once valve conditions or wear levelling are
    /// asked for; `None`: by their codes (the paper's assignment).
    realise: Option<Box<PerPath<DfcuRealisation>>>,
}

impl Sides {
    fn build(ctx: &ControlContext<'_>, bulk_modulus: f64) -> Result<Self> {
        check_positive("sample_time", ctx.sample_time)?;
        ctx.geometry.validate().within("cylinder")?;
        let t = build_tables(ctx.valve).within("valve")?;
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
            bulk_modulus,
            realise: None,
        })
    }

    /// The realisation of every path's openings, built on first use (allocates then).
    fn realisation(&mut self) -> &mut PerPath<DfcuRealisation> {
        let (a, b) = (&self.a, &self.b);
        self.realise.get_or_insert_with(|| {
            Box::new(PerPath {
                pa: DfcuRealisation::new(&a.inlet),
                at: DfcuRealisation::new(&a.outlet),
                pb: DfcuRealisation::new(&b.inlet),
                bt: DfcuRealisation::new(&b.outlet),
            })
        })
    }

    /// The one-step prediction inputs of both chambers for the measurements `m`.
    fn steps(&self, m: &Measurements) -> (ChamberStep, ChamberStep) {
        let (ts, b) = (self.sample_time, self.bulk_modulus);
        (
            ChamberStep::from_measurements(self.model_a, Chamber::A, m, ts, b),
            ChamberStep::from_measurements(self.model_b, Chamber::B, m, ts, b),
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

    /// Predicts every candidate of both sides into `pred_a` / `pred_b`.
    fn predict_all(
        &mut self,
        estimator: &dyn Estimator,
        step_a: &ChamberStep,
        step_b: &ChamberStep,
    ) {
        estimator.predict(step_a, &self.a, &mut self.pred_a);
        estimator.predict(step_b, &self.b, &mut self.pred_b);
    }

    /// Writes the codes of the pair (`ia`, `ib`) (as realised by the valves, once valve
    /// conditions or wear levelling are asked for) and returns its prediction.
    fn apply(
        &mut self,
        ia: usize,
        ib: usize,
        refs: (f64, f64),
        command: &mut ValveCommand,
    ) -> Prediction {
        *command = match self.realise.as_deref_mut() {
            None => {
                let (pa, at) = self.a.codes(ia);
                let (pb, bt) = self.b.codes(ib);
                ValveCommand { pa, at, pb, bt }
            }
            Some(r) => {
                let (no_a, no_b) = (self.a.outlet.len(), self.b.outlet.len());
                ValveCommand {
                    pa: r.pa.realise(ia / no_a),
                    at: r.at.realise(ia % no_a),
                    pb: r.pb.realise(ib / no_b),
                    bt: r.bt.realise(ib % no_b),
                }
            }
        };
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
/// one expression, so they agree to the bit; a custom search that uses it agrees with them.
#[inline(always)]
pub fn pair_cost(d: f64, f_b: f64, c_a: f64, c_b: f64) -> f64 {
    (d + f_b).abs() + (c_a + c_b)
}
