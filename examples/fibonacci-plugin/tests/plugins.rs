//! The example's plug-ins through dh's public API: the switching-aware search with a zero
//! switching weight is dh's N_cand search, bit for bit; the Fibonacci valve's openings; the
//! scenario file runs; `dh-fib robust` analyses the PD loop.

use dh::controllers::NCandSearchConfig;
use dh::plugin::*;
use dh::presets;
use dh_example_fibonacci::{Fibonacci, PdPositionConfig, SwitchingNCandConfig};

/// Every control sample of a run: what the controller saw and its force reference.
#[derive(Default)]
struct Record(Vec<(Measurements, f64)>);

impl dh::core::RunObserver for Record {
    fn after_step(&mut self, m: &Measurements, f: f64, _command: &ValveCommand) {
        self.0.push((*m, f));
    }
}

fn samples(scenario: &dh::core::Scenario) -> Vec<(Measurements, f64)> {
    let mut record = Record::default();
    scenario.build().unwrap().run_observed(&mut record).unwrap();
    record.0
}

#[test]
fn zero_switch_weight_is_the_paper_search_bit_for_bit() {
    dh_example_fibonacci::link();
    for scenario in [presets::paper_tracking(250.0), presets::binary_4x4(false)] {
        let samples = samples(&scenario);
        let ctx = ControlContext {
            geometry: &scenario.cylinder,
            valve: &scenario.valve,
            sample_time: scenario.run.sample_time,
        };
        let mut ours = SwitchingNCandConfig {
            n_cand: 6,
            switch_weight: 0.0,
            search: SearchSettings::paper(),
        }
        .build(&ctx)
        .unwrap();
        let mut paper = NCandSearchConfig::paper().build(&ctx).unwrap();
        let (mut a, mut b) = (ValveCommand::default(), ValveCommand::default());
        for (k, (m, f)) in samples.iter().enumerate() {
            ours.step(m, *f, &mut a);
            paper.step(m, *f, &mut b);
            assert_eq!(a, b, "{}: sample {k}", scenario.name);
            assert_eq!(ours.prediction(), paper.prediction(), "sample {k}");
        }
    }
}

#[test]
fn a_switching_weight_switches_less() {
    let scenario = presets::paper_tracking(250.0);
    let samples = samples(&scenario);
    let ctx = ControlContext {
        geometry: &scenario.cylinder,
        valve: &scenario.valve,
        sample_time: scenario.run.sample_time,
    };
    let switches = |w: f64| {
        let mut c = SwitchingNCandConfig {
            n_cand: 6,
            switch_weight: w,
            search: SearchSettings::paper(),
        }
        .build(&ctx)
        .unwrap();
        let (mut prev, mut cmd, mut n) = (ValveCommand::default(), ValveCommand::default(), 0);
        for (m, f) in &samples {
            c.step(m, *f, &mut cmd);
            n += (cmd.pa ^ prev.pa).count_ones()
                + (cmd.at ^ prev.at).count_ones()
                + (cmd.pb ^ prev.pb).count_ones()
                + (cmd.bt ^ prev.bt).count_ones();
            prev = cmd;
        }
        n
    };
    assert!(switches(50.0) < switches(0.0));
}

#[test]
fn every_fibonacci_capacity_is_offered_once_with_the_fewest_valves() {
    let v = Fibonacci {
        count: 5,
        unit: dh::valves::ValveSpec::paper(),
    };
    let table = DfcuTable::build(&v).unwrap();
    assert_eq!(table.len(), 20);
    for (j, &code) in table.codes.iter().enumerate() {
        assert_eq!(table.sizes[j], j as f64, "code {code:#b}");
    }
    // 3 is one valve of 3, not 1 + 2.
    assert_eq!(table.codes[3], 0b100);
    let e = DfcuTable::build(&Fibonacci { count: 0, ..v })
        .unwrap_err()
        .within("valve.pa");
    assert_eq!(e.field(), Some("valve.pa.count"));
}

