use super::exhaustive::all_pairs_min;
use super::select::select_best;
use super::*;
use dh_core::fixtures::{measurements, Lcg};
use dh_core::{CylinderGeometry, DhError, ForceController, ForceControllerConfig, Valve};

use crate::estimators::Heun;

/// The control context of `g` and `valve` at the paper's 4 ms sample time.
pub(super) fn context_for<'a>(
    g: &'a CylinderGeometry,
    valve: &'a dh_core::FourWayValve,
) -> ControlContext<'a> {
    ControlContext {
        geometry: g,
        valve,
        sample_time: 4e-3,
    }
}

/// Steps `a` and `b` through `samples` with a command buffer each, asserting that they
/// command and predict the same at every sample (`case` names the case in a failure);
/// returns the commands.
pub(super) fn assert_same_steps(
    a: &mut dyn ForceController,
    b: &mut dyn ForceController,
    samples: &[(Measurements, f64)],
    case: &str,
) -> Vec<ValveCommand> {
    let (mut c1, mut c2) = (ValveCommand::default(), ValveCommand::default());
    let mut commands = Vec::with_capacity(samples.len());
    for (k, (m, f)) in samples.iter().enumerate() {
        a.step(m, *f, &mut c1);
        b.step(m, *f, &mut c2);
        assert_eq!(c1, c2, "{case}sample {k}");
        assert_eq!(a.prediction(), b.prediction(), "{case}sample {k}");
        commands.push(c1);
    }
    commands
}

/// The exhaustive reference of eq 8 at the sample `(m, f)`, by brute force.
pub(super) struct Reference {
    /// The command of the least-cost pair, and its prediction.
    pub(super) command: ValveCommand,
    pub(super) prediction: Prediction,
    /// Eq 8's force terms: `f - pA A_A` per candidate of side A, `pB A_B` per one of B.
    pub(super) force_a: Vec<f64>,
    pub(super) force_b: Vec<f64>,
    /// The least-cost pair, as [`all_pairs_min`] indexes it.
    pub(super) pair: usize,
}

