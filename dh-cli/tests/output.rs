//! Bounded work and whole output directories, through the `dh` binary: work beyond the
//! documented limits is refused at once (exit 2, the key named), a folder dh did not make
//! is never replaced, two runs into one `--out` never mix, SIGTERM at any moment leaves the
//! old directory or the new one and no temporaries, and a rerun replaces every file.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

mod common;
use common::{dh, names};

fn spawn(dir: &Path, args: &[&str]) -> Child {
    Command::new(env!("CARGO_BIN_EXE_dh"))
        .args(args)
        .current_dir(dir)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .expect("the dh binary starts")
}

/// The arguments of a quiet `dh simulate` of the default scenario with the override `set`,
/// without plots, into `out`.
fn quiet_run(set: &str) -> [&str; 7] {
    ["-q", "simulate", "--set", set, "--no-plots", "--out", "out"]
}

#[test]
fn work_beyond_the_limits_is_refused_at_once() {
    let d = tempfile::tempdir().unwrap();
    let cases: &[(&[&str], &[&str])] = &[
        // The step count of 4 s at 1e-308 s saturated, and the run never ended; the
        // saturated count is a lower bound, and says so.
        (
            &["simulate", "--set", "plant.integration_step=1e-308"],
            &[
                "`plant.integration_step`",
                "at least 7.379e22 integration steps",
                "at least 1.845e19 plant steps each",
                "1000000000",
            ],
        ),
        // ~200 GB of trace reserved up front.
        (
            &["simulate", "paper-250kg", "--set", "run.duration=999999"],
            &["`run.duration`", "integration steps", "limit"],
        ),
        (
            &["simulate", "--set", "run.sensor_period=1e-9"],
            &["`run.sensor_period`", "sensor samples", "limit"],
        ),
        // Samples beyond a 64-bit float: the count was printed as an empty string.
        (
            &["simulate", "--set", "run.duration=1.7e308"],
            &["`run.duration`", "would take inf sensor samples", "limit"],
        ),
        (
            &[
                "simulate",
                "paper-force-700mpa",
                "--set",
                "trajectory.length=1e6",
            ],
            &["`trajectory`", "the trajectory's duration", "limit"],
        ),
        // Within the step limit, but ten million rows are too many for one trace (no
        // friction, which 1 ms steps would not resolve).
        (
            &[
                "simulate",
                "--set",
                "run.duration=20000",
                "--set",
                "plant.integration_step=1e-3",
                "--set",
                "plant.friction={type = \"none\"}",
            ],
            &["`run.trace_every`", "rows", "at least 3"],
        ),
        // Two frequencies whose periods are hours long.
        (
            &["bode", "--omega", "1e-4:1e-3:2"],
            &["--omega", "`bode.omegas`", "rad/s a point simulates"],
        ),
        // A fitted window of inf s: the error named `trajectory.length`, a key never set.
        (
            &["bode", "--fit-time", "1e308", "--omega", "100:300:3"],
            &["`bode.omegas`", "a point simulates inf s", "--fit-time"],
        ),
        // A bisection of a million steps, more than can ever split a bracket.
        (
            &["bode", "--bisection-steps", "1000000"],
            &[
                "`bode.bisection_steps`",
                "must be at most 64",
                "adjacent floats",
            ],
        ),
        // A bisection whose steps, each a point of 1000 s, make most of the work: named,
        // not the grid, with what fits.
        (
            &[
                "bode",
                "--bisection-steps",
                "64",
                "--fit-time",
                "1000",
                "--omega",
                "100:101:2",
            ],
            &[
                "`bode.bisection_steps`",
                "64 bisection steps",
                "bisection steps fit",
            ],
        ),
        // The bisection never ended.
        (
            &["robust", "--set", "gain_tolerance=1e-16"],
            &["`gain_tolerance`", "bisection steps", "50"],
        ),
        (
            &["robust", "--set", "frequency.points=1000000"],
            &["`frequency.points`", "responses"],
        ),
        (
            &[
                "robust",
                "--set",
                "series=all",
                "--set",
                "mass_points=20",
                "--set",
                "velocity_step.output_step_s=25e-6",
            ],
            &["`series`", "samples"],
        ),
    ];
    for (args, needles) in cases {
        let t0 = Instant::now();
        let mut a = args.to_vec();
        a.extend_from_slice(&["--out", "out"]);
        let out = dh(d.path(), &a);
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "dh {a:?}: {err}");
        for n in *needles {
            assert!(err.contains(n), "dh {a:?}: `{n}` in {err}");
        }
        assert!(
            t0.elapsed() < Duration::from_secs(10),
            "dh {a:?} took {:?}",
            t0.elapsed()
        );
        assert!(names(d.path()).is_empty(), "dh {a:?} wrote something");
    }
}

