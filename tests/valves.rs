//! Valve tests: the flow law (eq 2), the codings against oracles, validation, valve
//! dynamics, and the (de)serialisation of every plug-in of the valve and plant crates
//! (round trips through `Box<dyn Trait>` and a registry test with one document per tag).

use dh::core::error::DhError;
use dh::core::units::{lpm, mpa};
use dh::core::{
    build_tables, DfcuTable, FlowClass, FrictionModel, LoadModel, Path, PerPath, PlantConfig, Valve,
};
use dh::plants::{
    ConstantLoad, CylinderConfig, NoFriction, PaperFriction, SpringLoad, ViscousFriction,
};
use dh::valves::dynamics::ValveDynamics;
use dh::valves::{binary_4x4, paper_equal_4x16, Binary, Custom, CustomValve, EqualSize, ValveSpec};
use proptest::prelude::*;

fn class() -> impl Strategy<Value = FlowClass> {
    (1e-3f64..=1.0, 0.0f64..0.999).prop_map(|(exponent, choke_ratio)| FlowClass {
        exponent,
        choke_ratio,
    })
}

fn pressure() -> impl Strategy<Value = f64> {
    prop_oneof![Just(0.0), 0.0f64..3e7]
}

fn table(valve: &dyn Valve) -> DfcuTable {
    DfcuTable::build(valve).unwrap()
}

fn close(a: f64, b: f64, rel: f64) -> bool {
    (a - b).abs() <= rel * a.abs().max(b.abs()) + 1e-300
}

// ---------------------------------------------------------------------------------------
// The flow law
// ---------------------------------------------------------------------------------------

proptest! {
    #[test]
    fn flow_is_zero_at_equal_pressures(c in class(), p in pressure()) {
        prop_assert_eq!(c.unit_flow(p, p), 0.0);
    }

    #[test]
    fn flow_is_antisymmetric(c in class(), px in pressure(), py in pressure()) {
        prop_assert_eq!(c.unit_flow(px, py), -c.unit_flow(py, px));
    }

    #[test]
    fn flow_is_non_decreasing_in_the_upstream_pressure(
        c in class(), a in pressure(), b in pressure(), py in pressure()
    ) {
        let (lo, hi) = if a <= b { (a, b) } else { (b, a) };
        let (q_lo, q_hi) = (c.unit_flow(lo, py), c.unit_flow(hi, py));
        // Only the rounding of one powf may separate two equal flows.
        prop_assert!(q_lo <= q_hi + 1e-14 * q_hi.abs(), "{} > {}", q_lo, q_hi);
    }

    #[test]
    fn flow_is_continuous_at_the_choking_boundary(
        c in (1e-3f64..=1.0, 0.01f64..0.99).prop_map(|(exponent, choke_ratio)| FlowClass {
            exponent,
            choke_ratio,
        }),
        px in 1e3f64..3e7,
    ) {
        let boundary = c.choke_ratio * px;
        for (below, above) in [
            (c.unit_flow(px, boundary * (1.0 - 1e-12)), c.unit_flow(px, boundary * (1.0 + 1e-12))),
            (c.unit_flow(boundary * (1.0 - 1e-12), px), c.unit_flow(boundary * (1.0 + 1e-12), px)),
        ] {
            prop_assert!(close(below, above, 1e-9), "{} vs {}", below, above);
        }
    }

    #[test]
    fn paper_valve_passes_1_3_lpm_at_3_5_mpa(px in 5e6f64..3e7) {
        // Unchoked for every upstream pressure above 5 MPa (3.5 MPa drop > 0.3 pX).
        let k = ValveSpec::paper().coefficient().unwrap();
        let q = k * FlowClass::PAPER.unit_flow(px, px - mpa(3.5));
        prop_assert!(close(q, lpm(1.3), 1e-12), "{}", q);
        let t = table(&EqualSize::paper());
        prop_assert!(close(t.flow(1, px, px - mpa(3.5)), lpm(1.3), 1e-12));
        prop_assert!(close(t.flow(1, px - mpa(3.5), px), -lpm(1.3), 1e-12));
    }
}

#[test]
fn paper_valve_flow_to_tank_is_choked() {
    let k = ValveSpec::paper().coefficient().unwrap();
    let q = k * FlowClass::PAPER.unit_flow(mpa(5.0), 0.0);
    assert!(close(q, k * (0.7 * mpa(5.0)).powf(0.53), 1e-12));
}

// ---------------------------------------------------------------------------------------
// Codings against oracles
// ---------------------------------------------------------------------------------------

