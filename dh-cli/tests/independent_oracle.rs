//! The independent oracle (`tests/independent/`, docs/testing.md): a re-implementation of
//! the cylinder plant in Python, written from dh's docs alone, replays the valve codes of
//! a `dh simulate` trace open loop from dh's initial state and compares every trace
//! column, the energy terms, `friction_sticks` and `integration_steps`; `ctrlcheck.py`
//! recomputes the controller's eq 6 references and eq 4 predictions from the trace;
//! `choicecheck.py` recomputes the force controller's choice (eq 7 and 8 with their ties,
//! the exhaustive search, the switching penalty, `fault_handling = "known"`, wear
//! levelling) at every controller sample and compares it with the trace's codes;
//! `loopcheck.py` recomputes the trajectory, the velocity estimate and the outer loop's
//! force reference at every sample and checks that its deliberate misreadings fail.
//!
//! Each case runs `dh` on one of the oracle's scenarios (far from the paper, shortened)
//! and then `python3 tests/independent/replay.py`, `ctrlcheck.py`, `choicecheck.py` and
//! `loopcheck.py` on its output. The
//! test fails, never skips, without `python3` (3.11 or later: `tomllib`); `.ci/run`
//! installs it.

use std::path::{Path, PathBuf};
use std::process::Command;

use serde_json::Value;

mod common;
use common::dh;

/// Largest difference of a trace column, relative to its scale (position: the stroke;
/// velocity: 1 m/s; pressures: supply - tank; force: that span times `A_A`; openings: 1).
/// The two implementations agree to about 1e-13; a misread equation is 1e-6 or more.
const TRACE_TOLERANCE: f64 = 1e-9;
/// Largest difference of an energy term (J) relative to the supply energy, and of the
/// efficiency (absolute).
const ENERGY_TOLERANCE: f64 = 1e-9;
/// Largest difference of a controller column relative to the supply pressure (force: times
/// `A_A`).
const CONTROLLER_TOLERANCE: f64 = 1e-9;

/// Largest difference of a loopcheck.py column (the trajectory's value and rate, the
/// velocity estimate, the force reference at and between controller samples) relative to
/// its scale (positions: the stroke; velocities: 1 m/s; forces: (pS - pT) A_A; force
/// rates: that over Ts). Measured: at most 1.1e-14; a misreading is 1e-4 or more.
const LOOP_TOLERANCE: f64 = 1e-9;

/// A choice that differs from the oracle's but whose cost, in the oracle's arithmetic, is
/// within rounding of the least (`near_ties`, choicecheck.py) is allowed on at most this
/// share of a run's controller samples; none has been seen. A real disagreement
/// (`mismatches`) is never allowed.
const NEAR_TIE_SHARE: f64 = 0.01;

/// The repository's root (the Python lives in `tests/independent/` there).
fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .expect("dh-cli is in the workspace")
        .to_path_buf()
}

/// Runs `python3 tests/independent/SCRIPT ARGS` and returns its `ORACLE {json}` line.
fn oracle(script: &str, args: &[&str]) -> Value {
    last_line(script, args, "ORACLE ")
}

/// Runs `python3 tests/independent/SCRIPT ARGS` and returns its line `TAG{json}`.
fn last_line(script: &str, args: &[&str], tag: &str) -> Value {
    let path = root().join("tests/independent").join(script);
    let out = Command::new("python3")
        .arg(&path)
        .args(args)
        // The binary of the test profile: `compare` may call it a debug build.
        .env("AUDIT_DEBUG_BUILD", "any")
        // No __pycache__ in the source tree.
        .env("PYTHONDONTWRITEBYTECODE", "1")
        .output()
        .unwrap_or_else(|e| {
            panic!(
                "the independent oracle needs python3 (3.11 or later) on PATH, and running \
                 it failed: {e}. Install it (Debian/Ubuntu: `apt-get install python3`; \
                 .ci/run does) and run the test again."
            )
        });
    let stdout = String::from_utf8_lossy(&out.stdout);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        out.status.success(),
        "python3 {} {args:?} failed ({}):\n{stdout}\n{stderr}",
        path.display(),
        out.status
    );
    let line = stdout
        .lines()
        .find_map(|l| l.strip_prefix(tag))
        .unwrap_or_else(|| panic!("no {tag}line from {script}:\n{stdout}\n{stderr}"));
    serde_json::from_str(line).unwrap_or_else(|e| panic!("{script}'s ORACLE line: {e}: {line}"))
}

