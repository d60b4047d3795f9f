//! Benchmarks of one force-controller step (one 4 ms sample): the paper's N_cand = 6 search
//! with 4 x 16 equal valves, and the exhaustive and N_cand = 6 searches with the 4 x 4
//! binary valve.
//!
//! Each bench cycles through every control sample of a simulated closed-loop run (the
//! measurements and force references the controller really saw), so nothing can be cached
//! from one step to the next. Before timing, each bench checks, for every sample of its
//! set, that the controller's command equals the choice of a plain brute-force reference
//! written here (eq 4 from `DfcuTable::flow`, eq 7 by sorting, eq 8 over every kept pair,
//! or over all four codes for the exhaustive search), and equals the command of the run.
//! The samples, the checks and the timed closure come from the bench kit (`dh::benchkit`).
//!
//! Run with `cargo bench --bench force_controller` (add `-- --quick` for a fast look).
//! Budget: the sampling period Ts = 4 ms.

mod common;

use common::side_predictions;
use criterion::Criterion;
use dh::benchkit::{self, ControlSample};
use dh::controllers::{ExhaustiveSearchConfig, NCandSearchConfig};
use dh::core::{
    build_tables, pressure_references, Chamber, ControlContext, CylinderGeometry, ForceController,
    ForceControllerConfig, FourWayValve, Measurements, ValveCommand,
};
use dh::presets;

/// The paper's weights: W_up = 0.01 MPa, W_uF = 2 N.
const PRESSURE_WEIGHT: f64 = 1e4;
const FORCE_WEIGHT: f64 = 2.0;

/// Candidate predictions and sizes of both sides, from scratch.
struct Sides {
    a: Vec<(f64, f64)>,
    b: Vec<(f64, f64)>,
    codes_a: Vec<(u64, u64)>,
    codes_b: Vec<(u64, u64)>,
}

fn sides(valve: &FourWayValve, m: &Measurements) -> Sides {
    let g = CylinderGeometry::paper();
    let t = build_tables(valve).unwrap();
    let pairs = |inlet: &dh::core::DfcuTable, outlet: &dh::core::DfcuTable| {
        let mut v = Vec::new();
        for &i in &inlet.codes {
            for &o in &outlet.codes {
                v.push((i, o));
            }
        }
        v
    };
    Sides {
        a: side_predictions(&g, Chamber::A, &t.pa, &t.at, m),
        b: side_predictions(&g, Chamber::B, &t.pb, &t.bt, m),
        codes_a: pairs(&t.pa, &t.at),
        codes_b: pairs(&t.pb, &t.bt),
    }
}

/// Eq 8 for the side candidates `ia`, `ib`.
fn eq8(s: &Sides, f_ref: f64, ia: usize, ib: usize) -> f64 {
    let g = CylinderGeometry::paper();
    let (pa, size_a) = s.a[ia];
    let (pb, size_b) = s.b[ib];
    (f_ref - (pa * g.area_a() - pb * g.area_b())).abs() + FORCE_WEIGHT * (size_a + size_b)
}

fn command(s: &Sides, ia: usize, ib: usize) -> ValveCommand {
    let ((pa, at), (pb, bt)) = (s.codes_a[ia], s.codes_b[ib]);
    ValveCommand { pa, at, pb, bt }
}

/// The exhaustive search, brute force: eq 8 for every four codes (every A-side candidate
/// with every B-side candidate, visited in lexicographic order, so strict `<` keeps the
/// lowest index on ties).
fn brute_force_exhaustive(valve: &FourWayValve, m: &Measurements, f_ref: f64) -> ValveCommand {
    let s = sides(valve, m);
    let (mut best, mut arg) = (f64::INFINITY, (0, 0));
    for ia in 0..s.a.len() {
        for ib in 0..s.b.len() {
            let j = eq8(&s, f_ref, ia, ib);
            if j < best {
                (best, arg) = (j, (ia, ib));
            }
        }
    }
    command(&s, arg.0, arg.1)
}