fn mask_of(n: usize) -> impl Strategy<Value = u64> {
    0u64..(1u64 << n)
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]

    #[test]
    fn equal_size_equals_a_custom_list_with_any_k_open(
        (n, mask) in (1usize..=10).prop_flat_map(|n| (Just(n), mask_of(n))),
        px in pressure(),
        py in pressure(),
    ) {
        let equal = table(&EqualSize { count: n, unit: ValveSpec::paper() });
        let custom = table(&Custom::paper_with_faulty(n, &[]));
        let k = mask.count_ones() as usize;
        let j = custom.index_of(mask).unwrap();
        let (qe, qc) = (equal.flow(k, px, py), custom.flow(j, px, py));
        prop_assert!(close(qe, qc, 1e-12), "{} vs {}", qe, qc);
        prop_assert!(close(equal.sizes[k], custom.sizes[j], 1e-12));
    }

    #[test]
    fn binary_code_passes_c_unit_flows(
        (bits, code) in (1usize..=12).prop_flat_map(|b| (Just(b), mask_of(b))),
        px in pressure(),
        py in pressure(),
    ) {
        let unit = table(&EqualSize { count: 1, unit: ValveSpec::paper() });
        let binary = table(&Binary { bits, unit: ValveSpec::paper() });
        let j = binary.index_of(code).unwrap();
        let q1 = unit.flow(1, px, py);
        prop_assert!(close(binary.flow(j, px, py), code as f64 * q1, 1e-12));
        prop_assert!(close(binary.code_flow(code, px, py), code as f64 * q1, 1e-12));
        prop_assert_eq!(binary.sizes[j], code as f64);
    }

    #[test]
    fn equal_size_flow_depends_only_on_the_count(
        (n, a, b) in (1usize..=16).prop_flat_map(|n| (Just(n), mask_of(n), mask_of(n))),
        px in pressure(),
        py in pressure(),
    ) {
        let equal = table(&EqualSize { count: n, unit: ValveSpec::paper() });
        let qa = equal.code_flow(a, px, py);
        prop_assert!(close(qa, equal.flow(a.count_ones() as usize, px, py), 1e-12));
        if a.count_ones() == b.count_ones() {
            prop_assert!(close(qa, equal.code_flow(b, px, py), 1e-12));
        }
    }
}

#[test]
fn presets_have_the_papers_sizes() {
    let t = build_tables(&paper_equal_4x16()).unwrap();
    assert_eq!(t.pa.len(), 17);
    let b = build_tables(&binary_4x4()).unwrap();
    let combos: usize = Path::ALL.iter().map(|&p| b.get(p).len()).product();
    assert_eq!(combos, 65536);
    // About the capacity of 16 equal valves: 15 units.
    assert!(close(
        b.bt.flow(15, 1e7, 0.0),
        15.0 * t.bt.flow(1, 1e7, 0.0),
        1e-12
    ));
}

// ---------------------------------------------------------------------------------------
// Validation
// ---------------------------------------------------------------------------------------

fn err_of(valve: &dyn Valve) -> DhError {
    DfcuTable::build(valve).unwrap_err().within("valve.pa")
}

fn field(e: &DhError) -> &str {
    match e {
        DhError::InvalidParameter { field, .. }
        | DhError::InvalidConfig { field, .. }
        | DhError::TooLarge { field, .. } => field,
        other => panic!("unexpected error {other:?}"),
    }
}

fn spec(change: impl FnOnce(&mut ValveSpec)) -> ValveSpec {
    let mut s = ValveSpec::paper();
    change(&mut s);
    s
}

fn coefficient(k: f64) -> ValveSpec {
    spec(|s| {
        s.flow_coefficient = Some(k);
        s.nominal_flow_l_per_min = None;
        s.nominal_pressure_drop_mpa = None;
    })
}

#[test]
fn no_valves_is_refused() {
    let e = err_of(&EqualSize {
        count: 0,
        unit: ValveSpec::paper(),
    });
    assert_eq!(field(&e), "valve.pa.count");
    let e = err_of(&Binary {
        bits: 0,
        unit: ValveSpec::paper(),
    });
    assert_eq!(field(&e), "valve.pa.bits");
    let e = err_of(&Custom {
        valves: vec![],
        openings: None,
    });
    assert_eq!(field(&e), "valve.pa.valves");
}

