//! How the exhaustive search scales with the valve: one control step of the exhaustive
//! search (eq 8 over every four-way combination) on 4 x b-bit binary valves, b = 3 ... 6
//! (2^12 ... 2^24 combinations), and on the paper's 4 x 16 equal valves (289 x 289 pairs).
//!
//! Each bench cycles through every control sample of a simulated closed-loop run (the
//! paper's 250 kg tracking run with the valve replaced and the exhaustive search as the
//! controller), so nothing can be cached from one step to the next. Before timing, each
//! bench checks, for every sample, that the search's command equals the run's and the one
//! a plain brute force written here chooses: every prediction from scratch (eq 4 from
//! `DfcuTable::flow`, `common::heun`), then eq 8 for every pair in lexicographic (A, B)
//! order with eq 8 written as the searches write it (`dh::controllers::force::pair_cost`:
//! `|(F_ref - p_A A_A) + p_B A_B| + (W_uF b^T u_A + W_uF b^T u_B)`), the first least cost
//! winning.
//!
//! The group `exhaustive_brute_force` times that brute force itself (predictions and every
//! pair, the tables built beforehand), for the scaling plot (`docs/perf/`, drawn from
//! criterion's results by `cargo run -p dh-perf-plot`; docs/PERFORMANCE.md).
//!
//! Run with `cargo bench -p dh --bench exhaustive_scaling` (add `-- --quick` for a fast
//! look; the checks of the 4 x 6 valve take some seconds). `DH_BENCH_CASES=binary_4x4,...`
//! records, checks and times only the cases whose names contain one of the given words
//! (e.g. to profile one case under callgrind, where the checks of the others would take
//! long). Only then may the cases include the larger binary valves `binary_4x7` (2^28
//! openings) and `binary_4x8` (2^32): their brute force checks every sample too, some
//! minutes for the 4 x 7 valve and 16 times that for the 4 x 8 one
//! (`DH_BENCH_CASES=binary_4x7`).

mod common;

use std::hint::black_box;

use common::side_predictions;
use criterion::Criterion;
use dh::benchkit::{self, ControlSample};
use dh::controllers::ExhaustiveSearchConfig;
use dh::core::{
    build_tables, Chamber, ControlContext, CylinderGeometry, DfcuTable, ForceControllerConfig,
    FourWayValve, Measurements, PerPath, Scenario, ValveCommand,
};
use dh::presets;
use dh::valves::{Binary, ValveSpec};

/// The bits per path of the larger binary valves, benched only when `DH_BENCH_CASES` names
/// them: 4 x 7 (2^28 openings) and 4 x 8 (2^32, `MAX_EXHAUSTIVE_COMBINATIONS`).
const LARGE_BITS: [usize; 2] = [7, 8];

/// The paper's W_uF = 2 N.
const FORCE_WEIGHT: f64 = 2.0;

/// Every DFCU binary with `bits` valves [1, 2, 4, ...] x the paper valve.
fn binary(bits: usize) -> FourWayValve {
    PerPath::from_fn(|_| {
        Box::new(Binary {
            bits,
            unit: ValveSpec::paper(),
        }) as Box<dyn dh::core::Valve>
    })
}

/// The paper's 250 kg tracking run with `valve` and the exhaustive search.
fn scenario(name: &str, valve: FourWayValve) -> Scenario {
    let mut s = presets::paper_tracking(250.0);
    s.name = name.to_owned();
    s.valve = valve;
    s.controller = Box::new(ExhaustiveSearchConfig::paper());
    s
}

/// The valve's tables, built once.
struct Tables {
    t: PerPath<DfcuTable>,
}

impl Tables {
    fn new(valve: &FourWayValve) -> Self {
        Self {
            t: build_tables(valve).unwrap(),
        }
    }

