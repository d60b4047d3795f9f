//! Benchmark of the one-step estimator: Heun's predictions (eq 4) for the 289 openings of
//! one chamber side of the paper's 4 x 16 equal valve (17 inlet x 17 outlet openings).
//!
//! The bench cycles through the measurements of every control sample of a simulated
//! closed-loop run (recorded by `dh::benchkit::record`); before timing it checks, for every
//! sample, that the predictions equal the plain from-scratch eq 4 bit for bit.
//!
//! Run with `cargo bench --bench estimator` (add `-- --quick` for a fast look).

mod common;

use std::hint::black_box;

use common::side_predictions;
use criterion::Criterion;
use dh::benchkit;
use dh::controllers::Heun;
use dh::core::{
    build_tables, Chamber, ChamberStep, CylinderGeometry, Estimator, Measurements, SideCandidates,
};
use dh::presets;

fn chamber_step(g: &CylinderGeometry, chamber: Chamber, m: &Measurements) -> ChamberStep {
    ChamberStep::from_measurements(g.chamber(chamber), chamber, m, 4e-3, 1.5e9)
}

fn estimator(c: &mut Criterion) {
    let g = CylinderGeometry::paper();
    let t = build_tables(&dh::valves::paper_equal_4x16()).unwrap();
    let side_a = SideCandidates::build(Chamber::A, t.pa.clone(), t.at.clone()).unwrap();
    let side_b = SideCandidates::build(Chamber::B, t.pb.clone(), t.bt.clone()).unwrap();
    let samples = benchkit::record(&presets::paper_tracking(250.0)).expect("the scenario runs");
    let heun = Heun {};
    let mut group = c.benchmark_group("estimator");
    for (name, chamber, side, inlet, outlet) in [
        ("heun_289_side_a", Chamber::A, &side_a, &t.pa, &t.at),
        ("heun_289_side_b", Chamber::B, &side_b, &t.pb, &t.bt),
    ] {
        let steps: Vec<ChamberStep> = samples
            .iter()
            .map(|s| chamber_step(&g, chamber, &s.measurements))
            .collect();
        let mut out = vec![0.0; side.len()];
        assert_eq!(out.len(), 289);
        for (s, step) in samples.iter().zip(&steps) {
            heun.predict(step, side, &mut out);
            let reference = side_predictions(&g, chamber, inlet, outlet, &s.measurements);
            for (j, (&p, &(r, _))) in out.iter().zip(&reference).enumerate() {
                assert_eq!(
                    p.to_bits(),
                    r.to_bits(),
                    "{name}: candidate {j}: {p} vs {r}"
                );
            }
        }
        let mut k = 0;
        group.bench_function(name, |b| {
            b.iter(|| {
                let step = &steps[k];
                k = if k + 1 == steps.len() { 0 } else { k + 1 };
                heun.predict(black_box(step), side, &mut out);
                black_box(&out);
            })
        });
    }
    group.finish();
}

// What `criterion_group!` and `criterion_main!` expand to, without their undocumented
// public function.
fn main() {
    let mut c = Criterion::default().configure_from_args();
    estimator(&mut c);
    c.final_summary();
}
