//! Bad input: exit code 2, a message naming the problem, no files written (exit 1 for
//! an output directory that cannot be written).

use crate::common::words;
use crate::Dir;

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
            "needs a `dh` binary that links it (docs/plugins.md",
        ],
    );
    d.refuses_set(
        "plant.friction.type=coulomb",
        &["`paper`", "`viscous`", "`none`", "docs/plugins.md"],
    );
    // A whole table with an unknown field: that field is named, with the one meant.
    d.refuses_set(
        "plant.friction={type=\"paper\", coulomb=1}",
        &[
            "unknown key `plant.friction.coulomb`",
            "`plant.friction.coulomb_force`",
        ],
    );
    // Not a plug-in's type: no plug-in hint.
    let e = d.bad(&[
        "simulate",
        "--set",
        "fault_handling.mode=sometimes",
        "--out",
        "out",
    ]);
    assert!(e.contains("unknown variant `sometimes`"), "{e}");
    assert!(!e.contains("plugins.md"), "{e}");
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
fn bad_set_keys_and_values() {
    // Each row: a command line, its `--set` and what the refusal must say.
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
        // A table the scenario type does not have: unknown, not "add the table whole".
        ("bode", "bode.bisection_steps=65", &["unknown key `bode`"]),
        (
            "robust",
            "outer_loop.integrator_limit=0",
            &[
                "unknown key `outer_loop`",
                "keys of the robust configuration",
            ],
        ),
        // One it has that the scenario leaves out: added whole.
        (
            "simulate paper-force-700mpa",
            "outer_loop.gain=3",
            &[
                "there is no `outer_loop` here",
                "add the missing table whole",
            ],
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
        // Refused when built, not failing the run at t = 0 (exit 1).
        (
            "simulate",
            "controller.bulk_modulus_estimate=1e308",
            &["controller.bulk_modulus_estimate", "1e12 Pa"],
        ),
        ("robust", "mass_maxx=600", &["did you mean `mass_max`"]),
        (
            "robust",
            "uncertainty.mass.min=-5",
            &["uncertainty.mass.min", "-5"],
        ),
        // Valve layouts too large to search: 4 x 9 bits, 2^36 combinations, above
        // MAX_EXHAUSTIVE_COMBINATIONS = 2^32 (4 x 8 bits is accepted: below).
        (
            "simulate binary-4x4-exhaustive",
            "valve.*.bits=9",
            &[
                "`controller` would need 68719476736 pairs of side candidates (262144 x 262144) \
                 to search, more than the limit of 4294967296; search N_cand candidates a side \
                 instead: `type = \"n_cand_search\"` (`--set controller.type=n_cand_search`)",
                "more than the limit of 4294967296",
            ],
        ),
        (
            "simulate binary-4x4-ncand",
            "valve.pa.bits=24",
            &["valve.pa", "limit"],
        ),
        // More valves than a DFCU may have: counted as valves.
        (
            "simulate binary-4x4-ncand",
            "valve.pa.bits=65",
            &["`valve.pa.bits` would need 65 valves, more than the limit of 64"],
        ),
    ] {
        let mut args = words(command);
        args.extend(["--set", set]);
        d.refuses(&args, needles);
    }
}