/// The object `v[key]` as (name, number) pairs.
fn numbers<'a>(v: &'a Value, key: &str) -> Vec<(&'a str, f64)> {
    v[key]
        .as_object()
        .unwrap_or_else(|| panic!("no object `{key}` in {v}"))
        .iter()
        .map(|(k, x)| {
            let x = x
                .as_f64()
                .unwrap_or_else(|| panic!("`{key}.{k}` is not a number: {x}"));
            (k.as_str(), x)
        })
        .collect()
}

/// The pair `[mine, dh's]` of `v[key]`, both integers.
fn counts(v: &Value, key: &str) -> (u64, u64) {
    let pair = v[key]
        .as_array()
        .unwrap_or_else(|| panic!("no pair `{key}` in {v}"));
    let n = |x: &Value| {
        let f = x.as_f64().unwrap_or_else(|| panic!("`{key}`: {x}"));
        assert!(f >= 0.0 && f.fract() == 0.0, "`{key}` not a count: {f}");
        f as u64
    };
    (n(&pair[0]), n(&pair[1]))
}

/// Simulates `scenario` with `sets` (`--set` overrides) and checks the oracle's agreement.
/// `stepwise`: the replay re-seeds dh's state at every row (a chaotic run). `covers` names
/// a `coverage` entry of the replay that must be positive: what the case is there for.
/// Returns the replay's result for further checks.
fn check(scenario: &str, sets: &[&str], stepwise: bool, covers: &[&str]) -> Value {
    let dir = tempfile::tempdir().unwrap();
    let out = simulate_into(dir.path(), scenario, sets);
    let out_s = out.to_str().unwrap();
    let mut replay_args = vec![out_s];
    if stepwise {
        replay_args.push("--stepwise");
    }
    let r = oracle("replay.py", &replay_args);
    let c = oracle("ctrlcheck.py", &[out_s]);
    assert_choices_agree(scenario, sets, &oracle("choicecheck.py", &[out_s]));
    assert_loop_agrees(scenario, sets, &oracle("loopcheck.py", &[out_s]), &[]);
    for (column, d) in numbers(&r, "trace") {
        assert!(
            d <= TRACE_TOLERANCE,
            "{scenario}: trace column {column} differs by {d:e} of its scale"
        );
    }
    let energy = numbers(&r, "energy");
    assert!(energy.len() >= 13, "{scenario}: energy terms {energy:?}");
    for (term, d) in energy {
        assert!(
            d <= ENERGY_TOLERANCE,
            "{scenario}: energy {term} differs by {d:e} of the supply energy"
        );
    }
    for (column, d) in numbers(&c, "controller") {
        assert!(
            d <= CONTROLLER_TOLERANCE,
            "{scenario}: controller column {column} differs by {d:e}"
        );
    }
    for key in ["friction_sticks", "integration_steps"] {
        let (mine, theirs) = counts(&r, key);
        assert_eq!(mine, theirs, "{scenario}: {key} (oracle, dh)");
    }
    assert_eq!(r["metric_mismatches"], 0, "{scenario}: summary metrics");
    let max = |v: &Value, key: &str| numbers(v, key).iter().fold(0.0, |m: f64, x| m.max(x.1));
    eprintln!(
        "{scenario} {sets:?}: largest difference: trace {:.1e}, energy {:.1e}, controller \
         {:.1e}; friction_sticks {:?}, integration_steps {:?}; {}",
        max(&r, "trace"),
        max(&r, "energy"),
        max(&c, "controller"),
        counts(&r, "friction_sticks"),
        counts(&r, "integration_steps"),
        r["coverage"]
    );
    for key in ["code_changes", "rows_moving"].iter().chain(covers) {
        let n = r["coverage"][key].as_f64().unwrap_or(0.0);
        assert!(
            n > 0.0,
            "{scenario} no longer exercises {key}: {}",
            r["coverage"]
        );
    }
    r
}

