//! What an outside user (docs only, a crate of their own) reported: each case failed before
//! its fix.

use crate::common::words;
use crate::Dir;

/// The identifier's band is open at both ends, and both refusals say so.
#[test]
fn the_band_refusal_states_the_open_range() {
    let d = Dir::new();
    for band in ["0.8", "0", "-0.1"] {
        d.refuses_set(
            &format!("fault_handling.identifier={{type=\"flow_balance\", band={band}}}"),
            &["band", "must lie in (0, 0.75)"],
        );
    }
}

/// `dh faults` maps every single fault itself: a `--fault` is refused as such, not as a
/// scenario that "already has faults".
#[test]
fn faults_refuses_a_fault_flag_as_such() {
    let d = Dir::new();
    d.refuses(
        &["faults", "paper-250kg", "--fault", "pa:1:stuck_closed"],
        &[
            "--fault pa:1:stuck_closed",
            "dh faults takes no --fault",
            "dh simulate --fault",
        ],
    );
}

/// An empty item of a list flag is refused, naming the flag.
#[test]
fn an_empty_list_item_is_refused() {
    let d = Dir::new();
    for kinds in ["stuck_closed,,stuck_open", "stuck_closed,", ",stuck_open"] {
        d.refuses(
            &["faults", "--kind", kinds, "--set", "run.duration=0.05"],
            &[&format!("--kind {kinds}: an empty item")],
        );
    }
    d.refuses(
        &[
            "faults",
            "--handling",
            "none,,known",
            "--set",
            "run.duration=0.05",
        ],
        &["--handling none,,known: an empty item"],
    );
}

/// A range of one point with different ends would run START alone: refused, naming the
/// flag; one point with equal ends runs.
#[test]
fn a_one_point_range_with_two_ends_is_refused() {
    let d = Dir::new();
    d.refuses(
        &[
            "sweep",
            "paper-250kg",
            "--vary",
            "controller.switch_weight=0:10:1",
            "--set",
            "run.duration=0.05",
        ],
        &[
            "--vary controller.switch_weight=0:10:1",
            "N = 1 runs START alone",
        ],
    );
    d.ok(&words(
        "sweep paper-250kg --vary controller.switch_weight=5:5:1 --set run.duration=0.05 \
         --no-plots --out out",
    ));
}

/// A run in which the force controller never opens a valve, though the reference moves, is
/// warned of on stderr (it ran with exit 0 and no word); a normal run is not.
#[test]
fn a_controller_that_never_opens_a_valve_is_warned_of() {
    let d = Dir::new();
    let warned = |set: &str| {
        let out = d.dh(&[
            "simulate",
            "--set",
            set,
            "--set",
            "run.duration=1",
            "--no-plots",
            "--out",
            "out",
        ]);
        assert_eq!(out.status.code(), Some(0));
        let warned = String::from_utf8_lossy(&out.stderr).contains("never opened a valve");
        // The table then has no busiest valve to name (it said "0 switches (PA valve 0)").
        let none = String::from_utf8_lossy(&out.stdout).contains("none (no valve switched)");
        assert_eq!(warned, none);
        warned
    };
    assert!(warned("controller.switch_weight=1e308"));
    assert!(warned("controller.bulk_modulus_estimate=1"));
    assert!(!warned("controller.switch_weight=0"));
}

/// The fault map's summary says both counts: the faults identified with their kind, and
/// those reported at the right valve as another kind (a degraded valve of flow factor 0.2
/// is reported `stuck_closed`, docs/faults.md); it said only the first.
#[test]
fn the_fault_map_counts_the_right_valve_of_another_kind() {
    let d = Dir::new();
    let out = d.ok(&words(
        "faults binary-4x4-ncand --kind degraded=0.2 --handling identify \
         --set run.duration=1.2 --out out",
    ));
    let said = "identified 0 of the 13 that changed the flow (with its kind; 13 more the right \
                valve as another kind)";
    assert!(out.contains(said), "{out}");
}