#[test]
fn the_scenario_file_runs_with_the_plug_ins() {
    dh_example_fibonacci::link();
    let text = include_str!("../scenarios/fibonacci-250kg.toml");
    let mut scenario: dh::core::Scenario = toml::from_str(text).unwrap();
    scenario.run.duration = Some(1.5);
    let trace = scenario.simulate().unwrap();
    let max_error = trace
        .rows
        .iter()
        .map(|r| (r.reference - r.state.position).abs())
        .fold(0.0, f64::max);
    // It tracks: the 120 mm move is followed within a few millimetres.
    assert!(max_error < 5e-3, "{max_error}");
}

/// Runs `dh-fib COMMAND <the example's scenario> ARGS --out DIR` into a fresh directory
/// named after `name` and asserts it succeeds; returns the directory.
fn dh_fib(name: &str, command: &str, args: &[&str]) -> std::path::PathBuf {
    let out = std::env::temp_dir().join(format!("dh-fib-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&out);
    let scenario = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/scenarios/fibonacci-250kg.toml"
    );
    let status = std::process::Command::new(env!("CARGO_BIN_EXE_dh-fib"))
        .args(["-q", command, scenario])
        .args(args)
        .arg("--out")
        .arg(&out)
        .status()
        .unwrap();
    assert!(status.success(), "dh-fib {command} {args:?}");
    out
}

#[test]
fn dh_fib_simulates_the_scenario_file_and_reports_the_plug_ins() {
    let out = dh_fib(
        "test",
        "simulate",
        &["--set", "run.duration=1.2", "--no-plots"],
    );
    // The tags and the controller's own counter, in `diagnostics.<slot>`.
    let text = std::fs::read_to_string(out.join("summary.json")).unwrap();
    for tag in [
        "fib_switching_n_cand",
        "fib_pd_position",
        "choices_changed_by_switching",
    ] {
        assert!(text.contains(tag), "{tag} not in summary.json");
    }
    assert!(out.join("trace.csv").exists());
    std::fs::remove_dir_all(&out).unwrap();
}

/// `dh-fib robust` analyses the PD loop's linear model: K_Pvel = kd, Kp = kp / kd.
#[test]
fn dh_fib_analyses_the_pd_loop() {
    // A small uncertainty grid, for speed: the 16 corners.
    let grid: Vec<&str> = "--set mass_points=2 --set tau_points=2 --set delay_points=2"
        .split(' ')
        .collect();
    let out = dh_fib("robust", "robust", &grid);
    let text = std::fs::read_to_string(out.join("robust_config.toml")).unwrap();
    let config: toml::Table = toml::from_str(&text).unwrap();
    let pd = PdPositionConfig::default();
    assert_eq!(config["velocity_gain"].as_float(), Some(pd.kd));
    let pid = config["position_pid"].as_table().unwrap();
    assert_eq!(pid["kp"].as_float(), Some(pd.kp / pd.kd));
    assert_eq!(pid["ki"].as_float(), Some(0.0));
    std::fs::remove_dir_all(&out).unwrap();
}

/// The bench kit on a scenario FILE, loaded as `dh` loads it (`dh_cli::scenario::load`:
/// a path or a built-in name, `--set` overrides, validated): the fragment of
/// docs/testing.md's bench-kit section, compiled here since `dh` itself does not depend on
/// `dh-cli`; and a built-in with `known` faults, set as `dh --set` / `--fault` would.
#[test]
fn the_bench_kit_replays_a_scenario_file() {
    dh_example_fibonacci::link();
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/scenarios/fibonacci-250kg.toml"
    );
    for (name_or_path, sets) in [
        (path, &["run.duration=0.4"][..]),
        (
            "paper-250kg",
            &["run.duration=0.4", "fault_handling.mode=known"][..],
        ),
    ] {
        let mut scenario = dh_cli::scenario::load(name_or_path, sets)
            .unwrap_or_else(|e| panic!("{e:#}"))
            .scenario;
        if name_or_path == "paper-250kg" {
            scenario.faults = vec![dh::core::ValveFault::parse("pa:1:stuck_closed@0.1").unwrap()];
        }
        let samples = dh::benchkit::record(&scenario).unwrap();
        assert_eq!(samples.len(), 101);
        let mut controller = dh::benchkit::controller(&scenario).unwrap();
        dh::benchkit::check_recorded(&mut *controller.clone(), &samples)
            .unwrap_or_else(|e| panic!("{name_or_path}: {e}"));
        let mut step = dh::benchkit::controller_steps(&mut *controller, &samples);
        step();
    }
}