/// Asserts that choicecheck.py's `ORACLE` line `v` reports every controller sample's
/// choice as dh's (near ties within [`NEAR_TIE_SHARE`]) and returns its `choice` object.
fn assert_choices_agree<'a>(scenario: &str, sets: &[&str], v: &'a Value) -> &'a Value {
    let ch = &v["choice"];
    let n = |key: &str| {
        ch[key]
            .as_u64()
            .unwrap_or_else(|| panic!("choicecheck.py: no count `{key}` in {ch}"))
    };
    let samples = n("samples");
    assert!(
        samples > 0,
        "{scenario} {sets:?}: no controller sample compared"
    );
    assert_eq!(
        n("mismatches"),
        0,
        "{scenario} {sets:?}: dh's choice differs from the documented one (first: {})",
        ch["first_mismatch"]
    );
    assert!(
        n("near_ties") as f64 <= NEAR_TIE_SHARE * samples as f64,
        "{scenario} {sets:?}: {} near ties in {samples} samples",
        n("near_ties")
    );
    assert_eq!(n("matches") + n("near_ties"), samples, "{ch}");
    assert_eq!(n("duplicates_chosen"), 0, "{scenario} {sets:?}: {ch}");
    eprintln!("{scenario} {sets:?}: choice {ch}");
    ch
}

/// Asserts that loopcheck.py's `ORACLE` line `v` has every column within
/// [`LOOP_TOLERANCE`] at every sample it compared, that it compared the force reference at
/// some controller sample, and that each `covers` entry of its `coverage` is positive (or,
/// for `"!name"`, zero). Returns the `columns` object.
fn assert_loop_agrees<'a>(
    scenario: &str,
    sets: &[&str],
    v: &'a Value,
    covers: &[&str],
) -> &'a Value {
    let cols = v["columns"]
        .as_object()
        .unwrap_or_else(|| panic!("loopcheck.py: no columns in {v}"));
    for (name, c) in cols {
        let over = c["over"].as_u64().unwrap_or(u64::MAX);
        let max = c["max_rel"].as_f64().unwrap_or(f64::INFINITY);
        assert!(
            over == 0 && max <= LOOP_TOLERANCE,
            "{scenario} {sets:?}: {name} differs from the documented reading at {over} of {} \
             samples (largest {max:e} of its scale; first: time, oracle, dh: {})",
            c["samples"],
            c["first"]
        );
    }
    let samples = cols["force_reference_n"]["samples"].as_u64().unwrap_or(0);
    assert!(
        samples > 0,
        "{scenario} {sets:?}: no controller sample: {v}"
    );
    for key in covers {
        let (key, want_zero) = match key.strip_prefix('!') {
            Some(k) => (k, true),
            None => (*key, false),
        };
        let n = v["coverage"][key].as_u64().unwrap_or(0);
        assert!(
            (n == 0) == want_zero,
            "{scenario} {sets:?}: coverage {key} = {n}: {}",
            v["coverage"]
        );
    }
    eprintln!(
        "{scenario} {sets:?}: loop columns {}; {}",
        cols.iter()
            .map(|(n, c)| format!(
                "{n} {}/{:.1e}",
                c["samples"],
                c["max_rel"].as_f64().unwrap_or(0.0)
            ))
            .collect::<Vec<_>>()
            .join(", "),
        v["coverage"]
    );
    &v["columns"]
}

/// Simulates `scenario` with `sets` (`--set` overrides, or `--fault F` for a fault) into
/// `dir`, asserts that it succeeded and returns the output folder.
fn simulate_into(dir: &Path, scenario: &str, sets: &[&str]) -> PathBuf {
    let out = dir.join("run");
    let out_s = out.to_str().unwrap();
    let mut args = vec!["-q", "simulate", scenario, "--out", out_s, "--no-plots"];
    for s in sets {
        match s.strip_prefix("--fault ") {
            Some(fault) => args.extend(["--fault", fault]),
            None => args.extend(["--set", s]),
        }
    }
    let run = dh(&root(), &args);
    assert!(
        run.status.success(),
        "dh {args:?}: {}",
        String::from_utf8_lossy(&run.stderr)
    );
    out
}

/// Simulates `scenario` with `sets` and checks, with loopcheck.py alone, the trajectory,
/// the velocity estimate and the force reference at every sample; `covers` as in
/// [`assert_loop_agrees`].
fn outer(scenario: &str, sets: &[&str], covers: &[&str]) {
    let dir = tempfile::tempdir().unwrap();
    let out = simulate_into(dir.path(), scenario, sets);
    let v = oracle("loopcheck.py", &[out.to_str().unwrap()]);
    assert_loop_agrees(scenario, sets, &v, covers);
}