/// The defaulted factor of a `degraded` or `slow` fault is shown among the resolved keys
/// and in `show --resolved` (they were left out).
#[test]
fn resolved_faults_show_their_defaulted_factors() {
    let d = Dir::new();
    let keys = d.ok(&words(
        "scenario keys paper-250kg --fault pa:3:degraded@0.5 --fault pb:1:slow@0.5",
    ));
    let line = |key: &str| {
        keys.lines()
            .find(|l| l.split_whitespace().next() == Some(key))
            .unwrap_or_else(|| panic!("no `{key}` in {keys}"))
            .split_whitespace()
            .nth(1)
            .unwrap()
            .to_owned()
    };
    assert_eq!(line("faults[0].flow_factor"), "0.5");
    assert_eq!(line("faults[1].delay_factor"), "3.0");
    assert!(!keys.contains("faults[0].delay_factor"), "{keys}");
    let shown = d.ok(&words(
        "scenario show paper-250kg --resolved --fault pa:3:slow@0.5",
    ));
    assert!(shown.contains("delay_factor = 3.0"), "{shown}");
    // The resolved scenario runs as the one without the factor written.
    d.ok(&words(
        "simulate --fault pa:3:degraded@0.02 --set run.duration=0.05 --no-plots --out out",
    ));
    let written = d.text("out/scenario.toml");
    assert!(written.contains("flow_factor = 0.5"), "{written}");
}

/// A single key of the default identifier can be set (it was refused: the table is absent
/// by default); it is validated as any other key.
#[test]
fn a_single_identifier_key_is_settable() {
    let d = Dir::new();
    let args = |penalty: &str| {
        [
            "simulate".to_owned(),
            "--set".to_owned(),
            "fault_handling.mode=identify".to_owned(),
            "--set".to_owned(),
            format!("fault_handling.identifier.penalty={penalty}"),
            "--set".to_owned(),
            "run.duration=0.05".to_owned(),
            "--no-plots".to_owned(),
        ]
    };
    let ok: Vec<String> = args("10")
        .into_iter()
        .chain(["--out".into(), "out".into()])
        .collect();
    d.ok(&ok.iter().map(String::as_str).collect::<Vec<_>>());
    let written = d.text("out/scenario.toml");
    assert!(written.contains("[fault_handling.identifier]"), "{written}");
    assert!(written.contains("type = \"flow_balance\""), "{written}");
    assert!(written.contains("penalty = 10.0"), "{written}");
    std::fs::remove_dir_all(d.join("out")).unwrap();
    let bad = args("-1");
    d.refuses(
        &bad.iter().map(String::as_str).collect::<Vec<_>>(),
        &["fault_handling.identifier.penalty", "> 0"],
    );
    d.refuses_set(
        "fault_handling.identifier.penalt=1",
        &["did you mean `fault_handling.identifier.penalty`"],
    );
}

/// Every numeric column of `sweep.csv` can be the `--metric` (`supply_j` and `efficiency`
/// were refused), in the printed table and the plot.
#[test]
fn every_numeric_sweep_column_is_a_metric() {
    let d = Dir::new();
    for metric in ["supply_j", "efficiency", "wall_s"] {
        let out = d.ok(&[
            "sweep",
            "paper-250kg",
            "--vary",
            "controller.switch_weight=0,10",
            "--set",
            "run.duration=1",
            "--metric",
            metric,
            "--out",
            "out",
        ]);
        let header = out.lines().nth(1).unwrap_or_default();
        assert!(header.ends_with(metric), "{out}");
        let row = out.lines().nth(2).unwrap_or_default();
        assert!(!row.ends_with('-'), "{metric}: no value in {out}");
        let svg = d.text("out/sweep.svg");
        assert!(
            svg.contains(&metric.replace("_j", "").replace("_s", "")),
            "{metric}"
        );
    }
    std::fs::remove_dir_all(d.join("out")).unwrap();
    d.refuses(
        &[
            "sweep",
            "paper-250kg",
            "--vary",
            "controller.switch_weight=0,10",
            "--metric",
            "suply_j",
        ],
        &["did you mean `supply_j`", "efficiency"],
    );
}

