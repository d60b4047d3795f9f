//! `dh simulate`: its files, the paper's result, every built-in, the diagnostics.

use crate::common::words;
use crate::{has_keys, keys, Dir, BUILTINS, ENERGY_KEYS, METRIC_KEYS};

#[test]
fn simulate_writes_summary_trace_and_plots() {
    let d = Dir::new();
    let stdout = d.ok(&words(
        "simulate --set run.duration=0.3 --set plant.mass=300 --set controller.n_cand=4 \
         --set trajectory.move_time=0.8 --out out/s",
    ));
    assert!(stdout.contains("max position error") && stdout.contains("mm"));
    assert!(stdout.contains("MPa") && stdout.contains("mm/s"));
    let s = d.json("out/s/summary.json");
    assert_eq!(s["scenario"], "paper-250kg");
    has_keys(&s["metrics"], &METRIC_KEYS);
    has_keys(&s["metrics"]["energy"], &ENERGY_KEYS);
    has_keys(
        &s["metrics"]["energy"]["throttling_loss_j"],
        &["pa", "at", "pb", "bt"],
    );
    let per_valve = &s["metrics"]["valve_switches_per_valve"];
    for p in ["pa", "at", "pb", "bt"] {
        let counts = per_valve[p].as_array().unwrap();
        assert_eq!(counts.len(), 16, "one count per valve of {p}");
        let sum: u64 = counts.iter().map(|c| c.as_u64().unwrap()).sum();
        assert_eq!(Some(sum), s["metrics"]["valve_switches"][p].as_u64());
    }
    assert!(stdout.contains("supply energy") && stdout.contains("efficiency"));
    assert!(stdout.contains("max valve switching frequency"));
    has_keys(&s["run"], &["simulated_s", "wall_s"]);
    assert_eq!(s["run"]["simulated_s"].as_f64(), Some(0.3));
    assert!(s["metrics"]["max_position_error_m"].as_f64().unwrap() >= 0.0);
    let trace = d.text("out/s/trace.csv");
    let mut lines = trace.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    for c in [
        "time_s",
        "position_ref_m",
        "position_m",
        "velocity_m_per_s",
        "pressure_a_pa",
        "pressure_b_pa",
        "force_n",
        "force_reference_n",
        "opening_pa",
        "position_error_m",
    ] {
        assert!(header.contains(&c), "{c} in the trace header");
    }
    let rows: Vec<&str> = lines.collect();
    assert_eq!(rows.len(), 301, "one row per 1 ms sensor sample");
    assert!(rows
        .iter()
        .all(|r| r.split(',').count() == header.len()
            && r.split(',').all(|x| x.parse::<f64>().is_ok())));
    for svg in ["position", "error", "pressures", "force", "valves"] {
        let text = d.text(&format!("out/s/{svg}.svg"));
        assert!(
            text.starts_with("<svg") && text.contains("</svg>"),
            "{svg}.svg"
        );
    }
    let toml_text = d.text("out/s/scenario.toml");
    let doc: toml::Table = toml::from_str(&toml_text).unwrap();
    assert_eq!(doc["plant"]["mass"].as_float(), Some(300.0));
    assert_eq!(doc["trajectory"]["move_time"].as_float(), Some(0.8));
    // No temporary files are left behind.
    assert!(std::fs::read_dir(d.join("out/s")).unwrap().all(|e| !e
        .unwrap()
        .file_name()
        .to_string_lossy()
        .ends_with(".tmp")));
}

#[test]
fn simulate_paper_250kg_reproduces_the_paper() {
    // The full 4 s run: the result is what is checked (paper: 0.52 mm, 0.0023 s).
    let d = Dir::new();
    d.ok(&["simulate", "-q", "--no-plots", "--out", "out"]);
    let m = &d.json("out/summary.json")["metrics"];
    let err_mm = m["max_position_error_m"].as_f64().unwrap() * 1e3;
    let pi = m["performance_index_s"].as_f64().unwrap();
    assert!((err_mm - 0.52).abs() < 0.1 * 0.52, "max error {err_mm} mm");
    // The paper's index divides by the trajectory's peak velocity, 225 mm/s.
    let peak = m["reference_peak_velocity_m_per_s"].as_f64().unwrap();
    assert!((peak - 0.225).abs() < 1e-9, "trajectory peak {peak} m/s");
    let err = m["max_position_error_m"].as_f64().unwrap();
    assert!(
        (pi - err / peak).abs() <= 1e-12 * pi,
        "{pi} != {err} / {peak}"
    );
    assert!(
        (pi - 0.0023).abs() < 0.1 * 0.0023,
        "performance index {pi} s"
    );
}

