//! Force controllers against oracles, the validity of their commands, and the registry and
//! round trips of every controller-side plug-in.

use dh::controllers::{
    BackwardDifferenceConfig, EstimatorConfig, EulerConfig, ExhaustiveSearchConfig,
    ForceController, ForceControllerConfig, HeunConfig, LeastSquares6Config, NCandSearchConfig,
    OuterLoopConfig, PositionPidConfig, Rk4Config, VelocityFilterConfig, VelocityLoopConfig,
};
use dh::core::fixtures::measurements;
use dh::core::{
    build_tables, ControlContext, CylinderGeometry, DfcuTable, FourWayValve, Measurements, PerPath,
    ValveCommand,
};
use dh::valves::{binary_4x4, paper_equal_4x16};
use proptest::prelude::*;

const SAMPLE_TIME: f64 = 4e-3;

fn prepared(c: &dyn ForceControllerConfig, valve: &FourWayValve) -> Box<dyn ForceController> {
    let geometry = CylinderGeometry::paper();
    c.build(&ControlContext {
        geometry: &geometry,
        valve,
        sample_time: SAMPLE_TIME,
    })
    .unwrap()
}

fn estimator(k: usize) -> Box<dyn EstimatorConfig> {
    match k % 3 {
        0 => Box::new(HeunConfig {}),
        1 => Box::new(EulerConfig {}),
        _ => Box::new(Rk4Config {}),
    }
}

/// A random sample: chamber pressures 0 ... 10 MPa, position in the stroke, velocity
/// +-0.3 m/s, force reference +-10 kN.
fn sample() -> impl Strategy<Value = (Measurements, f64)> {
    (
        0.0..10e6f64,
        0.0..10e6f64,
        0.0..0.5f64,
        -0.3..0.3f64,
        -10e3..10e3f64,
    )
        .prop_map(|(pa, pb, x, v, f)| (measurements(pa, pb, x, v), f))
}

/// Every code of `command` is a tabulated opening of its DFCU.
fn assert_valid(command: &ValveCommand, tables: &PerPath<DfcuTable>) {
    for path in dh::core::Path::ALL {
        let code = *command.get(path);
        assert!(
            tables.get(path).index_of(code).is_some(),
            "{path:?}: code {code:#b} is not an opening"
        );
    }
}

/// The plain reference: eq 4 (Heun) from scratch, with the DFCU flow law, at the
/// measurements `m` with the bulk modulus estimate `b_hat` and the sample time `ts`.
#[derive(Clone, Copy)]
struct HeunFromScratch<'a> {
    g: &'a CylinderGeometry,
    m: &'a Measurements,
    b_hat: f64,
    ts: f64,
}

impl HeunFromScratch<'_> {
    /// The prediction of `chamber`, now at pressure `p`, for one (inlet, outlet) opening
    /// pair.
    fn predict(
        &self,
        chamber: dh::core::Chamber,
        inlet: (&DfcuTable, usize),
        outlet: (&DfcuTable, usize),
        p: f64,
    ) -> f64 {
        let Self { g, m, b_hat, ts } = *self;
        let f = |p: f64, x: f64| {
            let q = inlet.0.flow(inlet.1, m.supply_pressure, p)
                - outlet.0.flow(outlet.1, p, m.tank_pressure);
            match chamber {
                dh::core::Chamber::A => {
                    b_hat / (g.area_a() * x + g.dead_volume_a) * (q - g.area_a() * m.velocity)
                }
                dh::core::Chamber::B => {
                    b_hat / (g.area_b() * (g.stroke - x) + g.dead_volume_b)
                        * (q + g.area_b() * m.velocity)
                }
            }
        };
        let x = m.position;
        let f0 = f(p, x);
        let p_tilde = p + ts * f0;
        p + ts / 2.0 * (f0 + f(p_tilde, x + ts * m.velocity))
    }
}

/// Brute force over every four codes of eq 8 with the paper's weights (W_uF = 2 N,
/// B_hat = 1500 MPa), each J computed from scratch: the least J, its command, and the J of
/// every command (indexed like the searches' (A candidate, B candidate) pairs).
struct BruteForce {
    best: f64,
    command: ValveCommand,
    costs: Vec<f64>,
    tables: PerPath<DfcuTable>,
}

