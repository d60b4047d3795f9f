//! Valve faults: `--fault`, its errors, `dh faults` and the `identify` mode.

use crate::{has_keys, Dir};

#[test]
fn simulate_takes_faults_on_the_command_line() {
    let d = Dir::new();
    d.ok(&[
        "simulate",
        "paper-250kg",
        "--set",
        "run.duration=0.6",
        "--fault",
        "pa:1:stuck_closed@0.5",
        "--fault",
        "bt:2:degraded=0.3",
        "--set",
        "fault_handling.mode=known",
        "--no-plots",
        "--out",
        "out/f",
    ]);
    let s = d.json("out/f/summary.json");
    let f = &s["faults"];
    assert_eq!(f["mode"], "known");
    let faults = f["faults"].as_array().unwrap();
    assert_eq!(faults.len(), 2);
    assert_eq!(faults[0]["path"], "pa");
    assert_eq!(faults[0]["kind"], "stuck_closed");
    assert_eq!(faults[0]["at"], 0.5);
    assert_eq!(faults[1]["flow_factor"], 0.3);
    has_keys(&faults[0], &["fault_effective_at_s", "identified_at_s"]);
    has_keys(
        &f["wear"],
        &["valve_switches", "max_valve_switches", "max_over_mean"],
    );
    assert_eq!(
        f["wear"]["valve_switches"]["pa"].as_array().unwrap().len(),
        16
    );
    let overrides = s["overrides"].as_array().unwrap();
    assert!(overrides.contains(&"faults[]=pa:1:stuck_closed@0.5".into()));
    // The scenario as run lists them as [[faults]] tables.
    let toml = d.text("out/f/scenario.toml");
    assert!(
        toml.contains("[[faults]]") && toml.contains("mode = \"known\""),
        "{toml}"
    );
    // Without faults and handling the summary has no `faults`.
    d.ok(&[
        "simulate",
        "--set",
        "run.duration=0.05",
        "--no-plots",
        "--out",
        "out/h",
    ]);
    assert!(d.json("out/h/summary.json").get("faults").is_none());
}

#[test]
fn bad_faults_are_named() {
    let d = Dir::new();
    let sim = |f: &str| ["simulate", "--set", "run.duration=0.05", "--fault", f].map(str::to_owned);
    let run = |f: &str, needles: &[&str]| {
        let args = sim(f);
        let args: Vec<&str> = args.iter().map(String::as_str).collect();
        d.refuses(&args, needles);
    };
    run("pa:16:stuck_closed", &["faults[0].valve", "16 valves"]);
    run(
        "pa:1:stuk",
        &["--fault", "unknown kind `stuk`", "stuck_closed"],
    );
    run("px:1:slow", &["unknown path `px`"]);
    run("pa:1:degraded=1.5", &["faults[0].flow_factor", "[0, 1)"]);
    run("pa:1:slow=0.5", &["faults[0].delay_factor", ">= 1"]);
    run("pa:1", &["PATH:VALVE:KIND"]);
    // An onset at or after the end of the run would never happen: refused, as `dh faults
    // --at` refuses it (it ran with exit 0 and no fault).
    run(
        "pa:3:stuck_closed@9",
        &["faults[0].at", "not before the end of the run (0.05 s)"],
    );
    run("pa:3:stuck_closed@0.05", &["faults[0].at", "never happen"]);
    // An onset after the run, in the text of the number given (it was printed with 309
    // digits).
    d.refuses(
        &["faults", "--at", "1e308", "--set", "run.duration=0.05"],
        &["--at 1e308:", "not before the end of the run"],
    );
    d.refuses_set(
        "fault_handling.mode=guess",
        &["fault_handling.mode", "guess"],
    );
}

#[test]
fn faults_maps_every_single_valve_fault() {
    let d = Dir::new();
    let stdout = d.ok(&[
        "faults",
        "binary-4x4-exhaustive",
        "--kind",
        "stuck_closed",
        "--handling",
        "none,known",
        "--at",
        "0.5",
        "--set",
        "run.duration=0.6",
        "-j",
        "2",
        "--out",
        "out/m",
    ]);
    assert!(stdout.contains("34 runs"), "{stdout}");
    let j = d.json("out/m/faults.json");
    let runs = j["runs"].as_array().unwrap();
    // Two healthy runs, then 4 paths x 4 valves x 1 kind x 2 modes.
    assert_eq!(runs.len(), 34);
    for r in &runs[2..] {
        has_keys(
            r,
            &[
                "path",
                "valve",
                "kind",
                "handling",
                "metrics",
                "relative_max_error",
            ],
        );
        assert!(r["error"].is_null());
        assert!(r.get("identified").is_none());
    }
    let known_pa3 = runs
        .iter()
        .find(|r| r["path"] == "pa" && r["valve"] == 3 && r["handling"] == "known")
        .unwrap();
    assert!(known_pa3["relative_max_error"].as_f64().unwrap() > 0.0);
    for name in [
        "heatmap-stuck_closed-none.svg",
        "heatmap-stuck_closed-known.svg",
    ] {
        assert!(d.text(&format!("out/m/{name}")).starts_with("<svg"));
    }
    let d = Dir::new();
    d.refuses(
        &["faults", "--kind", "melted"],
        &["--kind", "melted", "stuck_open"],
    );
    d.refuses(
        &["faults", "--handling", "pray"],
        &["--handling", "pray", "identify"],
    );
    d.refuses(&["faults", "--at=-1"], &["--at -1", "finite and >= 0"]);
    d.refuses(
        &["faults", "--set", "run.duration=0.3"],
        &["--at 0.5", "end of the run (0.3 s)"],
    );
    d.refuses(
        &["faults", "--fault", "pa:0:stuck_open"],
        &["dh faults takes no --fault"],
    );
    // A scenario with faults of its own (here by --set) is refused as such.
    d.refuses(
        &[
            "faults",
            "--set",
            "faults=[{path=\"pa\", valve=0, kind=\"stuck_open\"}]",
        ],
        &["already has faults"],
    );
}

