//! The independent oracle (`tests/independent/`, docs/testing.md): a re-implementation of
//! the cylinder plant in Python, written from dh's docs alone, replays the valve codes of
//! a `dh simulate` trace open loop from dh's initial state and compares every trace
//! column, the energy terms, `friction_sticks` and `integration_steps`; `ctrlcheck.py`
//! recomputes the controller's eq 6 references and eq 4 predictions from the trace.
//!
//! Each case runs `dh` on one of the oracle's scenarios (far from the paper, shortened)
//! and then `python3 tests/independent/replay.py` and `ctrlcheck.py` on its output. The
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

/// The repository's root (the Python lives in `tests/independent/` there).
fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .expect("dh-cli is in the workspace")
        .to_path_buf()
}

/// Runs `python3 tests/independent/SCRIPT ARGS` and returns its `ORACLE {json}` line.
fn oracle(script: &str, args: &[&str]) -> Value {
    let path = root().join("tests/independent").join(script);
    let out = Command::new("python3")
        .arg(&path)
        .args(args)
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
        .find_map(|l| l.strip_prefix("ORACLE "))
        .unwrap_or_else(|| panic!("no ORACLE line from {script}:\n{stdout}\n{stderr}"));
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
    let out = dir.path().join("run");
    let out_s = out.to_str().unwrap();
    let mut args = vec!["-q", "simulate", scenario, "--out", out_s, "--no-plots"];
    for s in sets {
        args.extend(["--set", s]);
    }
    let run = dh(&root(), &args);
    assert!(
        run.status.success(),
        "dh {args:?}: {}",
        String::from_utf8_lossy(&run.stderr)
    );
    let mut replay_args = vec![out_s];
    if stepwise {
        replay_args.push("--stepwise");
    }
    let r = oracle("replay.py", &replay_args);
    let c = oracle("ctrlcheck.py", &[out_s]);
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
