//! `dh bode` and `dh robust`: the frequency response and the robust analysis.

use serde_json::Value;

use crate::common::words;
use crate::{has_keys, shipped, Dir};

#[test]
fn bode_writes_the_response_and_bandwidth() {
    let d = Dir::new();
    let stdout = d.ok(&words(
        "bode --omega 150:320:3 --bisection-steps 2 -j 2 --out out/b",
    ));
    assert!(stdout.contains("-90 deg bandwidth"));
    let b = d.json("out/b/bode.json");
    has_keys(&b, &["points", "bandwidth_minus90_rad_per_s", "scenario"]);
    assert_eq!(b["scenario"], "paper-force-1200mpa");
    let points = b["points"].as_array().unwrap();
    assert_eq!(points.len(), 3);
    for p in points {
        has_keys(
            p,
            &["omega_rad_per_s", "gain", "phase_deg", "saturated_fraction"],
        );
        let f = p["saturated_fraction"].as_f64().unwrap();
        assert!((0.0..=1.0).contains(&f), "{p}");
    }
    let bw = b["bandwidth_minus90_rad_per_s"].as_f64().unwrap();
    assert!((150.0..320.0).contains(&bw), "bandwidth {bw}");
    assert!(d.text("out/b/bode.svg").starts_with("<svg"));
    assert_eq!(d.text("out/b/bode.csv").lines().count(), 4);
}

/// `dh bode ARGS --bisection-steps 0 --out OUT`: its stdout and `bode.json`.
fn bode(d: &Dir, args: &str, out: &str) -> (String, Value) {
    let stdout = d.ok(&words(&format!(
        "bode {args} --bisection-steps 0 --out {out}"
    )));
    (stdout, d.json(&format!("{out}/bode.json")))
}

#[test]
fn a_force_that_never_responds_has_no_phase() {
    // 1 N is below what moves a valve: the force stays at its initial value, the fitted
    // response is exactly 0, and its phase was reported as 0.0 degrees (in phase).
    let d = Dir::new();
    let (stdout, b) = bode(&d, "--amplitude 1 --omega 100:300:3", "out/b");
    for p in b["points"].as_array().unwrap() {
        assert_eq!(p["gain"], 0.0, "{p}");
        assert!(p["phase_deg"].is_null(), "{p}");
    }
    let csv = d.text("out/b/bode.csv");
    for row in csv.lines().skip(1) {
        assert!(row.ends_with(",,,0"), "gain_db and phase_deg empty: {row}");
    }
    // The phase column (right-aligned, then three spaces) never reads 0.0.
    assert!(!stdout.contains(" 0.0   "), "{stdout}");
    assert!(stdout.contains("no phase"), "{stdout}");
}

#[test]
fn a_response_with_the_valves_at_their_limit_is_flagged() {
    // At 8 rad/s the paper's 2 kN moves the piston so far and fast that a DFCU is fully
    // open in about 40 % of the fitted samples: not a linear response.
    let d = Dir::new();
    let (stdout, b) = bode(&d, "paper-force-700mpa --omega 8:8:1", "out/b");
    let f = b["points"][0]["saturated_fraction"].as_f64().unwrap();
    assert!(f > 0.2, "{f}");
    assert!(
        stdout.contains("warning (*): at 8.000 rad/s some DFCU was fully open"),
        "{stdout}"
    );
    // A low amplitude at the same frequency stays linear, and unflagged.
    let (stdout, c) = bode(
        &d,
        "paper-force-700mpa --omega 8:8:1 --amplitude 500",
        "out/c",
    );
    assert!(c["points"][0]["saturated_fraction"].as_f64().unwrap() < 0.05);
    assert!(!stdout.contains("warning"), "{stdout}");
}

/// A coarse robust grid (16 plants, 120 frequencies, short steps) for the tests.
fn coarse_robust() -> Vec<&'static str> {
    let mut a = crate::common::SMALL_ROBUST_GRID.to_vec();
    a.extend_from_slice(&[
        "--set",
        "frequency.points=120",
        "--set",
        "velocity_step.duration_s=0.3",
        "--set",
        "position_step.duration_s=1.0",
    ]);
    a
}

/// Runs `dh robust ARGS` on the [`coarse_robust`] grid, writing into `out`; its stdout.
fn robust_coarse(d: &Dir, args: &[&str], out: &str) -> String {
    let mut a = vec!["robust"];
    a.extend_from_slice(args);
    a.extend(coarse_robust());
    a.extend_from_slice(&["--out", out]);
    d.ok(&a)
}

/// `robust.json` without its wall time.
fn robust_json(d: &Dir, dir: &str) -> Value {
    let mut r = d.json(&format!("{dir}/robust.json"));
    r.as_object_mut().unwrap().remove("wall_s").unwrap();
    r
}

/// `v` is exactly a loop summary of the library's robust report (whose keys the facade's
/// `tests/robust.rs` pins): it reads back as one and writes back unchanged.
fn is_loop_summary(v: &Value) {
    let summary: dh_controllers::linear::LoopSummary =
        serde_json::from_value(v.clone()).unwrap_or_else(|e| panic!("{e}: {v}"));
    assert_eq!(&serde_json::to_value(summary).unwrap(), v);
}