/// A custom DFCU's opening codes of 2^63 and above (valve 63 of 64 open), which
/// docs/scenarios.md tells to write in JSON, run from a JSON scenario in every command (they
/// failed with "cannot be written as TOML: u64 value was too large"); the resolved scenario
/// is `scenario.json`, which runs again the same.
#[test]
fn opening_codes_beyond_toml_integers_run_from_json() {
    const WIDE: u64 = 1 << 63;
    let d = Dir::new();
    let text = d.ok(&["scenario", "show", "paper-force-700mpa", "--resolved"]);
    let mut doc: serde_json::Value = toml::from_str(&text).unwrap();
    doc["name"] = "wide".into();
    doc["run"]["duration"] = 0.02.into();
    let unit = doc["valve"]["pa"]["unit"].clone();
    doc["valve"]["pa"] = serde_json::json!({
        "type": "custom",
        "valves": vec![unit; 64],
        "openings": [0, 1, WIDE, WIDE + 1],
    });
    for p in ["at", "pb", "bt"] {
        doc["valve"][p]["count"] = 2.into();
    }
    d.write("wide.json", &serde_json::to_string_pretty(&doc).unwrap());

    let said = d.ok(&["scenario", "check", "wide.json"]);
    assert!(said.contains("scenario wide is valid"), "{said}");
    let keys = d.ok(&["scenario", "keys", "wide.json"]);
    assert!(
        keys.lines().any(|l| l.starts_with("valve.pa.openings ")
            && l.ends_with("  [0, 1, 9223372036854775808, 9223372036854775809]")),
        "{keys}"
    );
    let resolved = d.ok(&["scenario", "show", "wide.json", "--resolved"]);

    d.ok(&words("simulate wide.json -q --no-plots --out out/a"));
    assert!(!d.join("out/a/scenario.toml").exists());
    let written = d.text("out/a/scenario.json");
    assert_eq!(
        written, resolved,
        "show --resolved prints what simulate writes"
    );
    let back: serde_json::Value = serde_json::from_str(&written).unwrap();
    assert_eq!(back["valve"]["pa"], doc["valve"]["pa"]);
    // The run used a code with valve 63 open.
    let trace = d.text("out/a/trace.csv");
    let column = trace
        .lines()
        .next()
        .unwrap()
        .split(',')
        .position(|c| c == "code_pa")
        .unwrap();
    assert!(
        trace
            .lines()
            .skip(1)
            .any(|l| l.split(',').nth(column).unwrap().parse::<u64>().unwrap() >= WIDE),
        "{trace}"
    );
    // The resolved scenario runs again, the same.
    d.ok(&words(
        "simulate out/a/scenario.json -q --no-plots --out out/b",
    ));
    assert_eq!(d.text("out/b/trace.csv"), trace);
    assert_eq!(d.text("out/b/scenario.json"), written);

    // The commands of many runs.
    let sweep = ["sweep", "wide.json", "--vary", "plant.mass=200,300", "-q"];
    d.ok(&[&sweep[..], &["--out", "out/sweep"]].concat());
    let csv = d.text("out/sweep/sweep.csv");
    assert_eq!(csv.lines().count(), 3, "{csv}");
    assert!(
        csv.lines().skip(1).all(|row| row.ends_with(',')),
        "no run has an error: {csv}"
    );
    d.ok(&words(
        "compare wide.json paper-force-700mpa --set run.duration=0.02 -q --out out/compare",
    ));
    d.ok(&words(
        "faults wide.json --kind stuck_closed --handling none --at 0.01 -q --out out/faults",
    ));
    assert!(d.join("out/faults/faults.json").exists());
}
