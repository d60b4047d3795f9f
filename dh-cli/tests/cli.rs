//! Integration tests of the `dh` binary: every command on a built-in scenario, the JSON and
//! CSV interfaces, every kind of bad input (exit code 2, a message naming the problem, no
//! files written) and `dh reproduce --quick`.

use std::path::{Path, PathBuf};
use std::process::Output;

use serde_json::Value;

mod common;
use common::words;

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

const ENERGY_KEYS: [&str; 12] = [
    "supply_j",
    "returned_to_tank_j",
    "throttling_loss_j",
    "mechanical_work_j",
    "mechanical_work_out_j",
    "stored_change_j",
    "cavitation_floor_j",
    "friction_loss_j",
    "load_work_j",
    "balance_residual_j",
    "balance_residual_relative",
    "efficiency",
];

/// `v` is exactly a loop summary of the library's robust report (whose keys the facade's
/// `tests/robust.rs` pins): it reads back as one and writes back unchanged.
fn is_loop_summary(v: &Value) {
    let summary: dh_controllers::linear::LoopSummary =
        serde_json::from_value(v.clone()).unwrap_or_else(|e| panic!("{e}: {v}"));
    assert_eq!(&serde_json::to_value(summary).unwrap(), v);
}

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
        has_keys(p, &["omega_rad_per_s", "gain", "phase_deg"]);
    }
    let bw = b["bandwidth_minus90_rad_per_s"].as_f64().unwrap();
    assert!((150.0..320.0).contains(&bw), "bandwidth {bw}");
    assert!(d.text("out/b/bode.svg").starts_with("<svg"));
    assert_eq!(d.text("out/b/bode.csv").lines().count(), 4);
}

/// A coarse robust grid (16 plants, 120 frequencies, short steps) for the tests.
const COARSE_ROBUST: [&str; 12] = [
    "--set",
    "mass_points=2",
    "--set",
    "tau_points=2",
    "--set",
    "delay_points=2",
    "--set",
    "frequency.points=120",
    "--set",
    "velocity_step.duration_s=0.3",
    "--set",
    "position_step.duration_s=1.0",
];

/// `robust.json` without its wall time.
fn robust_json(d: &Dir, dir: &str) -> Value {
    let mut r = d.json(&format!("{dir}/robust.json"));
    r.as_object_mut().unwrap().remove("wall_s").unwrap();
    r
}