#[test]
fn simulate_every_builtin_briefly_and_a_json_scenario() {
    let d = Dir::new();
    for name in BUILTINS {
        let out = format!("out/{name}");
        d.ok(&[
            "simulate",
            name,
            "-q",
            "--set",
            "run.duration=0.05",
            "--out",
            &out,
        ]);
        let s = d.json(&format!("{out}/summary.json"));
        assert_eq!(s["scenario"], name);
    }
    // The same scenario as JSON.
    let text = d.ok(&["scenario", "show", "paper-500kg", "--resolved"]);
    let value: serde_json::Value = toml::from_str(&text).unwrap();
    let json = d.write("mine.json", &serde_json::to_string_pretty(&value).unwrap());
    d.ok(&[
        "simulate",
        json.to_str().unwrap(),
        "-q",
        "--set",
        "run.duration=0.05",
        "--out",
        "out/json",
    ]);
    assert_eq!(d.json("out/json/summary.json")["scenario"], "paper-500kg");
}

#[test]
fn simulate_writes_the_diagnostics_of_every_slot() {
    let d = Dir::new();
    for (name, outer) in [("paper-250kg", true), ("paper-force-700mpa", false)] {
        let out = format!("out/{name}");
        d.ok(&[
            "simulate",
            name,
            "-q",
            "--no-plots",
            "--set",
            "run.duration=0.02",
            "--out",
            &out,
        ]);
        // Without an outer loop there is no position to track: the error column is empty,
        // not a column of zeros that would read as perfect tracking.
        let trace = d.text(&format!("{out}/trace.csv"));
        let mut lines = trace.lines();
        let header: Vec<&str> = lines.next().unwrap().split(',').collect();
        let col = header
            .iter()
            .position(|&c| c == "position_error_m")
            .unwrap();
        for line in lines {
            let cell = line.split(',').nth(col).unwrap();
            assert_eq!(
                cell.is_empty(),
                !outer,
                "{name}: position_error_m = {cell:?}"
            );
        }
        let s = d.json(&format!("{out}/summary.json"));
        let diag = &s["diagnostics"];
        has_keys(diag, &["plant", "velocity_filter", "controller"]);
        assert_eq!(diag.get("outer_loop").is_some(), outer, "{diag}");
        assert_eq!(diag["plant"]["type"], "cylinder");
        assert_eq!(diag["velocity_filter"]["type"], "least_squares");
        assert_eq!(diag["controller"]["type"], "n_cand_search");
        if outer {
            assert_eq!(diag["outer_loop"]["type"], "position_pid");
        }
        for slot in keys(diag) {
            for (k, v) in diag[slot].as_object().unwrap() {
                assert!(k == "type" || v.is_number() || v.is_null(), "{slot}.{k}");
            }
        }
    }
}

#[test]
fn the_switch_weight_is_a_controller_key() {
    let d = Dir::new();
    d.refuses_set("controller.switch_weight=-1", &["controller.switch_weight"]);
    let stdout = d.ok(&[
        "simulate",
        "binary-4x4-exhaustive",
        "--set",
        "controller.switch_weight=20",
        "--set",
        "run.duration=0.2",
        "--no-plots",
        "--out",
        "out/w",
    ]);
    assert!(stdout.contains("valve switches"));
    let toml_text = d.text("out/w/scenario.toml");
    let doc: toml::Table = toml::from_str(&toml_text).unwrap();
    assert_eq!(doc["controller"]["switch_weight"].as_float(), Some(20.0));
}

/// A metric that overflows at an input on the edge of f64 is written as null, as every
/// non-finite number; the run says which (it was null without a word).
#[test]
fn non_finite_metrics_are_warned_of() {
    let d = Dir::new();
    let out = d.dh(&words(
        "simulate --set plant.bulk_modulus=5e-324 --set run.duration=0.05 --no-plots --out o",
    ));
    assert_eq!(out.status.code(), Some(0));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("energy.stored_change_j") && err.contains("written as null"),
        "{err}"
    );
    let s = d.json("o/summary.json");
    assert!(s["metrics"]["energy"]["stored_change_j"].is_null());
    // A normal run says nothing of the kind.
    let out = d.dh(&words(
        "simulate --set run.duration=0.05 --no-plots --out o",
    ));
    assert!(!String::from_utf8_lossy(&out.stderr).contains("not finite"));
}
