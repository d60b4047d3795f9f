//! The bench kit: recorded samples are what the controller saw, for any `trace_every`;
//! replays and checks agree with the run, also with known faults and wear levelling;
//! mismatches name the sample.

use dh::benchkit::{self, ControlSample, Expected};
use dh::core::{
    ControlContext, FaultKind, FaultMode, ForceController, Measurements, Path, ValveCommand,
    ValveFault,
};
use dh::presets;

/// A short force-control run: 0.2 s, 51 control samples.
fn short_run() -> dh::core::Scenario {
    let mut s = presets::paper_force(700e6, 150.0, 0.2);
    s.run.duration = Some(0.2);
    s
}

#[test]
fn records_what_the_controller_saw_at_every_control_sample() {
    let scenario = short_run();
    let samples = benchkit::record(&scenario).unwrap();
    assert_eq!(samples.len(), 51);
    // Every sensor sample is in the trace; every fourth is a control sample.
    let trace = scenario.simulate().unwrap();
    let rows: Vec<_> = trace.rows.iter().step_by(4).collect();
    assert_eq!(rows.len(), samples.len());
    for (s, r) in samples.iter().zip(rows) {
        assert_eq!(s.measurements, r.measurements());
        assert_eq!(s.force_reference, r.force_reference);
        assert_eq!(s.command, r.command);
    }
    // The trace's thinning does not change what is recorded.
    let mut thinned = scenario.clone();
    thinned.run.trace_every = 7;
    assert_eq!(benchkit::record(&thinned).unwrap(), samples);
}

#[test]
fn a_fresh_controller_replays_the_run() {
    let scenario = short_run();
    let samples = benchkit::record(&scenario).unwrap();
    let mut controller = benchkit::controller(&scenario).unwrap();
    let commands = benchkit::replay(&mut *controller.clone(), &samples);
    let recorded: Vec<ValveCommand> = samples.iter().map(|s| s.command).collect();
    assert_eq!(commands, recorded);
    benchkit::check_recorded(&mut *controller.clone(), &samples).unwrap();
    benchkit::check_choices(&mut *controller, &samples, {
        let mut k = 0;
        move |_, _| {
            k += 1;
            recorded[k - 1]
        }
    })
    .unwrap();
}

#[test]
fn a_mismatch_names_the_sample() {
    let scenario = short_run();
    let mut samples: Vec<ControlSample> = benchkit::record(&scenario).unwrap();
    let mut controller = benchkit::controller(&scenario).unwrap();
    samples[9].command.pa ^= 1;
    let e = benchkit::check_recorded(&mut *controller.clone(), &samples).unwrap_err();
    assert_eq!((e.index, e.source), (9, Expected::Recorded));
    assert_eq!(e.time, samples[9].measurements.time);
    assert_eq!(e.expected, samples[9].command);
    let text = e.to_string();
    assert!(text.starts_with("sample 9 at t = 0.036"), "{text}");
    assert!(text.contains("the recorded run chose"), "{text}");
    let closed =
        benchkit::check_choices(&mut *controller, &samples, |_, _| ValveCommand::default())
            .unwrap_err();
    assert_eq!(closed.source, Expected::Reference);
    assert!(closed.chosen != ValveCommand::default());
}

/// A controller that notes the time of every sample it is stepped on.
#[derive(Debug, Clone, Default)]
struct Notes {
    times: Vec<f64>,
}

impl ForceController for Notes {
    fn step(&mut self, m: &Measurements, _f: f64, command: &mut ValveCommand) {
        self.times.push(m.time);
        command.pa = self.times.len() as u64;
    }
}

#[test]
fn the_timed_closures_cycle_through_the_samples_and_run_the_scenario() {
    let scenario = short_run();
    let samples = benchkit::record(&scenario).unwrap();
    let mut notes = Notes::default();
    let mut step = benchkit::controller_steps(&mut notes, &samples[..3]);
    for _ in 0..7 {
        step();
    }
    drop(step);
    let t: Vec<f64> = [0, 1, 2, 0, 1, 2, 0]
        .map(|k| samples[k].measurements.time)
        .to_vec();
    assert_eq!(notes.times, t);
    let mut run = benchkit::scenario_runs(&scenario).unwrap();
    assert_eq!(run().rows.len(), 201);
    let mut bad = scenario.clone();
    bad.run.trace_every = 0;
    assert!(benchkit::scenario_runs(&bad).is_err());
    assert!(benchkit::record(&bad).is_err());
}