impl BruteForce {
    fn run(valve: &FourWayValve, m: &Measurements, f_ref: f64) -> Self {
        use dh::core::Chamber::{A, B};
        let g = CylinderGeometry::paper();
        let t = build_tables(valve).unwrap();
        let w_f = 2.0;
        let heun = HeunFromScratch {
            g: &g,
            m,
            b_hat: 1.5e9,
            ts: SAMPLE_TIME,
        };
        let mut costs = Vec::new();
        let (mut best, mut command) = (f64::INFINITY, ValveCommand::default());
        // Nested in the order pa, at, pb, bt: the visiting order is lexicographic in
        // (A candidate, B candidate), so strict `<` keeps the lowest index on ties.
        for pa in 0..t.pa.len() {
            for at in 0..t.at.len() {
                for pb in 0..t.pb.len() {
                    for bt in 0..t.bt.len() {
                        let p_a = heun.predict(A, (&t.pa, pa), (&t.at, at), m.pressure_a);
                        let p_b = heun.predict(B, (&t.pb, pb), (&t.bt, bt), m.pressure_b);
                        let size =
                            t.pa.sizes[pa] + t.at.sizes[at] + t.pb.sizes[pb] + t.bt.sizes[bt];
                        let j = (f_ref - (p_a * g.area_a() - p_b * g.area_b())).abs() + w_f * size;
                        costs.push(j);
                        if j < best {
                            best = j;
                            command = ValveCommand {
                                pa: t.pa.codes[pa],
                                at: t.at.codes[at],
                                pb: t.pb.codes[pb],
                                bt: t.bt.codes[bt],
                            };
                        }
                    }
                }
            }
        }
        Self {
            best,
            command,
            costs,
            tables: t,
        }
    }

    /// J of an arbitrary command, from the table.
    fn cost_of(&self, c: &ValveCommand) -> f64 {
        let t = &self.tables;
        let ia = t.pa.index_of(c.pa).unwrap() * t.at.len() + t.at.index_of(c.at).unwrap();
        let ib = t.pb.index_of(c.pb).unwrap() * t.bt.len() + t.bt.index_of(c.bt).unwrap();
        self.costs[ia * t.pb.len() * t.bt.len() + ib]
    }

    /// The search chose the brute-force optimum: the same command, or (only when two
    /// commands tie to rounding) one whose J is the least J to 1e-9 relative.
    fn assert_optimal(&self, chosen: &ValveCommand) {
        let j = self.cost_of(chosen);
        let tol = 1e-9 * self.best.abs().max(1.0);
        assert!(
            *chosen == self.command || (j - self.best).abs() <= tol,
            "chose {chosen:?} (J = {j}), brute force {:?} (J = {})",
            self.command,
            self.best
        );
    }
}

fn equal_valve() -> FourWayValve {
    paper_equal_4x16()
}

