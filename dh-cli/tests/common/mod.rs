//! What the binary's test files share: running `dh` and writing its command lines.

// Each test file uses what it needs.
#![allow(dead_code)]

use std::path::Path;
use std::process::{Command, Output};

/// Runs `dh ARGS` in `dir`.
pub fn dh(dir: &Path, args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_dh"))
        .args(args)
        .current_dir(dir)
        .env_remove("RUST_BACKTRACE")
        .output()
        .expect("the dh binary runs")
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