#[test]
fn every_built_in_force_controller_replays_its_run() {
    // Both searches, each on the valve it is benchmarked on, and the N_cand search with
    // every estimator: a fresh controller makes the recorded run's choices, bit for bit.
    let mut cases = vec![presets::binary_4x4(true), presets::binary_4x4(false)];
    for estimator in ["euler", "heun", "rk4"] {
        let mut s = presets::paper_tracking(250.0);
        let text = format!("type = \"n_cand_search\"\n[estimator]\ntype = \"{estimator}\"\n");
        s.controller = toml::from_str(&text).unwrap();
        cases.push(s);
    }
    for mut s in cases {
        s.run.duration = Some(0.6);
        let samples = benchkit::record(&s).unwrap();
        assert_eq!(samples.len(), 151);
        let mut controller = benchkit::controller(&s).unwrap();
        benchkit::check_recorded(&mut *controller, &samples)
            .unwrap_or_else(|e| panic!("{}: {e}", s.name));
    }
}

/// The paper's 250-kg tracking run, 0.8 s, with faults at a sample instant (0 s, 0.3 s),
/// inside a sensor period (0.2505 s) and at two instants between the same two control
/// samples (0.301 s, 0.3025 s).
fn faulty_run(mode: FaultMode) -> dh::core::Scenario {
    let mut s = presets::paper_tracking(250.0);
    s.run.duration = Some(0.8);
    s.faults = vec![
        ValveFault::new(Path::PA, 0, FaultKind::StuckClosed, 0.0),
        ValveFault::new(Path::BT, 2, FaultKind::StuckOpen, 0.2505),
        ValveFault::new(Path::AT, 1, FaultKind::Degraded, 0.3),
        ValveFault::new(Path::PB, 5, FaultKind::StuckClosed, 0.301),
        ValveFault::new(Path::PA, 4, FaultKind::Slow, 0.3025),
    ];
    s.fault_handling.mode = mode;
    s
}

/// The scenario's force controller as a plain build, told nothing.
fn untold(s: &dh::core::Scenario) -> Box<dyn ForceController> {
    let ctx = ControlContext {
        geometry: &s.cylinder,
        valve: &s.valve,
        sample_time: s.run.sample_time,
    };
    s.controller.build(&ctx).unwrap()
}

#[test]
fn a_run_with_known_faults_replays_bit_for_bit() {
    let s = faulty_run(FaultMode::Known);
    let samples = benchkit::record(&s).unwrap();
    assert_eq!(samples.len(), 201);
    let controller = benchkit::controller(&s).unwrap();
    benchkit::check_recorded(&mut *controller.clone(), &samples).unwrap_or_else(|e| panic!("{e}"));
    let commands = benchkit::replay(&mut *controller.clone(), &samples);
    assert!(
        commands.iter().all(|c| c.pa & 1 == 0),
        "PA valve 0 is stuck"
    );
    // A controller told nothing (what the kit gave before) chooses otherwise.
    // (At sample 63, 0.252 s, it chose pa=3 where the run chose pa=6, valve 0 replaced.)
    assert!(benchkit::check_recorded(&mut *untold(&s), &samples).is_err());
    // The same faults under `none`: the controller is told nothing, and replays too.
    let s = faulty_run(FaultMode::None);
    let samples = benchkit::record(&s).unwrap();
    benchkit::check_recorded(&mut *benchkit::controller(&s).unwrap(), &samples)
        .unwrap_or_else(|e| panic!("{e}"));
}

#[test]
fn the_exhaustive_search_replays_a_run_with_known_faults() {
    let mut s = faulty_run(FaultMode::Known);
    s.run.duration = Some(0.4);
    s.controller = toml::from_str("type = \"exhaustive_search\"").unwrap();
    let samples = benchkit::record(&s).unwrap();
    benchkit::check_recorded(&mut *benchkit::controller(&s).unwrap(), &samples)
        .unwrap_or_else(|e| panic!("{e}"));
}

#[test]
fn a_run_with_wear_levelling_replays_bit_for_bit() {
    for (mode, faults) in [(FaultMode::None, false), (FaultMode::Known, true)] {
        let mut s = faulty_run(mode);
        if !faults {
            s.faults.clear();
        }
        s.fault_handling.wear_levelling = Some(true);
        let samples = benchkit::record(&s).unwrap();
        let mut controller = benchkit::controller(&s).unwrap();
        benchkit::check_recorded(&mut *controller, &samples)
            .unwrap_or_else(|e| panic!("{mode:?}: {e}"));
        assert!(
            benchkit::check_recorded(&mut *untold(&s), &samples).is_err(),
            "{mode:?}: the valves circulate"
        );
    }
}

#[test]
fn a_run_under_identify_is_refused_naming_the_mode() {
    let s = faulty_run(FaultMode::Identify);
    let e = benchkit::controller(&s).unwrap_err();
    assert_eq!(e.field(), Some("fault_handling.mode"));
    assert!(e.to_string().contains("cannot replay `identify`"), "{e}");
}