/// Every candidate predicted (Heun), every pair scanned for the least eq 8 cost with the
/// per-candidate cost terms `wa` and `wb` (`W_up b^T u`, with any switching term).
pub(super) fn reference_choice(
    sides: &mut Sides,
    m: &Measurements,
    f: f64,
    wa: &[f64],
    wb: &[f64],
) -> Reference {
    let (step_a, step_b) = sides.steps(m);
    sides.predict_all(&Heun {}, &step_a, &step_b);
    let refs = sides.references(m, f);
    let force_a: Vec<f64> = sides.pred_a.iter().map(|p| f - p * sides.area_a).collect();
    let force_b: Vec<f64> = sides.pred_b.iter().map(|p| p * sides.area_b).collect();
    let (_, pair) = all_pairs_min(&force_a, wa, &force_b, wb);
    let nb = sides.b.len();
    let mut command = ValveCommand::default();
    let prediction = sides.apply(pair / nb, pair % nb, refs, &mut command);
    Reference {
        command,
        prediction,
        force_a,
        force_b,
        pair,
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
fn build_rejects_bad_fields_naming_them() {
    let g = CylinderGeometry::paper();
    let valve = dh_valves::paper_equal_4x16();
    let ctx = context_for(&g, &valve);
    let field = |r: Result<Box<dyn ForceController>>| r.unwrap_err().field().map(String::from);
    let mut c = NCandSearchConfig::paper();
    c.n_cand = 0;
    assert_eq!(field(c.build(&ctx)).as_deref(), Some("n_cand"));
    let mut c = NCandSearchConfig::paper();
    c.settings.bulk_modulus_estimate = -1.0;
    assert_eq!(
        field(c.build(&ctx)).as_deref(),
        Some("bulk_modulus_estimate")
    );
    let mut c = NCandSearchConfig::paper();
    c.settings.pressure_weight = f64::NAN;
    assert_eq!(field(c.build(&ctx)).as_deref(), Some("pressure_weight"));
    let mut e = ExhaustiveSearchConfig::paper();
    e.settings.force_weight = -2.0;
    assert_eq!(field(e.build(&ctx)).as_deref(), Some("force_weight"));
    let bad_ts = ControlContext {
        sample_time: 0.0,
        ..ctx
    };
    assert_eq!(
        field(NCandSearchConfig::paper().build(&bad_ts)).as_deref(),
        Some("sample_time")
    );
}

#[test]
fn the_file_form_is_flat_and_refuses_unknown_keys() {
    let c: NCandSearchConfig = toml::from_str(
        "n_cand = 3
force_weight = 1.0
[estimator]
type = \"rk4\"\n",
    )
    .unwrap();
    assert_eq!(c.n_cand, 3);
    assert_eq!(c.settings.force_weight, 1.0);
    assert_eq!(c.settings.bulk_modulus_estimate, 1.5e9);
    let text = toml::to_string(&c).unwrap();
    assert!(
        text.starts_with("n_cand = 3\nbulk_modulus_estimate"),
        "{text}"
    );
    for bad in ["settings = 1", "n_candidates = 6", "estimator = 1"] {
        assert!(toml::from_str::<NCandSearchConfig>(bad).is_err(), "{bad}");
    }
    let e = toml::from_str::<ExhaustiveSearchConfig>("n_cand = 6").unwrap_err();
    assert!(e.to_string().contains("n_cand"), "{e}");
}

#[test]
fn exhaustive_refuses_too_many_combinations() {
    let g = CylinderGeometry::paper();
    // 9-bit binary DFCUs: 2^9 x 2^9 = 2^18 candidates per side.
    let big = dh_valves::Binary {
        bits: 9,
        unit: dh_valves::ValveSpec::paper(),
    };
    let valve = dh_core::PerPath::from_fn(|_| Box::new(big.clone()) as Box<dyn Valve>);
    let ctx = context_for(&g, &valve);
    // 2^18 x 2^18 = 2^36 four-way combinations, above MAX_EXHAUSTIVE_COMBINATIONS = 2^32.
    let err = ExhaustiveSearchConfig::paper().build(&ctx).unwrap_err();
    assert!(matches!(
        err,
        DhError::TooLarge { ref field, count, limit, .. }
            if field.is_empty() && count == 1 << 36 && limit == MAX_EXHAUSTIVE_COMBINATIONS
    ));
    // 8-bit DFCUs, 2^32 combinations: the limit itself is accepted.
    let eight = dh_valves::Binary {
        bits: 8,
        unit: dh_valves::ValveSpec::paper(),
    };
    let valve8 = dh_core::PerPath::from_fn(|_| Box::new(eight.clone()) as Box<dyn Valve>);
    assert!(ExhaustiveSearchConfig::paper()
        .build(&context_for(&g, &valve8))
        .is_ok());
    // The N_cand search handles it.
    let mut n = NCandSearchConfig::paper().build(&ctx).unwrap();
    let mut cmd = ValveCommand::default();
    n.step(&measurements(5e6, 5e6, 0.2, 0.0), 2e3, &mut cmd);
    assert!(n.prediction().force.is_finite());
}

#[test]
fn tracks_a_force_reference_in_the_right_direction() {
    let g = CylinderGeometry::paper();
    let valve = dh_valves::paper_equal_4x16();
    let ctx = context_for(&g, &valve);
    let mut c = NCandSearchConfig::paper().build(&ctx).unwrap();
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
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
pub(super) struct Unbounded;

#[typetag::serde(name = "test_unbounded_heun")]
impl EstimatorConfig for Unbounded {
    fn build(&self, _ctx: &ControlContext<'_>) -> Result<Box<dyn Estimator>> {
        Ok(Box::new(Unbounded))
    }
}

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
    let mut r = Lcg(0x5eed);
    let mut unit = move || r.unit();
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

#[test]
fn bounded_n_cand_search_equals_the_full_one() {
    let g = CylinderGeometry::paper();
    for valve in [dh_valves::paper_equal_4x16(), dh_valves::binary_4x4()] {
        let ctx = context_for(&g, &valve);
        for n in [1, 2, 6, 17] {
            let mut full = NCandSearchConfig::new(n);
            full.settings.estimator = Box::new(Unbounded);
            let mut fast = NCandSearchConfig::new(n).build(&ctx).unwrap();
            let mut full = full.build(&ctx).unwrap();
            assert_same_steps(&mut *fast, &mut *full, &samples(300), &format!("n = {n}, "));
        }
    }
}

#[test]
fn bounded_exhaustive_search_equals_the_scan_of_every_pair() {
    let g = CylinderGeometry::paper();
    for valve in [dh_valves::binary_4x4(), dh_valves::paper_equal_4x16()] {
        let ctx = context_for(&g, &valve);
        let mut exact = ExhaustiveSearchConfig::paper();
        exact.settings.estimator = Box::new(Unbounded);
        let mut fast = ExhaustiveSearchConfig::paper().build(&ctx).unwrap();
        let mut exact = exact.build(&ctx).unwrap();
        let mut sides = Sides::build(&ctx, 1.5e9).unwrap();
        let w: Vec<f64> = sides.a.sizes.iter().map(|s| 2.0 * s).collect();
        let wb: Vec<f64> = sides.b.sizes.iter().map(|s| 2.0 * s).collect();
        let (mut c1, mut c2) = (ValveCommand::default(), ValveCommand::default());
        let count = if valve.pa.openings().unwrap().len() == 16 {
            300
        } else {
            40
        };
        for (k, (m, f)) in samples(count).iter().enumerate() {
            fast.step(m, *f, &mut c1);
            exact.step(m, *f, &mut c2);
            let r = reference_choice(&mut sides, m, *f, &w, &wb);
            assert_eq!(c1, r.command, "sample {k}");
            assert_eq!(c2, r.command, "sample {k}");
            assert_eq!(fast.prediction(), r.prediction, "sample {k}");
            assert_eq!(exact.prediction(), r.prediction, "sample {k}");
        }
    }
}

/// Under valve faults (re-coded tables, duplicates of openings) the bounded searches still
/// choose bit for bit what predicting every candidate chooses, and never command a valve
/// that may not be commanded.
#[test]
fn fault_aware_searches_stay_exact() {
    use dh_core::faults::conditions_of;
    use dh_core::{FaultKind, Path, ValveFault};
    let g = CylinderGeometry::paper();
    let conditions = conditions_of(&[
        ValveFault::new(Path::PA, 3, FaultKind::StuckClosed, 0.0),
        ValveFault::new(Path::BT, 0, FaultKind::StuckOpen, 0.0),
        ValveFault {
            flow_factor: Some(0.3),
            ..ValveFault::new(Path::AT, 1, FaultKind::Degraded, 0.0)
        },
    ]);
    for valve in [dh_valves::paper_equal_4x16(), dh_valves::binary_4x4()] {
        let ctx = context_for(&g, &valve);
        let mut searches: Vec<(Box<dyn ForceController>, Box<dyn ForceController>)> = Vec::new();
        for n in [1, 6] {
            let mut full = NCandSearchConfig::new(n);
            full.settings.estimator = Box::new(Unbounded);
            searches.push((
                Box::new(NCandSearchConfig::new(n).build_search(&ctx).unwrap()),
                Box::new(full.build_search(&ctx).unwrap()),
            ));
        }
        let mut full = ExhaustiveSearchConfig::paper();
        full.settings.estimator = Box::new(Unbounded);
        searches.push((
            Box::new(ExhaustiveSearchConfig::paper().build_search(&ctx).unwrap()),
            Box::new(full.build_search(&ctx).unwrap()),
        ));
        for (fast, full) in &mut searches {
            assert!(fast.set_valve_conditions(&conditions));
            assert!(full.set_valve_conditions(&conditions));
            for c in assert_same_steps(&mut **fast, &mut **full, &samples(60), "") {
                assert_eq!(
                    c.pa & 0b1000,
                    0,
                    "the stuck-closed valve is never commanded"
                );
                assert_eq!(c.bt & 1, 0, "nor the stuck-open one");
            }
        }
    }
}

/// A selection grouped before the tables changed (a fault set through the core, no
/// regrouping) does not use its stale boxes: it keeps what an ungrouped selection keeps.
#[test]
fn stale_groups_are_not_used() {
    use dh_core::faults::conditions_of;
    use dh_core::{Chamber, FaultKind, Path, ValveFault};
    let g = CylinderGeometry::paper();
    let valve = dh_valves::paper_equal_4x16();
    let ctx = context_for(&g, &valve);
    let mut core = NCandSearchConfig::paper().settings.build(&ctx).unwrap();
    let mut stale = SideSelection::for_side(6, core.side(Chamber::A));
    let revision = core.side(Chamber::A).revision();
    // Half of PA's valves stuck open: the re-coded openings flow far more than before.
    let faults: Vec<ValveFault> = (0..8)
        .map(|v| ValveFault::new(Path::PA, v, FaultKind::StuckOpen, 0.0))
        .collect();
    core.set_conditions(&conditions_of(&faults));
    assert_ne!(core.side(Chamber::A).revision(), revision);
    let mut fresh = SideSelection::new(6, core.side(Chamber::A).len());
    let mut regrouped = SideSelection::for_side(6, core.side(Chamber::A));
    for (k, (m, f)) in samples(200).iter().enumerate() {
        let refs = core.references(m, *f);
        let (step_a, _) = core.steps(m);
        let mut kept = Vec::new();
        for s in [&mut stale, &mut fresh, &mut regrouped] {
            core.select(Chamber::A, s, &step_a, refs.0);
            let p: Vec<f64> = s
                .kept()
                .iter()
                .map(|&j| core.prediction_of(Chamber::A, j))
                .collect();
            kept.push((s.kept().to_vec(), p));
        }
        assert_eq!(kept[0], kept[1], "sample {k}");
        assert_eq!(kept[2], kept[1], "sample {k}");
    }
}

/// A search of one's own on the public blocks ([`ExactPairSearch`] on a [`SearchCore`],
/// then [`SearchCore::apply`]) commands and predicts what the built-in exhaustive search
/// does, and leaves the core's predictions of the pair it returns exact (what
/// [`SearchCore::predict_all`] and [`SearchCore::predict_subset`] give).
#[test]
fn exact_pair_search_on_a_core_is_the_exhaustive_search() {
    let g = CylinderGeometry::paper();
    for valve in [dh_valves::binary_4x4(), dh_valves::paper_equal_4x16()] {
        let ctx = context_for(&g, &valve);
        let mut builtin = ExhaustiveSearchConfig::paper().build(&ctx).unwrap();
        let mut core = SearchSettings::paper().build(&ctx).unwrap();
        let mut pairs = ExactPairSearch::new(&core).unwrap();
        let (mut c1, mut c2) = (ValveCommand::default(), ValveCommand::default());
        for (k, (m, f)) in samples(300).iter().enumerate() {
            builtin.step(m, *f, &mut c1);
            let (a, b) = pairs.best_pair(&mut core, m, *f);
            let (step_a, step_b) = core.steps(m);
            let mut full = core.clone();
            full.predict_all(&step_a, &step_b);
            let mut subset = core.clone();
            assert!(subset.predict_subset(Chamber::A, &step_a, &[a]));
            assert!(subset.predict_subset(Chamber::B, &step_b, &[b]));
            for (chamber, j) in [(Chamber::A, a), (Chamber::B, b)] {
                let exact = full.prediction_of(chamber, j).to_bits();
                assert_eq!(
                    core.prediction_of(chamber, j).to_bits(),
                    exact,
                    "sample {k}"
                );
                assert_eq!(
                    subset.prediction_of(chamber, j).to_bits(),
                    exact,
                    "sample {k}"
                );
            }
            core.apply(a, b, core.references(m, *f), &mut c2);
            assert_eq!(c1, c2, "sample {k}");
            assert_eq!(builtin.prediction(), core.prediction(), "sample {k}");
        }
        assert_eq!(pairs.full_scans(), 0);
    }
}

/// States that move little from one sample to the next, as in a tracking run: the last
/// pair's cost then leaves few candidates able to reach it, and the exact pair search
/// bounds only those (its first step on a subset); the choice is still the scan of every
/// pair's, bit for bit, with the pair's predictions exact.
#[test]
fn pair_search_bounding_a_subset_is_the_scan_of_every_pair() {
    let g = CylinderGeometry::paper();
    for valve in [dh_valves::binary_4x4(), dh_valves::paper_equal_4x16()] {
        let ctx = context_for(&g, &valve);
        let mut core = SearchSettings::paper().build(&ctx).unwrap();
        let mut pairs = ExactPairSearch::new(&core).unwrap();
        let mut sides = Sides::build(&ctx, 1.5e9).unwrap();
        let w: Vec<f64> = sides.a.sizes.iter().map(|s| 2.0 * s).collect();
        let wb: Vec<f64> = sides.b.sizes.iter().map(|s| 2.0 * s).collect();
        let steps = 200;
        for k in 0..steps {
            let t = k as f64;
            let m = measurements(
                4.29e6 + 0.2e6 * (t / 60.0).sin(),
                5.71e6 + 0.2e6 * (t / 70.0).cos(),
                0.25 + 0.1 * (t / 41.0).sin(),
                0.1 * (t / 29.0).cos(),
            );
            let f = 300.0 * (t / 50.0).sin();
            let (a, b) = pairs.best_pair(&mut core, &m, f);
            let r = reference_choice(&mut sides, &m, f, &w, &wb);
            let nb = sides.b.len();
            assert_eq!((a, b), (r.pair / nb, r.pair % nb), "sample {k}");
            let exact = [r.force_a[a], r.force_b[b]].map(f64::to_bits);
            let got = [
                f - core.prediction_of(Chamber::A, a) * sides.area_a,
                core.prediction_of(Chamber::B, b) * sides.area_b,
            ];
            assert_eq!(got.map(f64::to_bits), exact, "sample {k}");
        }
        assert_eq!(pairs.full_scans(), 0);
        let subset = pairs.subset_bounded();
        assert!(
            subset >= steps / 10,
            "{subset} of {steps} steps bounded a subset"
        );
    }
}