/// The N_cand search keeping all `n_all` candidates of a side chooses what the exhaustive
/// search chooses, with estimator `k`; returns that (valid) command.
fn n_cand_all_equals_exhaustive(
    valve: &FourWayValve,
    n_all: usize,
    k: usize,
    m: &Measurements,
    f: f64,
) -> Result<ValveCommand, TestCaseError> {
    let tables = build_tables(valve).unwrap();
    let mut all = NCandSearchConfig::new(n_all);
    all.settings.estimator = estimator(k);
    let mut ex = ExhaustiveSearchConfig::paper();
    ex.settings.estimator = estimator(k);
    let (mut all, mut ex) = (prepared(&all, valve), prepared(&ex, valve));
    let (mut c1, mut c2) = (ValveCommand::default(), ValveCommand::default());
    all.step(m, f, &mut c1);
    ex.step(m, f, &mut c2);
    prop_assert_eq!(c1, c2);
    prop_assert_eq!(all.prediction(), ex.prediction());
    assert_valid(&c1, &tables);
    Ok(c1)
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 48, ..ProptestConfig::default() })]

    #[test]
    fn n_cand_all_equals_exhaustive_equal_4x16((m, f) in sample(), k in 0usize..3) {
        let c1 = n_cand_all_equals_exhaustive(&equal_valve(), 289, k, &m, f)?;
        // Clamping: any n_cand above the side count is the same search.
        let mut huge = NCandSearchConfig::new(usize::MAX);
        huge.settings.estimator = estimator(k);
        let mut huge = prepared(&huge, &equal_valve());
        let mut c3 = ValveCommand::default();
        huge.step(&m, f, &mut c3);
        prop_assert_eq!(c1, c3);
    }

    #[test]
    fn n_cand_all_equals_exhaustive_binary_4x4((m, f) in sample(), k in 0usize..3) {
        n_cand_all_equals_exhaustive(&binary_4x4(), 256, k, &m, f)?;
    }

    #[test]
    fn every_command_is_a_valid_opening((m, f) in sample(), n in 1usize..12) {
        for valve in [equal_valve(), binary_4x4()] {
            let tables = build_tables(&valve).unwrap();
            let mut c = prepared(&NCandSearchConfig::new(n), &valve);
            let mut cmd = ValveCommand::default();
            c.step(&m, f, &mut cmd);
            assert_valid(&cmd, &tables);
            let p = c.prediction();
            prop_assert!(p.force.is_finite() && p.pressure_a.is_finite());
        }
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 24, ..ProptestConfig::default() })]

    #[test]
    fn exhaustive_equals_brute_force((m, f) in sample()) {
        for valve in [equal_valve(), binary_4x4()] {
            let bf = BruteForce::run(&valve, &m, f);
            let mut ex = prepared(&ExhaustiveSearchConfig::paper(), &valve);
            let mut cmd = ValveCommand::default();
            ex.step(&m, f, &mut cmd);
            bf.assert_optimal(&cmd);
        }
    }

    #[test]
    fn n_cand_equals_brute_force_of_eq_7_and_8((m, f) in sample(), n in 1usize..10) {
        // The reference: every side candidate's J_side from scratch, the n best by
        // (cost, index), then J over their pairs.
        use dh::core::Chamber::{A, B};
        let g = CylinderGeometry::paper();
        for valve in [equal_valve(), binary_4x4()] {
            let t = build_tables(&valve).unwrap();
            let (pa_ref, pb_ref) = dh::core::pressure_references(
                f, m.supply_pressure, m.tank_pressure, g.area_a(), g.area_b());
            let heun = HeunFromScratch { g: &g, m: &m, b_hat: 1.5e9, ts: SAMPLE_TIME };
            let side = |ch, inlet: &DfcuTable, outlet: &DfcuTable, p, p_ref: f64| {
                let mut v = Vec::new();
                for i in 0..inlet.len() {
                    for o in 0..outlet.len() {
                        let p_hat = heun.predict(ch, (inlet, i), (outlet, o), p);
                        let size = inlet.sizes[i] + outlet.sizes[o];
                        let cost = (p_ref - p_hat).abs() + 1e4 * size;
                        v.push((cost, v.len(), p_hat, size, inlet.codes[i], outlet.codes[o]));
                    }
                }
                v.sort_by(|a, b| a.0.partial_cmp(&b.0).unwrap().then(a.1.cmp(&b.1)));
                v
            };
            let a = side(A, &t.pa, &t.at, m.pressure_a, pa_ref);
            let b = side(B, &t.pb, &t.bt, m.pressure_b, pb_ref);
            let n_eff = n.min(a.len());
            // Near ties at the selection boundary make the kept set ambiguous to rounding.
            let tol = |x: f64| 1e-9 * x.abs().max(1.0);
            let ambiguous = |v: &[(f64, usize, f64, f64, u64, u64)]| {
                n_eff < v.len() && (v[n_eff].0 - v[n_eff - 1].0).abs() <= tol(v[n_eff].0)
            };
            if ambiguous(&a) || ambiguous(&b) {
                continue;
            }
            let mut pairs = Vec::new();
            for ca in &a[..n_eff] {
                for cb in &b[..n_eff] {
                    let j = (f - (ca.2 * g.area_a() - cb.2 * g.area_b())).abs()
                        + 2.0 * (ca.3 + cb.3);
                    pairs.push((j, ca.1, cb.1, ValveCommand { pa: ca.4, at: ca.5, pb: cb.4, bt: cb.5 }));
                }
            }
            pairs.sort_by(|x, y| x.0.partial_cmp(&y.0).unwrap().then((x.1, x.2).cmp(&(y.1, y.2))));
            let mut c = prepared(&NCandSearchConfig::new(n), &valve);
            let mut cmd = ValveCommand::default();
            c.step(&m, f, &mut cmd);
            let best = pairs[0];
            let near_tie = pairs.len() > 1 && (pairs[1].0 - best.0).abs() <= tol(best.0);
            if near_tie {
                prop_assert!(pairs.iter().any(|p| p.3 == cmd && (p.0 - best.0).abs() <= tol(best.0)));
            } else {
                prop_assert_eq!(cmd, best.3);
            }
            let p = c.prediction();
            prop_assert!((p.pressure_a_ref - pa_ref).abs() <= tol(pa_ref));
        }
    }
}