#[test]
fn bad_valve_parameters_are_refused_by_name() {
    let cases = [
        (coefficient(0.0), "flow_coefficient"),
        (coefficient(-1e-9), "flow_coefficient"),
        (coefficient(f64::NAN), "flow_coefficient"),
        (
            spec(|s| s.nominal_flow_l_per_min = Some(0.0)),
            "nominal_flow_l_per_min",
        ),
        (
            spec(|s| s.nominal_flow_l_per_min = Some(-1.3)),
            "nominal_flow_l_per_min",
        ),
        (
            spec(|s| s.nominal_pressure_drop_mpa = Some(0.0)),
            "nominal_pressure_drop_mpa",
        ),
        // Finite inputs whose derived K underflows name the key the file has.
        (
            spec(|s| s.nominal_flow_l_per_min = Some(5e-324)),
            "nominal_flow_l_per_min",
        ),
        (spec(|s| s.exponent = 0.0), "exponent"),
        (spec(|s| s.exponent = -0.5), "exponent"),
        (spec(|s| s.exponent = 1.01), "exponent"),
        (spec(|s| s.exponent = f64::NAN), "exponent"),
        (spec(|s| s.choke_ratio = 1.0), "choke_ratio"),
        (spec(|s| s.choke_ratio = -0.1), "choke_ratio"),
        (spec(|s| s.delay = -1e-3), "delay"),
        (spec(|s| s.ramp = -1e-3), "ramp"),
        (spec(|s| s.ramp = f64::INFINITY), "ramp"),
    ];
    for (unit, name) in cases {
        let coded: [Box<dyn Valve>; 3] = [
            Box::new(EqualSize {
                count: 4,
                unit: unit.clone(),
            }),
            Box::new(Binary {
                bits: 3,
                unit: unit.clone(),
            }),
            Box::new(Custom {
                valves: vec![CustomValve {
                    spec: unit.clone(),
                    size: None,
                }],
                openings: None,
            }),
        ];
        for v in &coded {
            let e = err_of(v.as_ref());
            assert!(field(&e).ends_with(name), "{name}: {e}");
            assert!(field(&e).starts_with("valve.pa"), "{e}");
        }
    }
    // A valid exponent of exactly 1 and choke ratio 0 are fine.
    let ok = spec(|s| {
        s.exponent = 1.0;
        s.choke_ratio = 0.0;
    });
    assert!(DfcuTable::build(&EqualSize { count: 2, unit: ok }).is_ok());
}

#[test]
fn forty_binary_valves_are_refused_at_build_time() {
    let e = err_of(&Binary {
        bits: 40,
        unit: ValveSpec::paper(),
    });
    match &e {
        DhError::TooLarge { count, limit, .. } => {
            assert_eq!(*count, 1u128 << 40);
            assert!(*limit < *count);
        }
        other => panic!("expected TooLarge, got {other:?}"),
    }
}

// ---------------------------------------------------------------------------------------
// Valve dynamics
// ---------------------------------------------------------------------------------------

fn only_pa(code: u64) -> PerPath<u64> {
    PerPath {
        pa: code,
        at: 0,
        pb: 0,
        bt: 0,
    }
}

/// Steps the dynamics from `from` to `to` the way an integrator does (settling at every
/// break point) and samples `f(t)` every `dt`.
fn sample(
    d: &mut ValveDynamics,
    from: f64,
    to: f64,
    dt: f64,
    mut f: impl FnMut(&ValveDynamics, f64),
) {
    let mut t = from;
    d.settle(t);
    let n = ((to - from) / dt).round() as usize;
    for k in 0..=n {
        let tk = from + k as f64 * dt;
        while d.next_break() <= tk {
            t = d.next_break();
            d.settle(t);
        }
        f(d, tk);
    }
}

/// The dynamics of the paper's 4 x 16 valve, commanded `only_pa(code)` at each
/// `(time, code)`.
fn paper_commanded_pa(commands: &[(f64, u64)]) -> ValveDynamics {
    let tables = build_tables(&paper_equal_4x16()).unwrap();
    let mut d = ValveDynamics::new(&tables);
    for &(t, code) in commands {
        d.command(t, &only_pa(code));
    }
    d
}

/// Samples `d` every 10 us over `[0, to]` and checks the PA opening against `expect(t)`.
fn assert_pa_opening(d: &mut ValveDynamics, to: f64, expect: impl Fn(f64) -> f64) {
    sample(d, 0.0, to, 1e-5, |d, t| {
        let expect = expect(t);
        assert!((d.opening(Path::PA, t) - expect).abs() < 1e-9, "t = {t}");
    });
}