#[test]
fn robust_analyses_the_controller_of_a_scenario() {
    let d = Dir::new();
    let run = |args: &[&str], out: &str| {
        let mut a = vec!["robust", "-q"];
        a.extend_from_slice(args);
        a.extend_from_slice(&COARSE_ROBUST);
        a.extend_from_slice(&["--out", out]);
        d.ok(&a);
    };
    run(&[], "out/paper");
    // paper-250kg holds the paper's controller: the very same analysis.
    run(&["paper-250kg"], "out/250");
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
    run(&["kp20.toml"], "out/kp20");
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
    run(&["kp20.toml", "--set", "kp=25"], "out/kp25");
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
    run(&["velocity.toml"], "out/v");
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
    let mut args = vec!["robust", "--set", "mass_max=600"];
    args.extend_from_slice(&COARSE_ROBUST);
    args.extend_from_slice(&["--out", "out/r"]);
    let stdout = d.ok(&args);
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

#[test]
fn sweep_runs_the_whole_grid() {
    let d = Dir::new();
    let stdout = d.ok(&words(
        "sweep paper-250kg --vary plant.mass=250,500 --vary controller.n_cand=2:6:2 \
         --set run.duration=0.2 -j 2 --out out/w",
    ));
    assert!(stdout.contains("4 runs"));
    let csv = d.text("out/w/sweep.csv");
    let lines: Vec<&str> = csv.lines().collect();
    assert_eq!(lines.len(), 5);
    let header: Vec<&str> = lines[0].split(',').collect();
    for c in [
        "plant.mass",
        "controller.n_cand",
        "max_position_error_m",
        "reference_peak_velocity_m_per_s",
        "performance_index_s",
        "performance_index_simulated_peak_s",
        "max_valve_switching_frequency_hz",
        "supply_j",
        "throttling_loss_j",
        "efficiency",
    ] {
        assert!(header.contains(&c), "{c}");
    }
    let svg = d.text("out/w/sweep-switches.svg");
    assert!(svg.contains("valve switches") && svg.contains("</svg>"));
    assert!(lines[1].starts_with("0,250,2,"), "{}", lines[1]);
    assert!(lines[4].starts_with("3,500,6,"), "{}", lines[4]);
    let j = d.json("out/w/sweep.json");
    let runs = j["runs"].as_array().unwrap();
    assert_eq!(runs.len(), 4);
    for r in runs {
        has_keys(&r["metrics"], &METRIC_KEYS);
        has_keys(&r["values"], &["plant.mass", "controller.n_cand"]);
        assert!(r["error"].is_null());
    }
    assert_eq!(runs[3]["values"]["plant.mass"], 500);
}

#[test]
fn compare_times_two_builtins_one_after_the_other() {
    let d = Dir::new();
    let stdout = d.ok(&words(
        "compare binary-4x4-ncand binary-4x4-exhaustive --set run.duration=0.2 --out out/c",
    ));
    for h in [
        "name",
        "max error (mm)",
        "switches",
        "median",
        "p99",
        "max (us)",
    ] {
        assert!(stdout.contains(h), "{h} in the table:\n{stdout}");
    }
    assert!(stdout.contains("binary-4x4-ncand") && stdout.contains("binary-4x4-exhaustive"));
    let c = d.json("out/c/compare.json");
    has_keys(&c, &["variants", "overrides", "wall_s"]);
    assert_eq!(c["overrides"][0], "run.duration=0.2");
    let v = c["variants"].as_array().unwrap();
    assert_eq!(v.len(), 2);
    for (variant, name, controller) in [
        (&v[0], "binary-4x4-ncand", "n_cand_search"),
        (&v[1], "binary-4x4-exhaustive", "exhaustive_search"),
    ] {
        has_keys(
            variant,
            &["name", "source", "metrics", "step_time_us", "diagnostics"],
        );
        assert_eq!(variant["name"], name);
        assert_eq!(variant["source"], name);
        has_keys(&variant["metrics"], &METRIC_KEYS);
        let t = &variant["step_time_us"];
        has_keys(t, &["median", "p99", "max", "samples"]);
        // 0.2 s at 4 ms: 51 control samples, t = 0 included.
        assert_eq!(t["samples"], 51);
        let (median, p99, max) = (
            t["median"].as_f64().unwrap(),
            t["p99"].as_f64().unwrap(),
            t["max"].as_f64().unwrap(),
        );
        assert!(0.0 < median && median <= p99 && p99 <= max, "{t}");
        let diag = &variant["diagnostics"];
        has_keys(
            diag,
            &["plant", "velocity_filter", "controller", "outer_loop"],
        );
        assert_eq!(diag["controller"]["type"], controller);
        assert_eq!(diag["plant"]["type"], "cylinder");
    }
    let svg = d.text("out/c/compare.svg");
    assert!(svg.contains("<svg") && svg.contains("binary-4x4-exhaustive"));

    // A file and a built-in; the file's name differs, so they compare.
    let text = d.ok(&["scenario", "show", "paper-250kg"]);
    let mine = d.write(
        "mine.toml",
        &text.replace("name = \"paper-250kg\"", "name = \"mine\""),
    );
    d.ok(&[
        "compare",
        "-q",
        "paper-250kg",
        mine.to_str().unwrap(),
        "--set",
        "run.duration=0.05",
        "--no-plots",
        "--out",
        "out/f",
    ]);
    let c = d.json("out/f/compare.json");
    assert_eq!(c["variants"][1]["name"], "mine");
    assert_eq!(c["variants"][1]["source"], mine.to_str().unwrap());
    assert!(!d.join("out/f/compare.svg").exists());
}

#[test]
fn compare_refuses_one_variant_and_clashing_names() {
    let d = Dir::new();
    d.refuses(&["compare", "paper-250kg"], &["at least 2 scenarios"]);
    d.refuses(
        &["compare", "paper-250kg", "paper-250kg"],
        &["given twice", "names must differ"],
    );
    // A copy of a built-in keeps its name.
    let text = d.ok(&["scenario", "show", "paper-250kg"]);
    let copy = d.write("copy.toml", &text);
    d.refuses(
        &["compare", "paper-250kg", copy.to_str().unwrap()],
        &["both named `paper-250kg`", "copy.toml"],
    );
    d.refuses(
        &["compare", "paper-250kg", "paper-25kg"],
        &["did you mean `paper-250kg`"],
    );
    d.refuses(
        &[
            "compare",
            "paper-250kg",
            "paper-500kg",
            "--set",
            "plant.mas=1",
        ],
        &["did you mean `plant.mass`"],
    );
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
fn reproduce_quick_writes_the_report() {
    let d = Dir::new();
    let stdout = d.ok(&["reproduce", "--quick", "--out", "out/p"]);
    assert!(stdout.contains("QUICK"));
    let html = d.text("out/p/report.html");
    assert!(html.contains("QUICK MODE"));
    assert!(html.matches("<svg").count() >= 10, "figures inline");
    assert!(
        !html.contains("<img") && !html.contains("<?xml"),
        "self-contained"
    );
    let md = d.text("out/p/report.md");
    assert!(md.contains("| experiment | quantity | paper | measured | deviation | agreement |"));
    let r = d.json("out/p/results.json");
    assert_eq!(r["mode"], "quick");
    let rows = r["rows"].as_array().unwrap();
    assert!(rows.len() >= 12);
    for row in rows {
        has_keys(
            row,
            &[
                "experiment",
                "quantity",
                "paper",
                "measured",
                "deviation_percent",
            ],
        );
        assert!(row["measured"].is_number(), "{row}");
    }
    for needle in [
        "180 rad/s",
        "228 rad/s",
        "0.52 mm",
        "0.73 mm",
        "0.0023 s",
        "0.0032 s",
        "35 %",
    ] {
        assert!(md.contains(needle), "{needle} in the report");
    }
    for f in [
        "tracking-250kg/summary.json",
        "tracking-500kg/trace.csv",
        "bode-700mpa/bode.json",
        "bode-1200mpa/bode.svg",
        "robust/robust.json",
        "bode.svg",
    ] {
        assert!(d.join(&format!("out/p/{f}")).exists(), "{f}");
    }
}

#[test]
fn missing_scenarios_are_named() {
    let d = Dir::new();
    // The near miss, and the list of the built-ins.
    d.refuses(
        &["simulate", "paper-250k"],
        &[
            "paper-250k",
            "did you mean `paper-250kg`",
            "paper-force-700mpa",
        ],
    );
    d.refuses(
        &["simulate", "nowhere/mine.toml"],
        &["nowhere/mine.toml", "does not exist"],
    );
    d.refuses(&["bode", "missing.json"], &["missing.json"]);
}

#[test]
fn malformed_files_name_file_and_line() {
    let d = Dir::new();
    let good = d.ok(&["scenario", "show", "paper-250kg"]);
    let line_of = |l: &str| good.lines().position(|g| g == l).unwrap() + 1;
    // Each file: its name, how it is broken and what the error says.
    let cases = [
        (
            "broken.toml",
            good.replace("[plant]", "[plant"),
            vec![format!("broken.toml:{}:", line_of("[plant]"))],
        ),
        // A value of the wrong type in the file: the line of the key.
        (
            "typed.toml",
            good.replace("mass = 250.0", "mass = \"heavy\""),
            vec![
                format!("typed.toml:{}:", line_of("mass = 250.0")),
                "plant.mass".into(),
                "heavy".into(),
            ],
        ),
        // An unknown field in the file.
        (
            "field.toml",
            good.replace("mass = 250.0", "masss = 250.0"),
            vec!["unknown field `masss`".into(), "`mass`".into()],
        ),
        // Malformed JSON.
        (
            "broken.json",
            "{\"name\": \"x\",\n \"plant\": }".into(),
            vec!["broken.json:2:".into()],
        ),
    ];
    for (name, text, needles) in &cases {
        let p = d.write(name, text);
        let needles: Vec<&str> = needles.iter().map(String::as_str).collect();
        d.refuses(&["simulate", p.to_str().unwrap()], &needles);
    }
}

#[test]
fn unknown_plugin_types_list_the_known_ones() {
    let d = Dir::new();
    let good = d.ok(&["scenario", "show", "paper-250kg"]);
    let p = d.write(
        "t.toml",
        &good.replace("type = \"n_cand_search\"", "type = \"ncand\""),
    );
    d.refuses(
        &["simulate", p.to_str().unwrap()],
        &[
            "unknown variant `ncand`",
            "n_cand_search",
            "exhaustive_search",
        ],
    );
    d.refuses_set(
        "plant.friction.type=coulomb",
        &["`paper`", "`viscous`", "`none`"],
    );
    d.refuses_set(
        "velocity_filter.type=kalman",
        &["least_squares", "backward_difference"],
    );
}

#[test]
fn an_identifier_is_checked_whatever_the_mode() {
    // Mode `none` (the default) does not run the identifier, but a bad setting of one the
    // scenario describes is refused all the same.
    let d = Dir::new();
    d.refuses_set(
        "fault_handling.identifier={type=\"flow_balance\", change_points=65}",
        &["fault_handling.identifier", "change_points"],
    );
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

#[test]
fn bad_set_keys_and_values() {
    let d = Dir::new();
    for (command, set, needles) in [
        (
            "simulate",
            "plant.mas=300",
            &["unknown key `plant.mas`", "did you mean `plant.mass`"][..],
        ),
        (
            "simulate",
            "controller.ncand=3",
            &["did you mean `controller.n_cand`"],
        ),
        (
            "simulate",
            "plant.mass=heavy",
            &["plant.mass=heavy", "invalid type"],
        ),
        (
            "simulate",
            "controller.n_cand=2.5",
            &["controller.n_cand", "2.5"],
        ),
        ("simulate", "plant.mass", &["KEY=VALUE"]),
        (
            "simulate",
            "plant.bulk_modulus=nan",
            &["plant.bulk_modulus=nan", "finite"],
        ),
        (
            "simulate",
            "plant.bulk_modulus=inf",
            &["plant.bulk_modulus=inf", "finite"],
        ),
        (
            "simulate",
            "plant.bulk_modulus=-inf",
            &["plant.bulk_modulus=-inf", "finite"],
        ),
        ("robust", "mass_maxx=600", &["did you mean `mass_max`"]),
        (
            "robust",
            "uncertainty.mass.min=-5",
            &["uncertainty.mass.min", "-5"],
        ),
    ] {
        d.refuses(&[command, "--set", set], needles);
    }
}

#[test]
fn non_physical_values_name_the_field() {
    let d = Dir::new();
    for (set, field) in [
        ("plant.mass=-250", "plant.mass"),
        ("plant.mass=0", "plant.mass"),
        ("plant.bulk_modulus=0", "plant.bulk_modulus"),
        ("plant.bulk_modulus=-7", "plant.bulk_modulus"),
        (
            "controller.bulk_modulus_estimate=0",
            "controller.bulk_modulus_estimate",
        ),
        ("cylinder.dead_volume_a=0", "cylinder.dead_volume_a"),
        ("cylinder.dead_volume_b=-0.001", "cylinder.dead_volume_b"),
        ("plant.supply_pressure=0", "plant.supply_pressure"),
        ("controller.n_cand=0", "controller.n_cand"),
        ("trajectory.move_time=0", "trajectory.move_time"),
    ] {
        let value = set.split('=').nth(1).unwrap();
        let value = value.trim_start_matches('-').trim_end_matches(".0");
        d.refuses_set(set, &[field, value]);
    }
}

#[test]
fn valve_layouts_too_large_to_search_are_refused() {
    let d = Dir::new();
    for (scenario, set, needles) in [
        (
            "binary-4x4-exhaustive",
            "valve.*.bits=8",
            ["would need", "limit"],
        ),
        (
            "binary-4x4-ncand",
            "valve.pa.bits=24",
            ["valve.pa", "limit"],
        ),
    ] {
        d.refuses(&["simulate", scenario, "--set", set], &needles);
    }
}

#[test]
fn bad_command_options() {
    let d = Dir::new();
    for omega in ["0:100:3", "100:10:3", "10:100", "10:100:x"] {
        d.refuses(&["bode", "--omega", omega], &["--omega"]);
    }
    for (vary, needles) in [
        ("plant.mass=250,-1", &["plant.mass=-1", "plant.mass"][..]),
        ("plant.mas=1,2", &["did you mean `plant.mass`"]),
        ("plant.mass=1,nan", &["finite"]),
    ] {
        d.refuses(&["sweep", "paper-250kg", "--vary", vary], needles);
    }
    d.refuses(&["robust", "--config", "nope.toml"], &["nope.toml"]);
}

#[test]
fn an_unwritable_output_directory_fails_with_exit_code_1() {
    let d = Dir::new();
    d.write("file", "not a directory");
    let out = d.dh(&[
        "simulate",
        "-q",
        "--set",
        "run.duration=0.01",
        "--out",
        "file/sub",
    ]);
    assert_eq!(out.status.code(), Some(1));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("file/sub") && !err.contains("panicked"),
        "{err}"
    );
}

#[test]
fn unbounded_inputs_are_refused_before_any_work() {
    // A device that reads forever, a FIFO that blocks, far too many threads: exit 2 at once.
    let dir = tempfile::tempdir().unwrap();
    let fifo = dir.path().join("fifo.toml");
    let made = std::process::Command::new("mkfifo").arg(&fifo).status();
    let mut cases: Vec<(Vec<String>, &str)> = vec![
        (
            vec!["simulate".into(), "/dev/zero".into()],
            "not a regular file",
        ),
        (
            vec![
                "sweep".into(),
                "paper-250kg".into(),
                "-j".into(),
                "10000".into(),
                "--vary".into(),
                "plant.mass=250,300".into(),
            ],
            "--jobs",
        ),
    ];
    if made.map(|s| s.success()).unwrap_or(false) {
        cases.push((
            vec!["simulate".into(), fifo.display().to_string()],
            "not a regular file",
        ));
    }
    for (args, phrase) in cases {
        let out = std::process::Command::new(env!("CARGO_BIN_EXE_dh"))
            .args(&args)
            .arg("--out")
            .arg(dir.path().join("out"))
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{args:?}: {err}");
        assert!(err.contains(phrase), "{args:?}: {err}");
        assert!(!dir.path().join("out").exists());
    }
}

#[test]
fn sweep_ranges_are_exact() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("sweep");
    let status = std::process::Command::new(env!("CARGO_BIN_EXE_dh"))
        .args([
            "-q",
            "sweep",
            "paper-force-700mpa",
            "--set",
            "run.duration=0.02",
        ])
        .args(["--vary", "plant.encoder_resolution=1e-10:4e-10:4", "--out"])
        .arg(&out)
        .status()
        .unwrap();
    assert!(status.success());
    let csv = std::fs::read_to_string(out.join("sweep.csv")).unwrap();
    let values: Vec<f64> = csv
        .lines()
        .skip(1)
        .map(|l| l.split(',').nth(1).unwrap().parse().unwrap())
        .collect();
    // Four distinct values, not four zeros rounded to 9 decimals.
    assert_eq!(values, [1e-10, 2e-10, 3e-10, 4e-10]);
}

#[test]
fn a_huge_range_is_refused_before_it_is_built() {
    let dir = tempfile::tempdir().unwrap();
    let t0 = std::time::Instant::now();
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_dh"))
        .args([
            "sweep",
            "paper-250kg",
            "--vary",
            "plant.mass=250:500:100000000",
            "--out",
        ])
        .arg(dir.path().join("out"))
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(
        err.contains("100000000") && err.contains("100000 runs"),
        "{err}"
    );
    // No gigabytes of values first: the refusal is immediate.
    assert!(t0.elapsed().as_secs_f64() < 5.0);
}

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