#[test]
fn the_largest_exhaustive_layout_is_accepted() {
    // 4 x 8 bits: 2^32 combinations, MAX_EXHAUSTIVE_COMBINATIONS itself (one bit more is
    // refused in `bad_set_keys_and_values`); one control sample is enough to build and run.
    let d = Dir::new();
    d.ok(&[
        "simulate",
        "-q",
        "binary-4x4-exhaustive",
        "--set",
        "valve.*.bits=8",
        "--set",
        "run.duration=0.004",
        "--no-plots",
        "--out",
        "out",
    ]);
    assert!(d.join("out/summary.json").exists());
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
        // 1e308 / 1e-3 sensor samples a control sample is infinite, which passed the
        // check of a whole number of them; the run then failed with a non-finite force
        // reference (exit 1) instead of being refused.
        ("run.sample_time=1e308", "run.sensor_period"),
    ] {
        let value = set.split('=').nth(1).unwrap();
        let value = value.trim_start_matches('-').trim_end_matches(".0");
        d.refuses_set(set, &[field, value]);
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

/// Of two random keys only the integer one cannot take a real number: the message names it
/// and not the other (it named both).
#[test]
fn a_random_key_that_takes_no_real_number_is_named_alone() {
    let d = Dir::new();
    let args = [
        "sweep",
        "paper-250kg",
        "--vary",
        "controller.switch_weight=normal:5:1",
        "--vary",
        "controller.n_cand=uniform:1:5",
        "--samples",
        "2",
        "--set",
        "run.duration=0.1",
        "--out",
        "out",
    ];
    let e = d.bad(&args);
    assert!(
        e.contains("--vary controller.n_cand: a random key must take a real number"),
        "{e}"
    );
    assert!(e.contains("controller.n_cand=3.5"), "{e}");
    assert!(!e.contains("switch_weight"), "{e}");
    // The other order: still n_cand alone.
    let mut swapped = args;
    swapped.swap(3, 5);
    let e = d.bad(&swapped);
    assert!(
        e.contains("--vary controller.n_cand: a random key must take a real number"),
        "{e}"
    );
    assert!(!e.contains("switch_weight"), "{e}");
}

/// An `--out` that cannot be created is an I/O failure (exit 1, as docs/cli.md classes an
/// output that cannot be written), not a panic, and the message names `--out` (an outside
/// user found it did not), also under `-q`.
#[test]
fn an_unwritable_output_directory_fails_with_exit_code_1_naming_out() {
    let d = Dir::new();
    d.write("afile", "not a directory");
    for quiet in [&[][..], &["-q"]] {
        let mut args = vec!["simulate"];
        args.extend(quiet);
        args.extend(["--set", "run.duration=0.05", "--out", "afile/sub"]);
        let out = d.dh(&args);
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(1), "dh {args:?}: {err}");
        assert!(
            err.contains("the output directory (--out) `afile/sub`") && !err.contains("panicked"),
            "dh {args:?}: {err}"
        );
    }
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
fn a_closed_stderr_is_not_a_panic() {
    // `dh ... 2>&1 | head -c 100`: the error line (here about 180 kB: the value is repeated)
    // fills the pipe, the reader goes away, and eprintln! panicked on EPIPE (exit 101).
    use std::process::{Command, Stdio};
    let d = tempfile::tempdir().unwrap();
    let value = format!("{}{}", "[".repeat(30_000), "]".repeat(30_000));
    let mut child = Command::new(env!("CARGO_BIN_EXE_dh"))
        .current_dir(d.path())
        .args(["-q", "simulate", "--set", &format!("plant.mass={value}")])
        .args(["--out", "out"])
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    drop(child.stderr.take());
    let status = child.wait().unwrap();
    assert_eq!(status.code(), Some(2));
}

#[test]
fn numbers_out_of_range_name_the_key_and_the_range() {
    // An outside user's report: an integer beyond 64 bits read as a string ("invalid type:
    // string"), a float beyond f64 in a file named only the line.
    let d = Dir::new();
    let big = "99999999999999999999999";
    for key in ["plant.mass", "valve.pa.count"] {
        d.refuses_set(
            &format!("{key}={big}"),
            &[
                &format!("--set {key}={big}: `{key}`: {big} is out of range"),
                "64-bit integer",
                "1e23",
            ],
        );
    }
    d.refuses_set(
        "plant.mass=-1e400",
        &["`plant.mass`: -1e400 is out of range", "1.8e308"],
    );
    d.refuses(
        &[
            "sweep",
            "paper-250kg",
            "--vary",
            &format!("plant.mass=250,{big}"),
        ],
        &[&format!("`plant.mass`: {big} is out of range")],
    );
    // In a file: the file, line and column, and the dotted key, in a table and in an
    // inline table.
    let good = d.ok(&["scenario", "show", "paper-250kg"]);
    let line_of = |l: &str| good.lines().position(|g| g == l).unwrap() + 1;
    let mass = line_of("mass = 250.0");
    let cases = [
        ("mass = 1e400", "1e400", "plant.mass", "1.8e308"),
        (
            &*format!("mass = {big}"),
            big,
            "plant.mass",
            "64-bit integer",
        ),
        (
            "mass = 250.0\nload = { type = \"constant\", force = 2e999 }",
            "2e999",
            "plant.load.force",
            "1.8e308",
        ),
    ];
    for (i, (edit, number, key, why)) in cases.iter().enumerate() {
        let name = format!("big{i}.toml");
        let text = good.replacen("mass = 250.0", edit, 1);
        let text = if key.ends_with("force") {
            // The load table written inline instead.
            text.replace("\n[plant.load]\ntype = \"constant\"\nforce = 0.0\n", "\n")
        } else {
            text
        };
        let p = d.write(&name, &text);
        let line = if key.ends_with("force") {
            mass + 1
        } else {
            mass
        };
        d.refuses(
            &["simulate", p.to_str().unwrap()],
            &[
                &format!("{name}:{line}:"),
                &format!("{number} is out of range"),
                why,
                &format!("(at `{key}`)"),
            ],
        );
    }
}

#[test]
fn errors_of_a_scenario_file_name_its_path() {
    // Several files of one scenario name: the message says which file.
    let d = Dir::new();
    let good = d.ok(&["scenario", "show", "paper-250kg"]);
    let p = d.write("heavy.toml", &good.replace("mass = 250.0", "mass = -5.0"));
    let p = p.to_str().unwrap();
    d.refuses(
        &["simulate", p],
        &[&format!(
            "scenario `paper-250kg` in `{p}`: invalid value for `plant.mass`"
        )],
    );
    d.refuses(
        &["compare", p, "paper-500kg"],
        &[&format!("scenario `paper-250kg` in `{p}`")],
    );
    // A built-in is named as before.
    d.refuses_set(
        "plant.mass=-5",
        &["scenario `paper-250kg`: invalid value for `plant.mass`"],
    );
}
