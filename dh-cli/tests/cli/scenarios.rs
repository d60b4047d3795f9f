//! `dh --help`, `--version` and the built-in scenarios (`dh scenario list/show/check`).

use std::path::{Path, PathBuf};

use crate::common::words;
use crate::{Dir, BUILTINS};

#[test]
fn help_and_version() {
    let d = Dir::new();
    let help = d.ok(&["--help"]);
    // The commands that write files, each with its own help.
    let writers = words("simulate bode robust sweep compare reproduce");
    for cmd in writers.iter().chain(&["scenario", "Examples:"]) {
        assert!(help.contains(cmd), "{cmd} in --help");
    }
    for &cmd in &writers {
        let h = d.ok(&[cmd, "--help"]);
        assert!(
            h.contains("Examples:") && h.contains("--out"),
            "{cmd} --help"
        );
    }
    assert!(d.ok(&["--version"]).starts_with("dh "));
    // A usage error is bad input too.
    let e = d.bad(&["simulate", "--bogus"]);
    assert!(e.contains("--bogus"));
    let e = d.bad(&["sweep", "paper-250kg"]);
    assert!(e.contains("--vary"));
}

#[test]
fn every_builtin_file_is_listed_shown_and_valid() {
    let d = Dir::new();
    let list = d.ok(&["scenario", "list"]);
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios");
    let mut files: Vec<PathBuf> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "toml"))
        .collect();
    files.sort();
    assert_eq!(
        files.len(),
        BUILTINS.len(),
        "one built-in per file of {dir:?}"
    );
    for f in &files {
        let name = f.file_stem().unwrap().to_str().unwrap();
        assert!(BUILTINS.contains(&name), "{name} is a built-in");
        assert!(list.contains(name), "{name} listed");
        // The shipped text, verbatim.
        let shown = d.ok(&["scenario", "show", name]);
        assert_eq!(shown, std::fs::read_to_string(f).unwrap());
        // The file deserialises (every plug-in tag registered) and validates, by name and
        // by path.
        assert!(d.ok(&["scenario", "check", name]).contains("is valid"));
        d.ok(&["scenario", "check", f.to_str().unwrap()]);
    }
    let resolved = d.ok(&words(
        "scenario show paper-250kg --set plant.mass=300 --set plant.integration_step=2e-5",
    ));
    let doc: toml::Table = toml::from_str(&resolved).unwrap();
    assert_eq!(doc["plant"]["mass"].as_float(), Some(300.0));
    assert_eq!(doc["plant"]["integration_step"].as_float(), Some(2e-5));
    let keys = d.ok(&["scenario", "keys", "paper-250kg"]);
    for k in [
        "plant.mass",
        "plant.bulk_modulus",
        "controller.bulk_modulus_estimate",
        "controller.n_cand",
        "trajectory.amplitude",
        "trajectory.move_time",
        "plant.integration_step",
    ] {
        assert!(keys.contains(k), "{k} in `dh scenario keys`");
    }
}

/// The defaults that follow from other keys (docs/scenarios.md lists them) are left out of
/// `dh scenario keys` and `show --resolved`, so that a copy derives them again; each can be
/// set all the same, and then shows.
#[test]
fn derived_defaults_are_left_out_until_set() {
    let d = Dir::new();
    let valve = "{flow_coefficient=7.4e-9,exponent=0.53,choke_ratio=0.3,delay=0.0025,ramp=0.001}";
    let custom = format!("valve.pa={{type=\"custom\",valves=[{valve},{valve}]}}");
    let derived = [
        ("run.duration", "2.0"),
        ("plant.initial_pressure_a", "4e6"),
        ("plant.initial_pressure_b", "5e6"),
        ("fault_handling.wear_levelling", "false"),
        ("valve.pa.valves[0].size", "2.0"),
        ("valve.pa.valves[1].size", "3.0"),
        ("valve.pa.openings", "[0, 1, 2, 3]"),
    ];
    let keys = d.ok(&["scenario", "keys", "paper-250kg", "--set", &custom]);
    let resolved = d.ok(&[
        "scenario",
        "show",
        "paper-250kg",
        "--resolved",
        "--set",
        &custom,
    ]);
    assert!(
        keys.contains("valve.pa.valves[1].flow_coefficient"),
        "{keys}"
    );
    for (k, _) in derived.iter().chain(&[("fault_handling.identifier", "")]) {
        assert!(!keys.contains(k), "{k} in {keys}");
    }
    let doc: toml::Table = toml::from_str(&resolved).unwrap();
    let pa = &doc["valve"]["pa"];
    for (table, k) in [
        (&doc["run"], "duration"),
        (&doc["plant"], "initial_pressure_a"),
        (&doc["plant"], "initial_pressure_b"),
        (&doc["fault_handling"], "wear_levelling"),
        (&doc["fault_handling"], "identifier"),
        (&pa["valves"][0], "size"),
        (&pa["valves"][1], "size"),
        (pa, "openings"),
    ] {
        assert!(table.get(k).is_none(), "{k} in {table}");
    }
    assert!(pa["valves"][1].get("flow_coefficient").is_some(), "{pa}");
    let mut args = vec!["scenario".to_owned(), "keys".into(), "paper-250kg".into()];
    for set in
        std::iter::once(custom.clone()).chain(derived.iter().map(|(k, v)| format!("{k}={v}")))
    {
        args.extend(["--set".to_owned(), set]);
    }
    let args: Vec<&str> = args.iter().map(String::as_str).collect();
    let keys = d.ok(&args);
    for (k, v) in derived {
        assert!(
            keys.lines()
                .any(|l| l.split_whitespace().next() == Some(k) && l.trim_end().ends_with(v)),
            "{k} = {v} in {keys}"
        );
    }
}
