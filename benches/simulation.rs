//! Benchmark of a whole closed-loop run: the paper's 4-s position tracking with 250 kg
//! (`dh::presets::paper_tracking(250.0)`: N_cand = 6 with Heun, the 4 x 16 equal valve,
//! the cylinder plant with RK4 at 25 us and valve dynamics, the PID position loop), built
//! and simulated once per iteration.
//!
//! Before timing, the bench checks that the run reproduces the paper's tracking error
//! (0.52 mm, within 30 %, the acceptance test's tolerance). The timed closure is the bench
//! kit's (`dh::benchkit::scenario_runs`), and the checked run is its first call.
//!
//! `paper_tracking_250kg_4s_fast` is the same run with the opt-in fast flow law
//! (`plant.flow_law = "fast"`, [`dh::core::FastPower`]); before timing, the bench checks
//! that its trace is within 1e-12 m of the exact run's positions, with the same valve
//! codes at every row.
//!
//! Run with `cargo bench --bench simulation` (add `-- --quick` for a fast look).
//! Budget: real time, 4 s.

use std::time::Duration;

use criterion::Criterion;
use dh::benchkit;
use dh::core::{FlowLaw, Metrics};
use dh::plants::CylinderConfig;
use dh::presets;

fn simulation(c: &mut Criterion) {
    let scenario = presets::paper_tracking(250.0);
    let mut run = benchkit::scenario_runs(&scenario).expect("the scenario builds");
    let trace = run();
    let metrics = Metrics::of(&trace);
    let error = metrics.max_position_error_m.unwrap();
    eprintln!(
        "paper_tracking(250): max position error {:.4} mm (paper 0.52 mm), {} rows",
        error * 1e3,
        trace.rows.len()
    );
    assert!((error - 0.52e-3).abs() <= 0.3 * 0.52e-3, "{error}");
    let mut group = c.benchmark_group("simulation");
    group.sample_size(10);
    group.measurement_time(Duration::from_secs(10));
    group.bench_function("paper_tracking_250kg_4s", |b| b.iter(&mut run));
    let mut fast = presets::paper_tracking(250.0);
    fast.plant = Box::new(CylinderConfig {
        flow_law: FlowLaw::Fast,
        ..CylinderConfig::paper(250.0)
    });
    let mut run_fast = benchkit::scenario_runs(&fast).expect("the fast scenario builds");
    let fast_trace = run_fast();
    let deviation = trace
        .rows
        .iter()
        .zip(&fast_trace.rows)
        .map(|(e, f)| {
            assert_eq!(e.command, f.command, "the same valve codes at {} s", e.time);
            (e.state.position - f.state.position).abs()
        })
        .fold(0.0, f64::max);
    eprintln!("fast flow law: largest position deviation from the exact run {deviation:e} m");
    assert!(deviation <= 1e-12, "{deviation}");
    group.bench_function("paper_tracking_250kg_4s_fast", |b| b.iter(&mut run_fast));
    group.finish();
}

// What `criterion_group!` and `criterion_main!` expand to, without their undocumented
// public function.
fn main() {
    let mut c = Criterion::default().configure_from_args();
    simulation(&mut c);
    c.final_summary();
}