#[test]
fn a_long_run_with_a_large_trace_every_is_accepted() {
    // 20,000 s at 1 ms: 8e8 integration steps, within the limit; 201 trace rows. Checked
    // (built), not run.
    let d = tempfile::tempdir().unwrap();
    let out = dh(
        d.path(),
        &[
            "scenario",
            "check",
            "paper-250kg",
            "--set",
            "run.duration=20000",
            "--set",
            "run.trace_every=100000",
        ],
    );
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{err}");
}

#[test]
fn the_streamed_trace_is_the_trace_of_the_run() {
    // dh simulate writes trace.csv row by row; the library renders it from the trace in
    // memory. Byte for byte the same, thinned or not.
    let d = tempfile::tempdir().unwrap();
    for every in ["1", "7"] {
        let sets = [
            "run.duration=0.3".to_owned(),
            format!("run.trace_every={every}"),
        ];
        let resolved = dh_cli::scenario::load("paper-500kg", &sets).unwrap();
        let done = dh_cli::commands::simulate::simulate(resolved).unwrap();
        let expected = dh_cli::output::trace_csv(&done.result.trace).unwrap();
        let out = dh(
            d.path(),
            &[
                "-q",
                "simulate",
                "paper-500kg",
                "--set",
                &sets[0],
                "--set",
                &sets[1],
                "--out",
                "out",
            ],
        );
        assert!(out.status.success());
        let written = std::fs::read(d.path().join("out/trace.csv")).unwrap();
        assert_eq!(written, expected, "trace_every = {every}");
    }
}

#[test]
fn a_folder_not_made_by_dh_is_refused_never_wiped() {
    let d = tempfile::tempdir().unwrap();
    std::fs::write(d.path().join("notes.txt"), "mine").unwrap();
    std::fs::create_dir(d.path().join("mine")).unwrap();
    std::fs::write(d.path().join("mine/data.csv"), "1,2").unwrap();
    let args = |out: &str| {
        [
            "simulate",
            "--set",
            "run.duration=0.02",
            "--no-plots",
            "--out",
        ]
        .iter()
        .map(|s| s.to_string())
        .chain([out.to_owned()])
        .collect::<Vec<_>>()
    };
    for out in [".", "mine", "notes.txt"] {
        let a = args(out);
        let a: Vec<&str> = a.iter().map(String::as_str).collect();
        let o = dh(d.path(), &a);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "--out {out}: {err}");
        assert!(err.contains("--out"), "{err}");
        assert_eq!(names(d.path()), ["mine", "notes.txt"], "--out {out}");
        assert_eq!(names(&d.path().join("mine")), ["data.csv"]);
    }
    assert!(
        String::from_utf8_lossy(&dh(d.path(), &["simulate", "--out", "."]).stderr)
            .contains("was not made by dh")
    );
    // An empty directory is fine, and then it is dh's.
    std::fs::create_dir(d.path().join("empty")).unwrap();
    for _ in 0..2 {
        let a = args("empty");
        let a: Vec<&str> = a.iter().map(String::as_str).collect();
        assert!(dh(d.path(), &a).status.success());
        assert_eq!(
            names(&d.path().join("empty")),
            [".dh-output", "scenario.toml", "summary.json", "trace.csv"]
        );
    }
    assert_eq!(names(d.path()), ["empty", "mine", "notes.txt"]);
}