#[test]
fn robust_analyses_the_controller_of_a_scenario() {
    let d = Dir::new();
    robust_coarse(&d, &["-q"], "out/paper");
    // paper-250kg holds the paper's controller: the very same analysis.
    robust_coarse(&d, &["-q", "paper-250kg"], "out/250");
    assert_eq!(robust_json(&d, "out/paper"), robust_json(&d, "out/250"));
    for f in ["robust_curves.csv", "robust_steps.csv"] {
        assert_eq!(
            d.text(&format!("out/paper/{f}")),
            d.text(&format!("out/250/{f}"))
        );
    }
    assert!(d
        .text("out/250/robust_config.toml")
        .contains("scenario paper-250kg,"));

    // Other position gains change the position loop and leave the velocity loop alone.
    let paper = shipped("paper-250kg");
    assert!(paper.contains("\nkp = 32.0\n"));
    d.write(
        "kp20.toml",
        &paper.replace("\nkp = 32.0\n", "\nkp = 20.0\n"),
    );
    robust_coarse(&d, &["-q", "kp20.toml"], "out/kp20");
    assert!(d
        .text("out/kp20/robust_config.toml")
        .contains("scenario paper-250kg (kp20.toml),"));
    let (a, b) = (robust_json(&d, "out/paper"), robust_json(&d, "out/kp20"));
    assert_eq!(b["config"]["position_pid"]["kp"].as_f64(), Some(20.0));
    assert_eq!(
        b["config"]["position_pid"]["ki"],
        a["config"]["position_pid"]["ki"]
    );
    assert_eq!(b["velocity_loop"], a["velocity_loop"]);
    assert_ne!(
        b["position_loop"]["criterion_margin"],
        a["position_loop"]["criterion_margin"]
    );
    assert_ne!(
        d.text("out/kp20/robust_steps.csv"),
        d.text("out/paper/robust_steps.csv")
    );

    // --set addresses the robust configuration and comes after the scenario's gains.
    robust_coarse(&d, &["-q", "kp20.toml", "--set", "kp=25"], "out/kp25");
    let c = robust_json(&d, "out/kp25");
    assert_eq!(c["config"]["position_pid"]["kp"].as_f64(), Some(25.0));

    // A velocity_p loop gives K_Pvel only; the position loop stays the configuration's.
    let start = paper.find("[outer_loop]").unwrap();
    let end = paper.find("[trajectory]").unwrap();
    let velocity = format!(
        "{}[outer_loop]\ntype = \"velocity_p\"\ngain = 15000.0\n\n{}",
        &paper[..start],
        &paper[end..]
    );
    d.write("velocity.toml", &velocity);
    robust_coarse(&d, &["-q", "velocity.toml"], "out/v");
    let v = robust_json(&d, "out/v");
    assert_eq!(v["config"]["velocity_gain"].as_f64(), Some(15000.0));
    assert_eq!(v["config"]["position_pid"], a["config"]["position_pid"]);
    assert_ne!(v["velocity_loop"], a["velocity_loop"]);
}

#[test]
fn robust_needs_an_outer_loop_it_knows() {
    let d = Dir::new();
    d.refuses(
        &["robust", "paper-force-700mpa"],
        &["paper-force-700mpa", "`outer_loop`"],
    );
    d.refuses(&["robust", "no-such-scenario"], &["no-such-scenario"]);
    // --set keys are the robust configuration's, not the scenario's.
    d.refuses(
        &["robust", "paper-250kg", "--set", "plant.mass=300"],
        &["plant.mass", "robust configuration"],
    );
    // The scenario's gains are validated with the rest of the configuration.
    let paper = shipped("paper-250kg");
    d.write("bad.toml", &paper.replace("\nkp = 32.0\n", "\nkp = -1.0\n"));
    d.refuses(&["robust", "bad.toml"], &["kp"]);
}

#[test]
fn robust_writes_both_loops() {
    let d = Dir::new();
    let stdout = robust_coarse(&d, &["--set", "mass_max=600"], "out/r");
    assert!(stdout.contains("velocity loop") && stdout.contains("position loop"));
    let r = d.json("out/r/robust.json");
    has_keys(
        &r,
        &[
            "velocity_loop",
            "position_loop",
            "delta_envelope_over_bound_max",
        ],
    );
    is_loop_summary(&r["velocity_loop"]);
    is_loop_summary(&r["position_loop"]);
    assert_eq!(r["plant_count"], 16);
    assert_eq!(
        r["config"]["uncertainty"]["mass"]["max"].as_f64(),
        Some(600.0)
    );
    for svg in [
        "robust_delta",
        "robust_velocity",
        "robust_position",
        "steps_velocity",
        "steps_position",
    ] {
        assert!(
            d.text(&format!("out/r/{svg}.svg")).starts_with("<svg"),
            "{svg}"
        );
    }
}

/// A loop gain so small that the criterion's ratio overflows (K_Pvel = 5e-324): the margin
/// is infinite, `null` in robust.json, and no figure's title writes `inf` for it.
#[test]
fn an_infinite_margin_writes_no_inf_into_a_figure() {
    let d = Dir::new();
    robust_coarse(&d, &["--set", "velocity_gain=5e-324"], "out/r");
    assert!(d.json("out/r/robust.json")["velocity_loop"]["criterion_margin"].is_null());
    for svg in ["robust_velocity", "robust_position"] {
        let text = d.text(&format!("out/r/{svg}.svg"));
        assert!(
            !text.contains("inf\n") && !text.contains("inf<") && !text.contains("NaN"),
            "{svg}: {}",
            text.lines().find(|l| l.contains("margin")).unwrap_or("")
        );
        assert!(text.contains("margin above 1.8e308"), "{svg}");
    }
}
