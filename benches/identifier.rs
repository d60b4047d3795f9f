//! Benchmark of the flow-balance fault identifier (`fault_handling.mode = "identify"`) on
//! the paper's 4 x 16 equal valve, for both fits (`l1`, the default, and `greedy`): its
//! observation of one sensor sample (1 ms: the valve flows between the modelled break
//! points and the running sums, with the periodic solve every 5 rows amortised), and the
//! periodic solve alone.
//!
//! The samples are those of a simulated `identify` run of `paper_tracking(250)` with valve
//! PA 3 stuck closed at 0.5 s; before timing, the bench replays them through a fresh
//! identifier and checks that it finds that valve.
//!
//! Run with `cargo bench --bench identifier` (add `-- --quick` for a fast look).

use std::hint::black_box;

use criterion::{BatchSize, Criterion};
use dh::controllers::{identify::Fit, FlowBalanceConfig};
use dh::core::{
    FaultIdentifier, FaultKind, FaultMode, IdentifierContext, Measurements, Path, ValveCommand,
    ValveFault,
};
use dh::presets;

fn identifier(c: &mut Criterion) {
    let mut scenario = presets::paper_tracking(250.0);
    scenario.fault_handling.mode = FaultMode::Identify;
    scenario.faults = vec![ValveFault::new(Path::PA, 3, FaultKind::StuckClosed, 0.5)];
    let trace = scenario.simulate().expect("the scenario runs");
    let samples: Vec<(Measurements, ValveCommand)> = trace
        .rows
        .iter()
        .map(|r| {
            let m = Measurements {
                time: r.time,
                position: r.measured_position,
                velocity: r.estimated_velocity,
                pressure_a: r.measured_pressure_a,
                pressure_b: r.measured_pressure_b,
                supply_pressure: r.supply_pressure,
                tank_pressure: r.tank_pressure,
            };
            (m, r.command)
        })
        .collect();
    let ctx = IdentifierContext {
        geometry: &scenario.cylinder,
        valve: &scenario.valve,
        sample_time: 4e-3,
        sensor_period: 1e-3,
        wear_levelling: true,
    };
    let mut group = c.benchmark_group("identifier");
    for (suffix, fit) in [("", Fit::L1), ("_greedy", Fit::Greedy)] {
        let config = FlowBalanceConfig {
            fit,
            ..Default::default()
        };
        bench_fit(&mut group, suffix, &config, &ctx, &samples);
    }
    group.finish();
}

/// The two benchmarks of one fit, after checking that it finds the run's fault.
fn bench_fit(
    group: &mut criterion::BenchmarkGroup<'_, criterion::measurement::WallTime>,
    suffix: &str,
    config: &FlowBalanceConfig,
    ctx: &IdentifierContext<'_>,
    samples: &[(Measurements, ValveCommand)],
) {
    let fresh = config.build_identifier(ctx).expect("the identifier builds");
    let mut replay = fresh.clone();
    for (m, cmd) in samples {
        replay.observe(m, cmd);
    }
    let found = replay.identified();
    eprintln!(
        "{config:?}: identified {found:?} over {} samples",
        samples.len()
    );
    assert!(
        found
            .iter()
            .any(|f| f.path == Path::PA && f.valve == 3 && f.kind == FaultKind::StuckClosed),
        "{found:?}"
    );
    // One sample at a time, cycling through the run (restarting from a fresh identifier).
    let mut running = fresh.clone();
    let mut k = 0;
    group.bench_function(format!("observe_equal_4x16{suffix}"), |b| {
        b.iter(|| {
            if k == samples.len() {
                k = 0;
                running = fresh.clone();
            }
            let (m, cmd) = &samples[k];
            running.observe(black_box(m), cmd);
            k += 1;
        })
    });
    // The solve alone, on the sums of the run's first second.
    let mut warm = fresh.clone();
    for (m, cmd) in samples.iter().take(1000) {
        warm.observe(m, cmd);
    }
    group.bench_function(format!("solve_equal_4x16{suffix}"), |b| {
        b.iter_batched_ref(
            || warm.clone(),
            |id| id.solve(black_box(1.0)),
            BatchSize::SmallInput,
        )
    });
}

// What `criterion_group!` and `criterion_main!` expand to, without their undocumented
// public function.
fn main() {
    let mut c = Criterion::default().configure_from_args();
    identifier(&mut c);
    c.final_summary();
}