    /// The brute-force pair (A index, B index) of eq 8 for one sample.
    fn brute_force(&self, m: &Measurements, f_ref: f64) -> (usize, usize) {
        let g = CylinderGeometry::paper();
        let a = side_predictions(&g, Chamber::A, &self.t.pa, &self.t.at, m);
        let b = side_predictions(&g, Chamber::B, &self.t.pb, &self.t.bt, m);
        let rows: Vec<(f64, f64)> = a
            .iter()
            .map(|&(p, s)| (f_ref - p * g.area_a(), FORCE_WEIGHT * s))
            .collect();
        let f: Vec<f64> = b.iter().map(|&(p, _)| p * g.area_b()).collect();
        let c: Vec<f64> = b.iter().map(|&(_, s)| FORCE_WEIGHT * s).collect();
        let (mut best, mut arg) = (f64::INFINITY, (0, 0));
        for (ia, &(d, c_a)) in rows.iter().enumerate() {
            // The row's least cost first, in 8 independent lanes (so that it vectorises),
            // then its first pair of that cost if it beats the best so far.
            let mut lanes = [f64::INFINITY; 8];
            for (f, c) in f.chunks(8).zip(c.chunks(8)) {
                for (l, (&f, &c_b)) in f.iter().zip(c).enumerate() {
                    let j = (d + f).abs() + (c_a + c_b);
                    lanes[l] = if j < lanes[l] { j } else { lanes[l] };
                }
            }
            let least = lanes
                .iter()
                .fold(f64::INFINITY, |m, &j| if j < m { j } else { m });
            if least < best {
                let ib = f
                    .iter()
                    .zip(&c)
                    .position(|(&f, &c_b)| (d + f).abs() + (c_a + c_b) == least)
                    .unwrap();
                (best, arg) = (least, (ia, ib));
            }
        }
        arg
    }

    /// The command of the pair (A index, B index).
    fn command(&self, (ia, ib): (usize, usize)) -> ValveCommand {
        let t = &self.t;
        let (no_a, no_b) = (t.at.len(), t.bt.len());
        ValveCommand {
            pa: t.pa.codes[ia / no_a],
            at: t.at.codes[ia % no_a],
            pb: t.pb.codes[ib / no_b],
            bt: t.bt.codes[ib % no_b],
        }
    }
}

fn exhaustive_scaling(c: &mut Criterion) {
    let g = CylinderGeometry::paper();
    let mut cases: Vec<(String, FourWayValve)> = (3..=6)
        .map(|b| (format!("binary_4x{b}"), binary(b)))
        .collect();
    cases.push(("equal_4x16".to_owned(), dh::valves::paper_equal_4x16()));
    if let Ok(only) = std::env::var("DH_BENCH_CASES") {
        // The larger valves only when named: their brute-force checks take minutes.
        cases.extend(LARGE_BITS.map(|b| (format!("binary_4x{b}"), binary(b))));
        cases.retain(|(name, _)| only.split(',').any(|w| name.contains(w.trim())));
    }
    let mut recorded: Vec<(String, FourWayValve, Vec<ControlSample>)> = Vec::new();
    for (name, valve) in cases {
        let samples = benchkit::record(&scenario(&name, valve.clone())).expect("the run runs");
        recorded.push((name, valve, samples));
    }

    let mut group = c.benchmark_group("exhaustive_scaling");
    for (name, valve, samples) in &recorded {
        let ctx = ControlContext {
            geometry: &g,
            valve,
            sample_time: 4e-3,
        };
        let mut controller = ExhaustiveSearchConfig::paper().build(&ctx).unwrap();
        let tables = Tables::new(valve);
        benchkit::check_recorded(&mut *controller.clone(), samples)
            .unwrap_or_else(|e| panic!("{name}: {e}"));
        benchkit::check_choices(&mut *controller.clone(), samples, |m, f| {
            tables.command(tables.brute_force(m, f))
        })
        .unwrap_or_else(|e| panic!("{name}: {e}"));
        let mut step = benchkit::controller_steps(&mut *controller, samples);
        group.bench_function(name.as_str(), |b| b.iter(&mut step));
    }
    group.finish();

    let mut group = c.benchmark_group("exhaustive_brute_force");
    group.sample_size(10);
    for (name, valve, samples) in &recorded {
        let tables = Tables::new(valve);
        let mut k = 0;
        group.bench_function(name.as_str(), |b| {
            b.iter(|| {
                let s = &samples[k];
                k = if k + 1 == samples.len() { 0 } else { k + 1 };
                black_box(tables.brute_force(black_box(&s.measurements), s.force_reference))
            })
        });
    }
    group.finish();
}

// What `criterion_group!` and `criterion_main!` expand to, without their undocumented
// public function.
fn main() {
    let mut c = Criterion::default().configure_from_args();
    exhaustive_scaling(&mut c);
    c.final_summary();
}
