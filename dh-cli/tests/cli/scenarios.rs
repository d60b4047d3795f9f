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