/// Simulates `scenario` with `sets` (`--set` overrides, or `--fault F` for a fault) and
/// checks, with choicecheck.py alone, that dh chose
/// at every controller sample what the docs say it chooses. Returns the `choice` object.
fn choice(scenario: &str, sets: &[&str]) -> Value {
    let dir = tempfile::tempdir().unwrap();
    let out = simulate_into(dir.path(), scenario, sets);
    let v = oracle("choicecheck.py", &[out.to_str().unwrap()]);
    assert_choices_agree(scenario, sets, &v).clone()
}

/// The paper-250kg tracking run, shortened to 0.4 s (0.1 s hold), with more `sets`.
fn paper(sets: &[&'static str]) -> Vec<&'static str> {
    let mut v = vec!["trajectory.hold_start=0.1", "run.duration=0.4"];
    v.extend_from_slice(sets);
    v
}

/// The scenario file `name` of the oracle.
fn scenario(name: &str) -> String {
    root()
        .join("tests/independent/scenarios")
        .join(format!("{name}.toml"))
        .to_str()
        .unwrap()
        .to_owned()
}

#[test]
fn the_paper_plant_agrees() {
    check(
        "paper-250kg",
        &["trajectory.hold_start=0.1", "run.duration=0.6"],
        false,
        &[],
    );
}

#[test]
fn a_big_tank_with_exponent_one_half_agrees() {
    check(&scenario("s1-big-tank"), &["run.duration=0.5"], false, &[]);
}

#[test]
fn a_laminar_law_with_a_spring_and_instant_valves_agrees() {
    check(
        &scenario("s2-exp1-light-spring"),
        &["run.duration=0.5"],
        false,
        &[],
    );
}

#[test]
fn mixed_custom_valves_agree() {
    check(
        &scenario("s3-mixed-custom"),
        &["run.duration=0.5"],
        false,
        &["flow_classes"],
    );
}

#[test]
fn faults_of_every_kind_agree() {
    let r = check(
        &scenario("s4-faults"),
        &["run.duration=0.6"],
        false,
        &["faults_applied"],
    );
    assert_eq!(r["coverage"]["faults_applied"], 5);
}

#[test]
fn both_end_stops_agree() {
    check(
        &scenario("s5-endstops"),
        &["run.duration=0.8"],
        false,
        &["rows_at_stop_0", "rows_at_stop_max"],
    );
}

#[test]
fn the_cavitation_floor_agrees() {
    check(
        &scenario("s6-cavitate"),
        &["run.duration=0.5"],
        false,
        &["rows_at_floor"],
    );
}

/// The oracle's friction-stick scenario (a 0.5-kg piston against 3 kN of Coulomb friction)
/// agreed step by step with dh's hold rule (112 of 112 held steps in 60 ms, re-seeded from
/// dh's state at every 25-us row) until the build's friction check made it unreachable: its
/// `h c / m` is 35,000 (7e8 N s/m x 25 us / 0.5 kg), above 1.5, and no built-in friction
/// law reaches the hold rule from a scenario file any more. It is refused before it runs,
/// naming the step.
#[test]
fn the_friction_stick_scenario_is_refused_before_it_runs() {
    let file = scenario("s7-friction-sticks");
    let run = dh(
        &root(),
        &["-q", "simulate", &file, "--no-plots", "--out", "never"],
    );
    let stderr = String::from_utf8_lossy(&run.stderr);
    assert_eq!(run.status.code(), Some(2), "{stderr}");
    assert!(stderr.contains("`plant.integration_step`"), "{stderr}");
    assert!(stderr.contains("too long for the friction law"), "{stderr}");
    assert!(!root().join("never").exists());
}

/// The paper's searches on the paper's valves: N_cand = 1, 3, 6 (the paper's), 12, the
/// Euler and RK4 estimators, the 500 kg run and both force-control runs.
#[test]
fn the_paper_searches_choose_as_documented() {
    for sets in [
        paper(&["controller.n_cand=1"]),
        paper(&["controller.n_cand=3"]),
        paper(&["controller.n_cand=12"]),
        paper(&["controller.estimator.type=euler"]),
        paper(&["controller.estimator.type=rk4"]),
    ] {
        choice("paper-250kg", &sets);
    }
    choice("paper-500kg", &paper(&[]));
    for s in ["paper-force-700mpa", "paper-force-1200mpa"] {
        choice(s, &["run.duration=0.3"]);
    }
}

/// The 4 x 4 binary valve: the N_cand search and the exhaustive search over its 2^16
/// combinations (every pair scanned in Python, so 0.2 s).
#[test]
fn the_binary_valve_searches_choose_as_documented() {
    choice("binary-4x4-ncand", &paper(&[]));
    choice(
        "binary-4x4-exhaustive",
        &["trajectory.hold_start=0.1", "run.duration=0.2"],
    );
}

/// Mixed custom DFCUs with identical valves, an `openings` list out of order and given
/// sizes: exact ties at the N_cand = 2 cut and in eq 8, decided by the table order (each
/// of three misread tie rules failed this case), with a switching penalty; the same valves
/// under the exhaustive search.
#[test]
fn ties_and_custom_valves_choose_as_documented() {
    let file = scenario("c1-choice-ties");
    let ch = choice(&file, &["run.duration=0.6"]);
    for key in ["cut_ties", "pair_ties"] {
        assert!(
            ch[key].as_u64().unwrap() > 0,
            "c1 no longer has {key}: {ch}"
        );
    }
    choice(
        &file,
        &[
            "run.duration=0.4",
            "controller={type=\"exhaustive_search\", switch_weight=3.0, force_weight=3.5, \
             bulk_modulus_estimate=1.2e9}",
        ],
    );
}

/// The switching penalty without faults or wear levelling, with both searches.
#[test]
fn the_switching_penalty_chooses_as_documented() {
    choice("paper-250kg", &paper(&["controller.switch_weight=10"]));
    choice(
        "binary-4x4-exhaustive",
        &[
            "trajectory.hold_start=0.1",
            "run.duration=0.2",
            "controller.switch_weight=10",
        ],
    );
}

/// `fault_handling = "known"` re-selection: the paper's valve re-coded around a stuck
/// valve, the binary valve's reachable set changed (both searches), and the custom valves'
/// duplicates; wear levelling on the paper's valve and with faults (s4-faults, in the
/// plant cases above, has five faults under wear levelling).
#[test]
fn known_faults_and_wear_levelling_choose_as_documented() {
    let count = |ch: &Value, key: &str| ch[key].as_u64().unwrap();
    let fault = ["--fault pa:3:stuck_closed@0.2", "fault_handling.mode=known"];
    let ch = choice("paper-250kg", &paper(&fault));
    assert!(count(&ch, "reselected") > 0, "{ch}");
    choice("binary-4x4-ncand", &paper(&fault));
    choice(
        "binary-4x4-exhaustive",
        &[
            "trajectory.hold_start=0.1",
            "run.duration=0.25",
            "--fault pa:3:stuck_closed@0.15",
            "fault_handling.mode=known",
        ],
    );
    choice(
        &scenario("c1-choice-ties"),
        &[
            "run.duration=0.6",
            "--fault pa:0:stuck_closed@0.2",
            "--fault bt:1:degraded=0.4@0.25",
            "fault_handling.mode=known",
            "fault_handling.wear_levelling=true",
        ],
    );
    let ch = choice(
        "paper-250kg",
        &paper(&["fault_handling.wear_levelling=true"]),
    );
    assert!(count(&ch, "circulated") > 0, "{ch}");
}

/// The switching penalty under `fault_handling = "known"` (valves re-selected around a
/// fault) and under wear levelling (valves circulated): a candidate's switchings are the
/// valves its command, as realised, changes ("a cost per valve whose state the command
/// changes"). dh counted them on the nominal codes until this case found it (12 of 101
/// samples chosen otherwise with the fault, 32 of 101 with the rings: holding the present
/// opening was charged switchings).
#[test]
fn the_switching_penalty_counts_the_valves_the_command_switches() {
    choice(
        "paper-250kg",
        &paper(&[
            "controller.switch_weight=10",
            "--fault pa:3:stuck_closed@0.2",
            "fault_handling.mode=known",
        ]),
    );
    choice(
        "paper-250kg",
        &paper(&[
            "controller.switch_weight=10",
            "fault_handling.wear_levelling=true",
        ]),
    );
}

/// `audit.py` (an outsider's audit of every command's numbers and files against the docs
/// and against `dh simulate` of each run: compare, sweep, merge, faults, reproduce --quick,
/// bode, robust) finds nothing, and checks what it says it checks.
#[test]
fn every_command_s_numbers_agree_with_the_docs() {
    let work = std::env::temp_dir().join(format!("dh-audit-{}", std::process::id()));
    let v = last_line(
        "audit.py",
        &[env!("CARGO_BIN_EXE_dh"), work.to_str().unwrap()],
        "AUDIT ",
    );
    let _ = std::fs::remove_dir_all(&work);
    let findings = v["findings"].as_array().expect("a findings list");
    assert!(findings.is_empty(), "audit.py found: {findings:#?}");
    for command in [
        "simulate",
        "compare",
        "sweep",
        "merge",
        "faults",
        "reproduce",
    ] {
        let n = v["checked"][command].as_u64().unwrap_or(0);
        assert!(
            n >= 100,
            "audit.py checked only {n} numbers of {command}: {v}"
        );
    }
}

/// The paper's position loop as the paper's runs use it (both masses, shortened), and the
/// force-control runs, whose force reference is the trajectory (no outer loop): the
/// trajectory, the velocity estimate and the force reference at every sample.
#[test]
fn the_paper_force_references_are_made_as_documented() {
    let pid = [
        "dead_zone_inside",
        "dead_zone_outside",
        "integrator_nonzero",
        "friction_compensation",
        "reference_accelerating",
    ];
    outer("paper-250kg", &paper(&[]), &pid);
    outer("paper-500kg", &paper(&[]), &pid);
    outer(
        "paper-force-700mpa",
        &["run.duration=0.3"],
        &["reference_moving"],
    );
    outer(
        "paper-force-1200mpa",
        &[
            "run.duration=0.2",
            "trajectory={type=\"step\", initial=0.0, final_value=1500.0, time=0.0505}",
        ],
        &["!reference_moving"],
    );
}

/// Every option of `position_pid`: Tustin, the D term on the velocity estimate (with
/// each discretisation and with pure feedback), each `entry`, KI = 0, the dead zone 0 and
/// wider than any error, no friction compensation, a pure P term (tau_p = 0) and KD = 0.
#[test]
fn every_position_loop_option_makes_the_documented_reference() {
    outer(
        "paper-250kg",
        &paper(&["outer_loop.discretisation=tustin"]),
        &[],
    );
    outer(
        "paper-250kg",
        &paper(&["outer_loop.derivative=velocity_estimate"]),
        &[],
    );
    outer(
        "paper-250kg",
        &paper(&[
            "outer_loop.derivative=velocity_estimate",
            "outer_loop.discretisation=tustin",
            "outer_loop.entry=velocity_acceleration_feed_forward",
            "outer_loop.mass_estimate=300",
            "outer_loop.velocity.mass_estimate=100",
        ]),
        &["acceleration_feed_forward"],
    );
    outer(
        "paper-250kg",
        &paper(&[
            "outer_loop.entry=feedback",
            "outer_loop.derivative=velocity_estimate",
        ]),
        &[],
    );
    outer(
        "paper-250kg",
        &paper(&[
            "outer_loop.ki=0",
            "outer_loop.velocity.friction_compensation=0",
        ]),
        &["!integrator_nonzero", "!friction_compensation"],
    );
    outer(
        "paper-250kg",
        &paper(&["outer_loop.integrator_dead_zone=0"]),
        &["!dead_zone_inside"],
    );
    outer(
        "paper-250kg",
        &paper(&["outer_loop.integrator_dead_zone=0.01"]),
        &["!dead_zone_outside", "!integrator_nonzero"],
    );
    outer(
        "paper-250kg",
        &paper(&[
            "outer_loop.tau_p=0",
            "outer_loop.kd=0",
            "outer_loop.discretisation=tustin",
        ]),
        &[],
    );
}

/// The stand-alone velocity loop with and without acceleration feed-forward, the
/// backward-difference filter, other rates (Ts = 2 ms over 0.5-ms sensors, Ts = T = 1 ms),
/// an initial position between two encoder counts (the filter starts at its reading), and
/// each built-in trajectory: a sine starting late with a phase, a step between two sensor
/// samples, a quintic without its return move run past its length, one with it.
#[test]
fn velocity_loops_filters_rates_and_trajectories_are_as_documented() {
    outer(
        "paper-250kg",
        &paper(&["outer_loop={type=\"velocity_p\"}"]),
        &[],
    );
    outer(
        "paper-250kg",
        &[
            "run.duration=0.4",
            "trajectory={type=\"sine\", amplitude=0.02, angular_frequency=15.0, offset=0.2}",
            "outer_loop={type=\"velocity_p\", acceleration_feed_forward=true, \
             mass_estimate=240.0, gain=15000.0}",
        ],
        &["acceleration_feed_forward"],
    );
    outer(
        "paper-250kg",
        &paper(&[
            "velocity_filter.type=backward_difference",
            "run.sample_time=0.002",
            "run.sensor_period=0.0005",
        ]),
        &[],
    );
    outer(
        "paper-250kg",
        &paper(&["run.sample_time=0.001", "plant.initial_position=0.200004"]),
        &["initial_measured_differs"],
    );
    outer(
        "paper-250kg",
        &[
            "run.duration=0.4",
            "trajectory={type=\"sine\", amplitude=0.02, angular_frequency=15.0, \
             offset=0.2, phase=0.3, start_time=0.05}",
        ],
        &["reference_moving"],
    );
    outer(
        "paper-250kg",
        &[
            "run.duration=0.3",
            "trajectory={type=\"step\", initial=0.2, final_value=0.203, time=0.1005}",
        ],
        &["!reference_moving", "dead_zone_outside"],
    );
    outer(
        "paper-500kg",
        &[
            "trajectory.return_move=false",
            "trajectory.amplitude=-0.05",
            "trajectory.move_time=0.15",
            "trajectory.hold_start=0.05",
            "trajectory.hold_between=0.05",
            "trajectory.hold_end=0.05",
            "run.duration=0.4",
        ],
        &["reference_accelerating"],
    );
    outer(
        "paper-250kg",
        &[
            "trajectory.amplitude=0.04",
            "trajectory.move_time=0.12",
            "trajectory.hold_start=0.03",
            "trajectory.hold_between=0.05",
            "trajectory.hold_end=0.05",
        ],
        &["reference_accelerating"],
    );
}

/// Each deliberate misreading of the docs (loopcheck.py --misread) fails a case that the
/// documented reading passes: the comparison can tell them apart.
#[test]
fn misreadings_of_the_loop_docs_fail() {
    let dir = tempfile::tempdir().unwrap();
    let runs = [
        (
            "tustin",
            "paper-250kg",
            paper(&["outer_loop.discretisation=tustin"]),
        ),
        (
            "vaff",
            "paper-250kg",
            paper(&[
                "outer_loop.entry=velocity_acceleration_feed_forward",
                "outer_loop.mass_estimate=300",
                "outer_loop.derivative=velocity_estimate",
            ]),
        ),
        (
            "quintic",
            "paper-250kg",
            vec![
                "trajectory.move_time=0.15",
                "trajectory.hold_start=0.05",
                "run.duration=0.3",
                "plant.initial_position=0.200004",
            ],
        ),
        // A step onto the encoder's grid held by friction, the dead zone set to the error
        // it leaves (0.2003 - 0.2 in binary): the error sits exactly at the dead zone's
        // edge, where eq 28's `>=` integrates.
        (
            "edge",
            "paper-250kg",
            vec![
                "trajectory={type=\"step\", initial=0.2, final_value=0.2003, time=0.05}",
                "outer_loop.integrator_dead_zone=0.0002999999999999947",
                "run.duration=0.1",
            ],
        ),
    ];
    let mut out = std::collections::HashMap::new();
    for (label, scenario, sets) in &runs {
        let d = dir.path().join(label);
        std::fs::create_dir(&d).unwrap();
        let o = simulate_into(&d, scenario, sets);
        let v = oracle("loopcheck.py", &[o.to_str().unwrap()]);
        let covers: &[&str] = if *label == "edge" {
            &["dead_zone_edge"]
        } else {
            &[]
        };
        assert_loop_agrees(scenario, sets, &v, covers);
        out.insert(*label, o);
    }
    for (misread, run) in [
        ("tustin_integrator_euler", "tustin"),
        ("dead_zone_on_p", "tustin"),
        ("integrator_reset", "tustin"),
        ("dead_zone_strict", "edge"),
        ("filter_delay", "tustin"),
        ("filter_period_ts", "tustin"),
        ("controller_late", "tustin"),
        ("friction_on_vref", "tustin"),
        ("d_on_minus_vhat", "vaff"),
        ("ff_inner_mass", "vaff"),
        ("quintic_unnormalised", "quintic"),
        ("filter_true_x0", "quintic"),
    ] {
        let v = oracle(
            "loopcheck.py",
            &[out[run].to_str().unwrap(), "--misread", misread],
        );
        let over: u64 = v["columns"]
            .as_object()
            .unwrap()
            .values()
            .map(|c| c["over"].as_u64().unwrap())
            .sum();
        assert!(over > 0, "misreading {misread} passes the {run} case: {v}");
    }
}

/// Simulates `scenario` with `sets` (`--set` overrides, or `--fault F`) under
/// `fault_handling.mode = "identify"`, runs `identcheck.py` on it (the flow-balance
/// identifier again, from faults.md section 4's "Every step") and returns its `IDENT` line
/// after asserting no finding: the same reports at the same solves, the same per-fault
/// times, the diagnostics within 1e-9 (seen: to the last bit).
fn identify(scenario: &str, sets: &[&str]) -> Value {
    let dir = tempfile::tempdir().unwrap();
    let mut all = vec!["run.trace_every=1"];
    all.extend_from_slice(sets);
    let out = simulate_into(dir.path(), scenario, &all);
    // identcheck.py exits 1 on a finding (last_line then fails with its output).
    let v = last_line("identcheck.py", &[out.to_str().unwrap()], "IDENT ");
    let findings = v["findings"].as_array().expect("a findings list");
    assert!(findings.is_empty(), "{scenario} {sets:?}: {findings:#?}");
    v
}

/// The greedy fit: a stuck-closed valve found (pa 3 at 0.56 s), and without the
/// circulating assignment a stuck-open valve the commands never tell apart reported as a
/// set (pa 12 with 13, 14, 15 at 1.08 s), as the identifier of dh does.
#[test]
fn the_greedy_identifier_reports_as_documented() {
    let greedy = "fault_handling.identifier={type=\"flow_balance\", fit=\"greedy\"}";
    let v = identify(
        "paper-250kg",
        &[
            "--fault pa:3:stuck_closed@0.5",
            "fault_handling.mode=identify",
            greedy,
            "run.duration=0.6",
        ],
    );
    assert_eq!(v["identified"], 1, "{v}");
    assert_eq!(v["faults"][0]["identified_at_s"], 0.56, "{v}");
    // An information threshold that binds (0.3 does not, here): the information is the
    // bank's sum of the squared regressor (its part beyond `s`, the Schur complement,
    // fails this case).
    identify(
        "paper-250kg",
        &[
            "--fault pa:3:stuck_closed@0.5",
            "fault_handling.mode=identify",
            "fault_handling.identifier={type=\"flow_balance\", fit=\"greedy\", min_information=5}",
            "run.duration=0.6",
        ],
    );
    let v = identify(
        "paper-250kg",
        &[
            "--fault pa:13:stuck_open@0.5",
            "fault_handling.mode=identify",
            "fault_handling.wear_levelling=false",
            greedy,
            "run.duration=1.1",
        ],
    );
    assert_eq!(v["sets"], 1, "a consistent set: {v}");
    // Mixed flow laws in BT (a laminar valve last): found like the paper's valves.
    let v = identify(
        &scenario("i1-laminar-last"),
        &["--fault pa:3:stuck_closed@0.5", "run.duration=0.6"],
    );
    assert_eq!(v["identified"], 1, "{v}");
}

/// The L1 fit (the default): a stuck-closed valve found at the same solve, the lasso's
/// descent passes counted alike.
#[test]
fn the_l1_identifier_reports_as_documented() {
    let v = identify(
        "paper-250kg",
        &[
            "--fault pa:3:stuck_closed@0.5",
            "fault_handling.mode=identify",
            "run.duration=0.6",
        ],
    );
    assert_eq!(v["identified"], 1, "{v}");
    assert!(
        v["diagnostics"]["descent_passes"][0].as_f64().unwrap() > 0.0,
        "{v}"
    );
}