#[test]
fn command_change_waits_the_delay_then_ramps_linearly() {
    let tables = build_tables(&paper_equal_4x16()).unwrap();
    let mut d = ValveDynamics::new(&tables);
    let t0 = 0.010;
    d.settle(t0);
    d.command(t0, &only_pa(0xffff));
    assert_eq!(d.next_break(), t0 + 2.5e-3);
    sample(&mut d, t0, t0 + 5e-3, 1e-5, |d, t| {
        let expect = ((t - t0 - 2.5e-3) / 1e-3).clamp(0.0, 1.0);
        assert!((d.opening(Path::PA, t) - expect).abs() < 1e-9, "t = {t}");
        assert_eq!(d.opening(Path::AT, t), 0.0);
        let mut c = [0.0];
        d.coefficients(Path::PA, t, &mut c);
        let k_total: f64 = tables.pa.coefficients[16];
        assert!((c[0] - expect * k_total).abs() < 1e-9 * k_total);
        let q = d.flow(Path::PA, t, 1e7, 5e6);
        let q_full = tables.pa.flow(16, 1e7, 5e6);
        assert!(
            (q - expect * q_full).abs() < 1e-9 * q_full,
            "t = {t}: {q} vs {}",
            expect * q_full
        );
    });
    assert!(d.is_idle());
}

#[test]
fn reversal_mid_ramp() {
    // Open at 0 and close at 0.6 ms: the close reaches the valves at 3.1 ms, 0.6 ms into
    // their opening ramp (2.5 ... 3.5 ms), and closes them from 60 % in 0.6 ms.
    let mut d = paper_commanded_pa(&[(0.0, 0xffff), (0.6e-3, 0)]);
    assert_pa_opening(&mut d, 5e-3, |t| {
        if t <= 2.5e-3 {
            0.0
        } else if t <= 3.1e-3 {
            (t - 2.5e-3) / 1e-3
        } else {
            (0.6 - (t - 3.1e-3) / 1e-3).max(0.0)
        }
    });
    assert!(d.is_idle());
    assert_eq!(d.pending(Path::PA), 0);
}

#[test]
fn mixed_timings_per_valve() {
    let timed = |delay: f64, ramp: f64| CustomValve {
        spec: spec(|s| {
            s.delay = delay;
            s.ramp = ramp;
        }),
        size: None,
    };
    let custom = Custom {
        valves: vec![timed(2.5e-3, 1e-3), timed(1e-3, 0.0), timed(0.0, 4e-3)],
        openings: None,
    };
    let mut valve = paper_equal_4x16();
    valve.pa = Box::new(custom);
    let tables = build_tables(&valve).unwrap();
    let mut d = ValveDynamics::new(&tables);
    d.command(0.0, &only_pa(0b111));
    // Closing the slow valve only, at 2 ms, reverses it at 50 % from 2 ms on.
    d.command(2e-3, &only_pa(0b011));
    let mut breaks = vec![];
    let mut last = f64::NAN;
    sample(&mut d, 0.0, 6e-3, 1e-5, |d, t| {
        if d.segment_start() != last {
            last = d.segment_start();
            breaks.push(last);
        }
        let s0 = ((t - 2.5e-3) / 1e-3).clamp(0.0, 1.0);
        let s1 = if t >= 1e-3 { 1.0 } else { 0.0 };
        let s2 = if t <= 2e-3 {
            t / 4e-3
        } else {
            (0.5 - (t - 2e-3) / 4e-3).max(0.0)
        };
        for (i, s) in [s0, s1, s2].into_iter().enumerate() {
            let got = d.valve_opening(Path::PA, i, t).unwrap();
            assert!((got - s).abs() < 1e-9, "valve {i} at {t}: {got} vs {s}");
        }
        let expect = (s0 + s1 + s2) / 3.0;
        assert!((d.opening(Path::PA, t) - expect).abs() < 1e-9);
    });
    // Break points: 1 ms (valve 1 jumps), 2 ms (valve 2 reverses), 2.5 ms, 3.5 ms (valve 0
    // ramps), 4 ms (valve 2 closed).
    let expected = [0.0, 1e-3, 2e-3, 2.5e-3, 3.5e-3, 4e-3];
    assert_eq!(breaks.len(), expected.len(), "{breaks:?}");
    for (b, e) in breaks.iter().zip(expected) {
        assert!((b - e).abs() < 1e-12, "{breaks:?}");
    }
}