#[test]
fn brute_force_reference_agrees_on_fixed_states() {
    // A few hand-picked states, deterministic, for both valves.
    let states = [
        (4e6, 5e6, 0.2, 0.0, 2e3),
        (1e6, 9e6, 0.01, 0.3, -8e3),
        (9.5e6, 0.2e6, 0.49, -0.3, 9e3),
        (5e6, 5e6, 0.25, 0.05, 0.0),
    ];
    for valve in [equal_valve(), binary_4x4()] {
        let tables = build_tables(&valve).unwrap();
        for (pa, pb, x, v, f) in states {
            let m = measurements(pa, pb, x, v);
            let bf = BruteForce::run(&valve, &m, f);
            for config in [
                Box::new(ExhaustiveSearchConfig::paper()) as Box<dyn ForceControllerConfig>,
                Box::new(NCandSearchConfig::new(1000)),
            ] {
                let mut c = prepared(config.as_ref(), &valve);
                let mut cmd = ValveCommand::default();
                c.step(&m, f, &mut cmd);
                assert_valid(&cmd, &tables);
                bf.assert_optimal(&cmd);
            }
        }
    }
}

#[test]
fn build_rejects_bad_configuration_naming_the_field() {
    let valve = equal_valve();
    let g = CylinderGeometry::paper();
    let ctx = ControlContext {
        geometry: &g,
        valve: &valve,
        sample_time: SAMPLE_TIME,
    };
    // A plug-in names its own field; the scenario adds the place (`controller.n_cand`).
    let c = NCandSearchConfig::new(0);
    let e = c.build(&ctx).unwrap_err();
    assert_eq!(e.field(), Some("n_cand"));
    assert!(e
        .within("controller")
        .to_string()
        .contains("`controller.n_cand`"));
    let mut e = ExhaustiveSearchConfig::paper();
    e.settings.bulk_modulus_estimate = 0.0;
    assert_eq!(
        e.build(&ctx).unwrap_err().field(),
        Some("bulk_modulus_estimate")
    );
    let mut p = PositionPidConfig::paper();
    p.pid.tau_p = -1.0;
    assert_eq!(p.build(&ctx).unwrap_err().field(), Some("tau_p"));
}

// ---- registry and round trips -------------------------------------------------------------

/// One TOML document per force controller tag.
const FORCE_DOCS: [(&str, &str); 4] = [
    (
        "n_cand_search",
        r#"
type = "n_cand_search"
n_cand = 6
bulk_modulus_estimate = 1.5e9
pressure_weight = 1e4
force_weight = 2.0
[estimator]
type = "heun"
"#,
    ),
    ("n_cand_search", "type = \"n_cand_search\"\n"),
    (
        "exhaustive_search",
        r#"
type = "exhaustive_search"
bulk_modulus_estimate = 1.5e9
force_weight = 2.0
[estimator]
type = "rk4"
"#,
    ),
    (
        "exhaustive_search",
        "type = \"exhaustive_search\"\nestimator = { type = \"euler\" }\n",
    ),
];

const ESTIMATOR_DOCS: [&str; 3] = [
    "type = \"euler\"\n",
    "type = \"heun\"\n",
    "type = \"rk4\"\n",
];

/// The keys of a velocity loop with friction compensation: of `velocity_p` on its own, and
/// of the `[velocity]` table of a position loop (a macro, so that `concat!` can join it into
/// the constant documents).
macro_rules! velocity_p_keys {
    () => {
        "gain = 19000.0\nfriction_compensation = 250.0\nfriction_compensation_gain = 20000.0\n"
    };
}

const OUTER_DOCS: [&str; 3] = [
    concat!("type = \"velocity_p\"\n", velocity_p_keys!()),
    concat!(
        r#"
type = "position_pid"
kp = 32.0
tau_p = 0.015
ki = 120.0
kd = 0.4
tau_d = 0.002
integrator_dead_zone = 0.0003
entry = "velocity_feed_forward"
mass_estimate = 250.0
[velocity]
"#,
        velocity_p_keys!()
    ),
    r#"
type = "position_pid"
entry = "velocity_acceleration_feed_forward"
discretisation = "tustin"
derivative = "velocity_estimate"
"#,
];

const FILTER_DOCS: [&str; 2] = [
    "type = \"least_squares\"\n",
    "type = \"backward_difference\"\n",
];

/// Deserialise, serialise to TOML and JSON, deserialise both again: the serialised forms
/// are unchanged.
macro_rules! round_trip {
    ($trait:ty, $doc:expr) => {{
        let parsed: Box<$trait> = toml::from_str($doc).unwrap_or_else(|e| panic!("{e}\n{}", $doc));
        let toml_text = toml::to_string(&parsed).unwrap();
        let again: Box<$trait> = toml::from_str(&toml_text).unwrap();
        assert_eq!(toml::to_string(&again).unwrap(), toml_text);
        let json = serde_json::to_string(&parsed).unwrap();
        let from_json: Box<$trait> = serde_json::from_str(&json).unwrap();
        assert_eq!(serde_json::to_string(&from_json).unwrap(), json);
        assert_eq!(toml::to_string(&from_json).unwrap(), toml_text);
        (parsed, toml_text)
    }};
}