#[test]
fn a_rerun_replaces_every_file() {
    let d = tempfile::tempdir().unwrap();
    let run = |plots: bool| {
        let mut a = vec!["-q", "simulate", "--set", "run.duration=0.05", "--out", "o"];
        if !plots {
            a.push("--no-plots");
        }
        assert!(dh(d.path(), &a).status.success());
        names(&d.path().join("o"))
    };
    assert!(run(true).iter().any(|n| n.ends_with(".svg")));
    let second = run(false);
    assert!(!second.iter().any(|n| n.ends_with(".svg")), "{second:?}");
    assert_eq!(names(d.path()), ["o"]);
}

/// Which run wrote the directory `dir`, from its summary, checked against its other files:
/// the duration of the run (`run.duration=...` in the overrides), the same in
/// `scenario.toml`, and the rows of `trace.csv` that duration makes.
fn run_of(dir: &Path) -> String {
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap();
    let over = summary["overrides"][0].as_str().unwrap().to_owned();
    let seconds: f64 = over.trim_start_matches("run.duration=").parse().unwrap();
    let toml = std::fs::read_to_string(dir.join("scenario.toml")).unwrap();
    assert!(
        toml.contains(&format!("duration = {seconds}")),
        "{}: scenario.toml of another run",
        dir.display()
    );
    let rows = std::fs::read_to_string(dir.join("trace.csv"))
        .unwrap()
        .lines()
        .count();
    let expected = (seconds * 1e3).round() as usize + 2;
    assert_eq!(
        rows,
        expected,
        "{}: trace.csv of another run",
        dir.display()
    );
    over
}

#[test]
fn two_runs_into_one_directory_never_mix() {
    let d = tempfile::tempdir().unwrap();
    for round in 0..3 {
        let a = quiet_run("run.duration=0.3");
        let b = quiet_run("run.duration=0.2");
        let (pa, pb) = (spawn(d.path(), &a), spawn(d.path(), &b));
        let (oa, ob) = (
            pa.wait_with_output().unwrap(),
            pb.wait_with_output().unwrap(),
        );
        let codes = [oa.status.code(), ob.status.code()];
        assert!(codes.contains(&Some(0)), "round {round}: {codes:?}");
        for o in [&oa, &ob] {
            if o.status.code() != Some(0) {
                assert_eq!(o.status.code(), Some(2));
                let err = String::from_utf8_lossy(&o.stderr);
                assert!(err.contains("another dh run"), "{err}");
            }
        }
        let who = run_of(&d.path().join("out"));
        assert!(who.starts_with("run.duration=0."), "{who}");
        assert_eq!(
            names(&d.path().join("out")),
            [".dh-output", "scenario.toml", "summary.json", "trace.csv"]
        );
        assert_eq!(names(d.path()), ["out"], "round {round}: temporaries left");
    }
}

