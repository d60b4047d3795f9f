//! The switching-aware search against dh's N_cand search on the control samples of the
//! paper's 250 kg run, with dh's bench kit: the samples are recorded once, both controllers
//! are checked first (with a zero weight the switching search must choose exactly what the
//! run's N_cand search chose), then each step is timed.
//!
//! `cargo bench -p dh-example-fibonacci --bench switching`

use criterion::Criterion;
use dh::benchkit;
use dh::plugin::*;
use dh::presets;
use dh_example_fibonacci::SwitchingNCandConfig;

fn main() {
    let mut c = Criterion::default().configure_from_args();
    let scenario = presets::paper_tracking(250.0);
    let samples = benchkit::record(&scenario).expect("the paper's scenario runs");
    let ctx = ControlContext {
        geometry: &scenario.cylinder,
        valve: &scenario.valve,
        sample_time: scenario.run.sample_time,
    };
    let config = |w: f64| SwitchingNCandConfig {
        n_cand: 6,
        switch_weight: w,
        search: SearchSettings::paper(),
    };
    let mut group = c.benchmark_group("switching");
    for (name, weight) in [
        ("zero_weight_equal_4x16", 0.0),
        ("weight_10_equal_4x16", 10.0),
    ] {
        let mut controller = config(weight).build(&ctx).unwrap();
        if weight == 0.0 {
            benchkit::check_recorded(controller.as_mut(), &samples)
                .expect("a zero weight is the paper's search");
        }
        let mut step = benchkit::controller_steps(controller.as_mut(), &samples);
        group.bench_function(name, |b| b.iter(&mut step));
    }
    let mut paper = benchkit::controller(&scenario).unwrap();
    let mut step = benchkit::controller_steps(paper.as_mut(), &samples);
    group.bench_function("n_cand_search_equal_4x16", |b| b.iter(&mut step));
    group.finish();
    c.final_summary();
}