#[test]
fn faults_identify_reports_what_it_found() {
    let d = Dir::new();
    d.ok(&[
        "faults",
        "binary-4x4-ncand",
        "--kind",
        "stuck_open",
        "--handling",
        "identify",
        "--set",
        "run.duration=0.7",
        "--out",
        "out/i",
    ]);
    let j = d.json("out/i/faults.json");
    let runs = j["runs"].as_array().unwrap();
    assert_eq!(runs.len(), 17);
    for r in runs {
        has_keys(
            r,
            &[
                "identified",
                "identification_delay_s",
                "fault_effective_at_s",
            ],
        );
    }
    assert!(
        runs[0]["identified"].as_array().unwrap().is_empty(),
        "healthy: nothing"
    );
}

/// A fault map of a DFCU with few valves is still wide enough for its title and caption
/// (a 3 + 5-valve layout's was 422 px wide, cutting both off).
#[test]
fn narrow_fault_maps_fit_their_text() {
    let width = |svg: &str| -> f64 {
        let w = svg.split("width=\"").nth(1).unwrap();
        w[..w.find('"').unwrap()].parse().unwrap()
    };
    let title = "binary-4x4-ncand: relative max tracking error, stuck_open under known";
    let narrow = dh_cli::commands::faults::heat_map_svg(title, &vec![vec![Some(1.5); 3]; 4]);
    // 0.6 em a character: the title at 14 px, the caption (about 105 characters) at 11 px.
    assert!(
        width(&narrow) >= 0.6 * 14.0 * title.len() as f64,
        "{narrow}"
    );
    assert!(width(&narrow) >= 0.6 * 11.0 * 100.0, "{narrow}");
    let wide = dh_cli::commands::faults::heat_map_svg("t", &vec![vec![Some(1.0); 16]; 4]);
    assert_eq!(width(&wide), 774.0);
}

#[test]
fn the_printed_median_of_an_even_count_is_the_mean_of_the_middle_two() {
    let d = Dir::new();
    let stdout = d.ok(&[
        "faults",
        "binary-4x4-ncand",
        "--kind",
        "stuck_open",
        "--handling",
        "none",
        "--at",
        "0.55",
        "--set",
        "run.duration=0.8",
        "--out",
        "out/m",
    ]);
    let j = d.json("out/m/faults.json");
    let mut rel: Vec<f64> = j["runs"].as_array().unwrap()[1..]
        .iter()
        .map(|r| r["relative_max_error"].as_f64().unwrap())
        .collect();
    rel.sort_by(f64::total_cmp);
    assert_eq!(rel.len(), 16);
    // 1.51 here; the upper middle value, 1.58, was printed.
    let median = (rel[7] + rel[8]) / 2.0;
    assert_ne!(dh_cli::ui::sig(rel[8], 3), dh_cli::ui::sig(median, 3));
    let line = stdout
        .lines()
        .find(|l| l.contains("stuck_open, none"))
        .unwrap();
    let shown = format!("(median {})", dh_cli::ui::sig(median, 3));
    assert!(line.contains(&shown), "{shown} in {line}");
}