#[test]
fn commands_faster_than_the_delay_are_queued() {
    // Codes 1, 3, 7 at 0, 1, 2 ms reach the valves at 2.5, 3.5, 4.5 ms.
    let mut d = paper_commanded_pa(&[(0.0, 0b1), (1e-3, 0b11), (2e-3, 0b111)]);
    assert_eq!(d.pending(Path::PA), 3);
    assert_pa_opening(&mut d, 6e-3, |t| {
        let ramp = |start: f64| ((t - start) / 1e-3).clamp(0.0, 1.0);
        (ramp(2.5e-3) + ramp(3.5e-3) + ramp(4.5e-3)) / 16.0
    });
    assert_eq!(d.pending(Path::PA), 0);
}

// ---------------------------------------------------------------------------------------
// Serialisation of every plug-in
// ---------------------------------------------------------------------------------------

macro_rules! round_trip {
    ($trait:ty, $value:expr, $tag:expr) => {{
        let boxed: Box<$trait> = Box::new($value);
        let toml1 = toml::to_string(&boxed).unwrap();
        assert!(toml1.contains(&format!("type = \"{}\"", $tag)), "{toml1}");
        let back: Box<$trait> = toml::from_str(&toml1).unwrap();
        assert_eq!(toml::to_string(&back).unwrap(), toml1);
        let json1 = serde_json::to_string(&boxed).unwrap();
        assert!(json1.contains(&format!("\"type\":\"{}\"", $tag)), "{json1}");
        let back: Box<$trait> = serde_json::from_str(&json1).unwrap();
        assert_eq!(serde_json::to_string(&back).unwrap(), json1);
        // TOML -> JSON agree on the value.
        let via_toml: Box<$trait> = toml::from_str(&toml1).unwrap();
        assert_eq!(serde_json::to_string(&via_toml).unwrap(), json1);
    }};
}

#[test]
fn valve_codings_round_trip() {
    round_trip!(dyn Valve, EqualSize::paper(), "equal_size");
    round_trip!(dyn Valve, Binary::paper_4bit(), "binary");
    let valve = |k: f64, size: Option<f64>| CustomValve {
        spec: ValveSpec {
            flow_coefficient: Some(k),
            nominal_flow_l_per_min: None,
            nominal_pressure_drop_mpa: None,
            ..ValveSpec::paper()
        },
        size,
    };
    let custom = Custom {
        valves: vec![
            valve(7.4e-9, Some(1.0)),
            valve(1.5e-8, None),
            valve(2.2e-8, Some(3.0)),
        ],
        openings: Some(vec![0, 1, 3, 7]),
    };
    round_trip!(dyn Valve, custom, "custom");
    round_trip!(dyn Valve, Custom::paper_with_faulty(4, &[2]), "custom");
}

/// A computed coefficient such as `Custom::scaled_paper`'s (1.4738932641322943e-8 for
/// size 2) comes back from JSON one ulp off unless serde_json's `float_roundtrip` feature
/// is enabled (its default float parser is not correctly rounded). TOML is exact.
#[test]
fn computed_coefficients_round_trip_exactly() {
    let mut custom = Custom::scaled_paper(&[1.0, 2.0, 3.0, 5.0]);
    custom.openings = Some(vec![0, 1, 3, 15]);
    custom.valves[2].size = None;
    round_trip!(dyn Valve, custom, "custom");
}

#[test]
fn computed_coefficients_round_trip_exactly_through_toml() {
    let custom = Custom::scaled_paper(&[1.0, 2.0, 3.0, 5.0]);
    let boxed: Box<dyn Valve> = Box::new(custom.clone());
    let back: Box<dyn Valve> = toml::from_str(&toml::to_string(&boxed).unwrap()).unwrap();
    let a = DfcuTable::build(boxed.as_ref()).unwrap();
    let b = DfcuTable::build(back.as_ref()).unwrap();
    assert_eq!(a, b);
}

#[test]
fn friction_and_load_models_round_trip() {
    round_trip!(dyn FrictionModel, PaperFriction::paper(), "paper");
    round_trip!(
        dyn FrictionModel,
        ViscousFriction { coefficient: 2.5e3 },
        "viscous"
    );
    round_trip!(dyn FrictionModel, NoFriction {}, "none");
    round_trip!(dyn LoadModel, ConstantLoad { force: -1250.5 }, "constant");
    round_trip!(
        dyn LoadModel,
        SpringLoad {
            stiffness: 1e5,
            rest_position: 0.25
        },
        "spring"
    );
}

