//! Integration tests of the `dh` binary: every command on a built-in scenario, the JSON and
//! CSV interfaces, every kind of bad input (exit code 2, a message naming the problem, no
//! files written) and `dh reproduce --quick`.

use std::path::{Path, PathBuf};
use std::process::Output;

use serde_json::Value;

#[path = "../common/mod.rs"]
mod common;

// The topics, in one test binary (one link).
mod analysis;
mod bad_input;
mod compare;
mod faults;
mod outside_user;
mod reproduce;
mod scenarios;
mod simulate;
mod sweep;

/// A scratch directory that the binary runs in.
struct Dir(tempfile::TempDir);

impl Dir {
    fn new() -> Self {
        Self(tempfile::tempdir().expect("a temporary directory"))
    }

    fn path(&self) -> &Path {
        self.0.path()
    }

    fn join(&self, p: &str) -> PathBuf {
        self.0.path().join(p)
    }

    fn write(&self, name: &str, text: &str) -> PathBuf {
        let p = self.join(name);
        std::fs::write(&p, text).unwrap();
        p
    }

    /// Runs `dh ARGS` here.
    fn dh(&self, args: &[&str]) -> Output {
        common::dh(self.path(), args)
    }

    /// Runs `dh ARGS` and expects success.
    fn ok(&self, args: &[&str]) -> String {
        let out = self.dh(args);
        assert!(
            out.status.success(),
            "dh {args:?} failed with {:?}:\n{}",
            out.status.code(),
            String::from_utf8_lossy(&out.stderr)
        );
        String::from_utf8(out.stdout).unwrap()
    }

    /// Runs `dh ARGS`, expects exit code 2 and no output directory `out`, and returns
    /// stderr.
    fn bad(&self, args: &[&str]) -> String {
        let out = self.dh(args);
        let err = String::from_utf8_lossy(&out.stderr).into_owned();
        assert_eq!(out.status.code(), Some(2), "dh {args:?}: {err}");
        assert!(!err.contains("panicked"), "dh {args:?} panicked: {err}");
        assert!(
            !self.join("out").exists(),
            "dh {args:?} wrote output although it failed"
        );
        assert!(err.starts_with("error: "), "{err}");
        err
    }

    /// Runs `dh ARGS --out out`, expects the refusal that [`Dir::bad`] checks, and that
    /// the message contains every one of `needles`.
    fn refuses(&self, args: &[&str], needles: &[&str]) {
        let mut args = args.to_vec();
        args.extend_from_slice(&["--out", "out"]);
        let e = self.bad(&args);
        for n in needles {
            assert!(e.contains(n), "dh {args:?}: `{n}` in {e}");
        }
    }

    /// `dh simulate --set SET` (on the default scenario) is refused with `needles`.
    fn refuses_set(&self, set: &str, needles: &[&str]) {
        self.refuses(&["simulate", "--set", set], needles);
    }

    fn json(&self, p: &str) -> Value {
        let text = std::fs::read_to_string(self.join(p)).unwrap_or_else(|e| panic!("{p}: {e}"));
        serde_json::from_str(&text).unwrap_or_else(|e| panic!("{p}: {e}"))
    }

    fn text(&self, p: &str) -> String {
        std::fs::read_to_string(self.join(p)).unwrap_or_else(|e| panic!("{p}: {e}"))
    }
}

/// The shipped text of the built-in scenario `name`.
fn shipped(name: &str) -> String {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios");
    std::fs::read_to_string(dir.join(format!("{name}.toml"))).unwrap()
}

fn keys(v: &Value) -> Vec<&str> {
    v.as_object()
        .unwrap_or_else(|| panic!("not an object: {v}"))
        .keys()
        .map(String::as_str)
        .collect()
}

fn has_keys(v: &Value, expected: &[&str]) {
    let k = keys(v);
    for e in expected {
        assert!(k.contains(e), "missing key `{e}` in {k:?}");
    }
}

const BUILTINS: [&str; 6] = [
    "paper-250kg",
    "paper-500kg",
    "paper-force-700mpa",
    "paper-force-1200mpa",
    "binary-4x4-ncand",
    "binary-4x4-exhaustive",
];

const METRIC_KEYS: [&str; 12] = [
    "max_position_error_m",
    "rms_position_error_m",
    "peak_velocity_m_per_s",
    "reference_peak_velocity_m_per_s",
    "performance_index_s",
    "performance_index_simulated_peak_s",
    "max_force_error_n",
    "valve_switches",
    "valve_switches_per_valve",
    "max_valve_switching_frequency_hz",
    "min_valve_switch_interval_s",
    "energy",
];

const ENERGY_KEYS: [&str; 16] = [
    "supply_j",
    "returned_to_tank_j",
    "throttling_loss_j",
    "mechanical_work_j",
    "mechanical_work_out_j",
    "stored_change_j",
    "cavitation_floor_j",
    "friction_loss_j",
    "load_work_j",
    "kinetic_change_j",
    "end_stop_loss_j",
    "friction_hold_loss_j",
    "mechanical_residual_j",
    "balance_residual_j",
    "balance_residual_relative",
    "efficiency",
];
