//! What the binary's test files share: running `dh` and writing its command lines.

// Each test file uses what it needs.
#![allow(dead_code)]

use std::path::Path;
use std::process::{Command, ExitCode, Output};

/// Runs `dh ARGS` in `dir`.
pub fn dh(dir: &Path, args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_dh"))
        .args(args)
        .current_dir(dir)
        .env_remove("RUST_BACKTRACE")
        .output()
        .expect("the dh binary runs")
}

/// The names in the directory `dir`, sorted.
pub fn names(dir: &Path) -> Vec<String> {
    let mut v: Vec<String> = std::fs::read_dir(dir)
        .unwrap_or_else(|e| panic!("{}: {e}", dir.display()))
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    v.sort();
    v
}

/// The words of a command line, split at white space (no argument here contains any).
pub fn words(line: &str) -> Vec<&str> {
    line.split_whitespace().collect()
}

/// A small robust uncertainty grid, as `--set` arguments: the 16 corners of mass, tau_A,
/// tau_B and delay, for speed.
pub const SMALL_ROBUST_GRID: [&str; 6] = [
    "--set",
    "mass_points=2",
    "--set",
    "tau_points=2",
    "--set",
    "delay_points=2",
];

/// Runs `dh -q --no-progress ARGS` in this process (`dh_cli::run_from`, the route of a `dh`
/// of one's own, so the test's plug-ins are linked); a panic is exit 101, as the binary's.
pub fn in_process(args: &[&str]) -> ExitCode {
    let mut all = vec!["dh", "-q", "--no-progress"];
    all.extend_from_slice(args);
    std::panic::catch_unwind(|| dh_cli::run_from(&all)).unwrap_or(ExitCode::from(101))
}

/// Writes the scenario `doc`, named `name`, to `DIR/NAME.toml`; returns its path.
pub fn write_scenario(dir: &Path, name: &str, doc: &toml::Table) -> String {
    let mut doc = doc.clone();
    doc.insert("name".to_owned(), name.into());
    let path = dir.join(format!("{name}.toml"));
    std::fs::write(&path, toml::to_string(&doc).unwrap()).unwrap();
    path.to_str().unwrap().to_owned()
}

/// [`in_process`] `simulate FILE --no-plots --out OUT`.
pub fn simulate_in_process(file: &str, out: &Path) -> ExitCode {
    in_process(&[
        "simulate",
        file,
        "--no-plots",
        "--out",
        out.to_str().unwrap(),
    ])
}