#[test]
fn cylinder_plant_round_trips() {
    round_trip!(dyn PlantConfig, CylinderConfig::paper(250.0), "cylinder");
    let mut c = CylinderConfig::paper(500.0);
    c.bulk_modulus = 7e8;
    c.initial_pressure_a = Some(3e6);
    c.initial_pressure_b = Some(4e6);
    c.cavitation_pressure = -1e5;
    c.blocked = true;
    c.encoder_resolution = 0.0;
    c.friction = Box::new(ViscousFriction { coefficient: 500.0 });
    c.load = Box::new(SpringLoad {
        stiffness: 2e4,
        rest_position: 0.3,
    });
    round_trip!(dyn PlantConfig, c, "cylinder");
}

#[test]
fn registry_knows_every_tag() {
    // The paper valve's exponent, choke ratio and timing, with either form of its size.
    let timing = "exponent = 0.53, choke_ratio = 0.3, delay = 0.0025, ramp = 0.001";
    let valves = [
        format!(
            "type = \"equal_size\"\ncount = 16\n\
             unit = {{ nominal_flow_l_per_min = 1.3, nominal_pressure_drop_mpa = 3.5, {timing} }}"
        ),
        format!("type = \"binary\"\nbits = 4\nunit = {{ flow_coefficient = 7.4e-9, {timing} }}"),
        format!(
            "type = \"custom\"\nopenings = [0, 1, 2, 3]\nvalves = [\n\
             {{ flow_coefficient = 7.4e-9, {timing} }},\n\
             {{ flow_coefficient = 1.5e-8, {timing}, size = 2.0 }},\n]"
        ),
    ];
    for doc in &valves {
        let v: Box<dyn Valve> = toml::from_str(doc).unwrap_or_else(|e| panic!("{doc}: {e}"));
        DfcuTable::build(v.as_ref()).unwrap();
    }
    for doc in [
        "type = \"paper\"",
        "type = \"paper\"\ncoulomb_force = 300.0",
        "type = \"viscous\"\ncoefficient = 100.0",
        "type = \"none\"",
    ] {
        let f: Box<dyn FrictionModel> =
            toml::from_str(doc).unwrap_or_else(|e| panic!("{doc}: {e}"));
        f.validate().unwrap();
    }
    assert_eq!(
        toml::from_str::<Box<dyn FrictionModel>>("type = \"paper\"")
            .unwrap()
            .force(0.2),
        PaperFriction::paper().force(0.2)
    );
    for doc in [
        "type = \"constant\"\nforce = 100.0",
        "type = \"constant\"",
        "type = \"spring\"\nstiffness = 1e5\nrest_position = 0.2",
    ] {
        let l: Box<dyn LoadModel> = toml::from_str(doc).unwrap_or_else(|e| panic!("{doc}: {e}"));
        l.validate().unwrap();
    }
    let plant = r#"
type = "cylinder"
mass = 500.0
bulk_modulus = 7.0e8
supply_pressure = 1.0e7
tank_pressure = 0.0
initial_position = 0.2
initial_velocity = 0.0
integration_step = 2.5e-5
encoder_resolution = 1.0e-5
cavitation_pressure = 0.0
blocked = false
[friction]
type = "paper"
[load]
type = "constant"
force = 0.0
"#;
    let p: Box<dyn PlantConfig> = toml::from_str(plant).unwrap();
    let geometry = dh::core::CylinderGeometry::paper();
    let valve = paper_equal_4x16();
    p.build(&dh::core::PlantContext {
        geometry: &geometry,
        valve: &valve,
    })
    .unwrap();
    let minimal: Box<dyn PlantConfig> = toml::from_str("type = \"cylinder\"").unwrap();
    assert_eq!(
        serde_json::to_string(&minimal).unwrap(),
        serde_json::to_string(&(Box::new(CylinderConfig::default()) as Box<dyn PlantConfig>))
            .unwrap()
    );
}

#[test]
fn unknown_fields_and_tags_are_refused() {
    assert!(toml::from_str::<Box<dyn PlantConfig>>("type = \"cylinder\"\nmas = 250.0").is_err());
    assert!(toml::from_str::<Box<dyn FrictionModel>>("type = \"viscous\"\nk = 1.0").is_err());
    assert!(toml::from_str::<Box<dyn LoadModel>>("type = \"constant\"\nforse = 1.0").is_err());
    assert!(toml::from_str::<Box<dyn LoadModel>>("type = \"gravity\"").is_err());
    assert!(toml::from_str::<Box<dyn Valve>>("type = \"equal_size\"\ncount = 4").is_err());
}