#[test]
fn every_force_controller_tag_round_trips() {
    for (tag, doc) in FORCE_DOCS {
        let (parsed, text) = round_trip!(dyn ForceControllerConfig, doc);
        assert!(text.contains(&format!("type = \"{tag}\"")), "{text}");
        // A parsed controller builds and steps.
        let mut c = prepared(parsed.as_ref(), &binary_4x4());
        let mut cmd = ValveCommand::default();
        c.step(
            &Measurements {
                position: 0.2,
                pressure_a: 4e6,
                pressure_b: 5e6,
                supply_pressure: 10e6,
                ..Default::default()
            },
            1e3,
            &mut cmd,
        );
    }
    // Defaults are the paper's.
    let c: Box<dyn ForceControllerConfig> = toml::from_str(FORCE_DOCS[1].1).unwrap();
    let paper =
        toml::to_string(&(Box::new(NCandSearchConfig::paper()) as Box<dyn ForceControllerConfig>))
            .unwrap();
    assert_eq!(toml::to_string(&c).unwrap(), paper);
}

#[test]
fn every_estimator_outer_loop_and_filter_tag_round_trips() {
    for doc in ESTIMATOR_DOCS {
        let (e, _) = round_trip!(dyn EstimatorConfig, doc);
        let (g, v) = (CylinderGeometry::paper(), paper_equal_4x16());
        let ctx = ControlContext {
            geometry: &g,
            valve: &v,
            sample_time: SAMPLE_TIME,
        };
        assert!(e.build(&ctx).unwrap().order() >= 1);
    }
    for doc in OUTER_DOCS {
        round_trip!(dyn OuterLoopConfig, doc);
    }
    for doc in FILTER_DOCS {
        let (f, _) = round_trip!(dyn VelocityFilterConfig, doc);
        let ctx = dh::core::FilterContext {
            sample_time: 1e-3,
            initial_position: 0.0,
        };
        f.build(&ctx).unwrap().update(0.0);
    }
    // The values round-trip, not only the tags.
    let mut pid = PositionPidConfig::paper();
    pid.pid.kp = 31.5;
    pid.velocity.gain = 18000.0;
    let text = toml::to_string(&(Box::new(pid) as Box<dyn OuterLoopConfig>)).unwrap();
    assert!(
        text.contains("kp = 31.5") && text.contains("gain = 18000.0"),
        "{text}"
    );
    let v = VelocityLoopConfig {
        friction_compensation: 0.0,
        ..VelocityLoopConfig::paper()
    };
    let json = serde_json::to_string(&(Box::new(v) as Box<dyn OuterLoopConfig>)).unwrap();
    assert!(json.contains("\"type\":\"velocity_p\""), "{json}");
    let boxed: Box<dyn VelocityFilterConfig> = Box::new(LeastSquares6Config::default());
    assert_eq!(
        toml::to_string(&boxed).unwrap().trim(),
        "type = \"least_squares\""
    );
    let boxed: Box<dyn VelocityFilterConfig> = Box::new(BackwardDifferenceConfig::default());
    assert!(serde_json::to_string(&boxed)
        .unwrap()
        .contains("backward_difference"));
}

#[test]
fn unknown_fields_and_tags_are_refused() {
    let bad = "type = \"n_cand_search\"\nn_candidates = 6\n";
    assert!(toml::from_str::<Box<dyn ForceControllerConfig>>(bad).is_err());
    let bad = "type = \"position_pid\"\nkp = 32.0\n[velocity]\nkp = 1.0\n";
    assert!(toml::from_str::<Box<dyn OuterLoopConfig>>(bad).is_err());
    let bad = "type = \"position_pid\"\nentry = \"feedforward\"\n";
    assert!(toml::from_str::<Box<dyn OuterLoopConfig>>(bad).is_err());
    assert!(toml::from_str::<Box<dyn EstimatorConfig>>("type = \"heun\"\norder = 2\n").is_err());
    assert!(toml::from_str::<Box<dyn EstimatorConfig>>("type = \"rk5\"\n").is_err());
    assert!(
        toml::from_str::<Box<dyn VelocityFilterConfig>>("type = \"least_squares\"\nn = 6\n")
            .is_err()
    );
}