#[cfg(unix)]
#[test]
fn sigterm_leaves_the_old_or_the_new_directory() {
    let d = tempfile::tempdir().unwrap();
    let old = quiet_run("run.duration=0.1");
    assert!(dh(d.path(), &old).status.success());
    let new = [
        "-q",
        "simulate",
        "--set",
        "run.duration=0.8",
        "--out",
        "out",
    ];
    let t0 = Instant::now();
    assert!(dh(d.path(), &new).status.success());
    let whole = t0.elapsed();
    assert!(dh(d.path(), &old).status.success());
    let mut seen = Vec::new();
    // From before the handler is installed to after the run: 12 moments over 1.4 runs,
    // then one after the run has surely ended.
    for k in 0..13u32 {
        let delay = whole * k / 8;
        let mut child = spawn(d.path(), &new);
        if k < 12 {
            std::thread::sleep(delay);
        } else {
            let t = Instant::now();
            while child.try_wait().unwrap().is_none() && t.elapsed() < Duration::from_secs(60) {
                std::thread::sleep(Duration::from_millis(5));
            }
        }
        let killed = k < 12
            && Command::new("kill")
                .args(["-TERM", &child.id().to_string()])
                .status()
                .unwrap()
                .success();
        let out = child.wait_with_output().unwrap();
        use std::os::unix::process::ExitStatusExt;
        let status = out.status;
        assert!(
            status.code() == Some(143)
                || status.code() == Some(0)
                || status.signal() == Some(15)
                || !killed,
            "{delay:?}: {status:?} {}",
            String::from_utf8_lossy(&out.stderr)
        );
        if status.code() == Some(143) {
            // A batch log says why the run stopped.
            let err = String::from_utf8_lossy(&out.stderr);
            assert!(err.contains("dh: stopped by SIGTERM (exit 143)"), "{err}");
        }
        let dir: PathBuf = d.path().join("out");
        let who = run_of(&dir);
        let svgs = names(&dir).iter().filter(|n| n.ends_with(".svg")).count();
        match who.as_str() {
            "run.duration=0.1" => assert_eq!(svgs, 0, "{delay:?}: old files with new plots"),
            "run.duration=0.8" => assert_eq!(svgs, 5, "{delay:?}: new files without plots"),
            other => panic!("{other}"),
        }
        assert_eq!(names(d.path()), ["out"], "{delay:?}: temporaries left");
        seen.push((delay, status.code(), who.clone()));
        if who == "run.duration=0.8" {
            // Back to the old one for the next moment.
            assert!(dh(d.path(), &old).status.success());
        }
    }
    eprintln!("moments (delay, exit code, directory): {seen:?}");
    // Both outcomes occurred: the signal came before and after the swap.
    assert!(seen.iter().any(|s| s.2 == "run.duration=0.1"), "{seen:?}");
    assert!(seen.iter().any(|s| s.2 == "run.duration=0.8"), "{seen:?}");
}

#[test]
fn the_work_estimate_is_the_work_of_the_run() {
    // The paper's run: 4,000 sensor periods of 40 RK4 steps. The break points at valve
    // switches add a few steps; the estimate leaves them out.
    let resolved = dh_cli::scenario::load("paper-250kg", &["run.duration=1.5"]).unwrap();
    let mut sim = resolved.build().unwrap();
    assert_eq!(sim.integration_steps(), 1500 * 40);
    sim.run_into(&mut NoObserver, &mut dh_core::trace::Discard)
        .unwrap();
    let taken = sim
        .diagnostics()
        .plant
        .iter()
        .find(|(n, _)| n == "integration_steps")
        .unwrap()
        .1 as u64;
    assert!(taken >= sim.integration_steps(), "{taken}");
    assert!(taken < sim.integration_steps() * 11 / 10, "{taken}");
}

struct NoObserver;

impl dh_core::RunObserver for NoObserver {}

/// `dh faults` holds its output directory from before its first run, as the other commands
/// do: the lock is there while the map runs, and a second map into the same `--out` is
/// refused at once (both went ahead, and the refusal of a folder not made by dh came only
/// after every run).
#[test]
fn a_fault_map_holds_its_output_while_it_runs() {
    let d = tempfile::tempdir().unwrap();
    let map = [
        "-q",
        "faults",
        "paper-250kg",
        "--kind",
        "stuck_closed,stuck_open",
        "--handling",
        "none,known",
        "-j",
        "1",
        "--out",
        "f",
    ];
    let mut first = spawn(d.path(), &map);
    let lock = d.path().join("f.dh-lock");
    let t = Instant::now();
    while !lock.exists() && t.elapsed() < Duration::from_secs(60) {
        std::thread::sleep(Duration::from_millis(5));
    }
    let running = first.try_wait().unwrap().is_none();
    assert!(lock.exists(), "no lock while the map runs");
    let second = dh(d.path(), &map);
    let err = String::from_utf8_lossy(&second.stderr);
    if running {
        assert_eq!(second.status.code(), Some(2), "{err}");
        assert!(err.contains("--out"), "{err}");
    }
    let _ = Command::new("kill")
        .args(["-TERM", &first.id().to_string()])
        .status();
    let out = first.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("dh: stopped by SIGTERM (exit 143)"), "{err}");
    assert_eq!(names(d.path()), Vec::<String>::new(), "temporaries left");
}