/// The N_cand search, plainly: eq 7 for every side candidate, sorted by (cost, index), the
/// first `n` kept; then eq 8 over the kept pairs, lowest (A index, B index) on ties.
fn brute_force_n_cand(
    valve: &FourWayValve,
    m: &Measurements,
    f_ref: f64,
    n: usize,
) -> ValveCommand {
    let g = CylinderGeometry::paper();
    let s = sides(valve, m);
    let (pa_ref, pb_ref) = pressure_references(
        f_ref,
        m.supply_pressure,
        m.tank_pressure,
        g.area_a(),
        g.area_b(),
    );
    let keep = |side: &[(f64, f64)], p_ref: f64| {
        let mut idx: Vec<(f64, usize)> = side
            .iter()
            .enumerate()
            .map(|(j, &(p, size))| ((p_ref - p).abs() + PRESSURE_WEIGHT * size, j))
            .collect();
        idx.sort_by(|x, y| x.0.total_cmp(&y.0).then(x.1.cmp(&y.1)));
        idx.truncate(n);
        idx.into_iter().map(|(_, j)| j).collect::<Vec<_>>()
    };
    let (ka, kb) = (keep(&s.a, pa_ref), keep(&s.b, pb_ref));
    let (mut best, mut arg) = (f64::INFINITY, (usize::MAX, usize::MAX));
    for &ia in &ka {
        for &ib in &kb {
            let j = eq8(&s, f_ref, ia, ib);
            if j < best || (j == best && (ia, ib) < arg) {
                (best, arg) = (j, (ia, ib));
            }
        }
    }
    command(&s, arg.0, arg.1)
}

fn prepared(c: &dyn ForceControllerConfig, valve: &FourWayValve) -> Box<dyn ForceController> {
    let g = CylinderGeometry::paper();
    c.build(&ControlContext {
        geometry: &g,
        valve,
        sample_time: 4e-3,
    })
    .unwrap()
}

/// Checks, outside the timed loop, that `controller` chooses the run's command and the
/// reference's for every sample, then times one step per iteration, cycling through them.
fn bench_step(
    c: &mut Criterion,
    name: &str,
    mut controller: Box<dyn ForceController>,
    samples: &[ControlSample],
    reference: impl Fn(&Measurements, f64) -> ValveCommand,
) {
    benchkit::check_recorded(&mut *controller.clone(), samples)
        .unwrap_or_else(|e| panic!("{name}: {e}"));
    benchkit::check_choices(&mut *controller, samples, reference)
        .unwrap_or_else(|e| panic!("{name}: {e}"));
    let mut group = c.benchmark_group("force_controller");
    let mut step = benchkit::controller_steps(&mut *controller, samples);
    group.bench_function(name, |b| b.iter(&mut step));
    group.finish();
}

fn force_controller(c: &mut Criterion) {
    let equal = dh::valves::paper_equal_4x16();
    let binary = dh::valves::binary_4x4();

    let samples = benchkit::record(&presets::paper_tracking(250.0)).expect("the scenario runs");
    bench_step(
        c,
        "ncand6_equal_4x16",
        prepared(&NCandSearchConfig::paper(), &equal),
        &samples,
        |m, f| brute_force_n_cand(&equal, m, f, 6),
    );

    let samples = benchkit::record(&presets::binary_4x4(true)).expect("the scenario runs");
    bench_step(
        c,
        "exhaustive_binary_4x4",
        prepared(&ExhaustiveSearchConfig::paper(), &binary),
        &samples,
        |m, f| brute_force_exhaustive(&binary, m, f),
    );

    let samples = benchkit::record(&presets::binary_4x4(false)).expect("the scenario runs");
    bench_step(
        c,
        "ncand6_binary_4x4",
        prepared(&NCandSearchConfig::paper(), &binary),
        &samples,
        |m, f| brute_force_n_cand(&binary, m, f, 6),
    );
}

// What `criterion_group!` and `criterion_main!` expand to, without their undocumented
// public function.
fn main() {
    let mut c = Criterion::default().configure_from_args();
    force_controller(&mut c);
    c.final_summary();
}