/// A path whose every valve is stuck is said so in the printed summary (it read as four
/// harmless "effective never" rows under `known`, beside a 100-mm error).
#[test]
fn a_path_with_every_valve_stuck_is_named() {
    let d = Dir::new();
    // The printed summary of a short binary-4x4 run with `faults` under `known`.
    let known = |faults: &[&str], out: &str| {
        let mut args = vec!["simulate", "binary-4x4-ncand", "--set", "run.duration=0.6"];
        for f in faults {
            args.extend(["--fault", f]);
        }
        args.extend([
            "--set",
            "fault_handling.mode=known",
            "--no-plots",
            "--out",
            out,
        ]);
        d.ok(&args)
    };
    let stdout = known(
        &[
            "pa:0:stuck_closed@0.5",
            "pa:1:stuck_closed@0.5",
            "pa:2:stuck_closed@0.5",
            "pa:3:stuck_closed@0.5",
            "bt:0:stuck_open@0.5",
        ],
        "out/s",
    );
    assert!(
        stdout.contains("path PA") && stdout.contains("every valve stuck closed: it cannot flow"),
        "{stdout}"
    );
    // BT has three healthy valves left: no row.
    assert!(!stdout.contains("path BT"), "{stdout}");
    // Slow valves are never commanded under `known`: with the rest stuck, nothing is left.
    let stdout = known(
        &[
            "at:0:slow@0.5",
            "at:1:slow@0.5",
            "at:2:slow@0.5",
            "at:3:stuck_closed@0.5",
        ],
        "out/t",
    );
    assert!(
        stdout.contains("path AT") && stdout.contains("3 slow"),
        "{stdout}"
    );
}

/// `--kind` takes a `--fault`'s factor, so a map can run several severities of one kind:
/// each run is the `dh simulate --fault` of its valve with that factor.
#[test]
fn faults_maps_the_severities_asked_for() {
    let d = Dir::new();
    let common = ["--set", "run.duration=0.6", "--at", "0.4"];
    let mut args = vec![
        "faults",
        "binary-4x4-ncand",
        "--kind",
        // `degraded=0.50` is the default `degraded`: one kind, as first given.
        "degraded=0.1,degraded,slow=6,degraded=0.50",
        "--handling",
        "none",
        "--out",
        "m",
    ];
    args.extend(common);
    let stdout = d.ok(&args);
    assert!(stdout.contains("degraded=0.1, none"), "{stdout}");
    let j = d.json("m/faults.json");
    assert_eq!(
        j["kinds"],
        serde_json::json!(["degraded=0.1", "degraded", "slow=6"])
    );
    let runs = j["runs"].as_array().unwrap();
    assert_eq!(runs.len(), 1 + 3 * 16);
    let run = |kind: &str, factor: Option<(&str, f64)>, path: &str, valve: u64| {
        runs.iter()
            .find(|r| {
                r["kind"] == kind
                    && r["path"] == path
                    && r["valve"] == valve
                    && ["flow_factor", "delay_factor"]
                        .iter()
                        .all(|k| match factor {
                            Some((f, v)) if f == *k => r[k] == v,
                            _ => r.get(*k).is_none(),
                        })
            })
            .unwrap_or_else(|| panic!("no run {kind} {factor:?} {path} {valve}"))
    };
    let error = |r: &serde_json::Value| r["metrics"]["max_position_error_m"].as_f64().unwrap();
    // Each run is the simulation of its fault, factor included.
    for (kind, factor, fault) in [
        (
            "degraded",
            Some(("flow_factor", 0.1)),
            "pa:3:degraded=0.1@0.4",
        ),
        ("degraded", Some(("flow_factor", 0.5)), "pa:3:degraded@0.4"),
        ("slow", Some(("delay_factor", 6.0)), "pa:3:slow=6@0.4"),
    ] {
        let out = format!("s-{}", fault.replace([':', '=', '@'], "_"));
        let mut sim = vec![
            "simulate",
            "binary-4x4-ncand",
            "--fault",
            fault,
            "--no-plots",
        ];
        sim.extend(["--set", "run.duration=0.6", "--out", &out]);
        d.ok(&sim);
        let s = d.json(&format!("{out}/summary.json"));
        assert_eq!(
            error(run(kind, factor, "pa", 3)),
            s["metrics"]["max_position_error_m"].as_f64().unwrap(),
            "{fault}"
        );
    }
    // The severity matters (else the factor was lost).
    assert!((0..4).any(|v| {
        error(run("degraded", Some(("flow_factor", 0.1)), "pa", v))
            != error(run("degraded", Some(("flow_factor", 0.5)), "pa", v))
    }));
    for name in [
        "heatmap-degraded-0.1-none.svg",
        "heatmap-degraded-none.svg",
        "heatmap-slow-6-none.svg",
    ] {
        assert!(d.text(&format!("m/{name}")).starts_with("<svg"), "{name}");
    }
    assert!(d
        .text("m/heatmap-degraded-0.1-none.svg")
        .contains("valve degraded=0.1 at"));
    d.refuses(
        &["faults", "--kind", "degraded=1.5"],
        &["--kind degraded=1.5", "flow_factor", "[0, 1)"],
    );
    d.refuses(
        &["faults", "--kind", "slow=0.5"],
        &["--kind slow=0.5", "delay_factor", ">= 1"],
    );
    d.refuses(
        &["faults", "--kind", "stuck_open,stuck_closed=0.3"],
        &["--kind", "`stuck_closed=0.3`", "takes no factor"],
    );
    d.refuses(
        &["faults", "--kind", "degraded=half"],
        &["--kind", "`degraded=half`", "not a number"],
    );
}
