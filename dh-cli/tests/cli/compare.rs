//! `dh compare`: timing built-ins one after the other, and its refusals.

use crate::common::words;
use crate::{has_keys, Dir, METRIC_KEYS};

#[test]
fn compare_times_two_builtins_one_after_the_other() {
    let d = Dir::new();
    let stdout = d.ok(&words(
        "compare binary-4x4-ncand binary-4x4-exhaustive --set run.duration=0.2 --out out/c",
    ));
    for h in [
        "name",
        "max error (mm)",
        "max force error (N)",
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
    // A `--set` one variant lacks names that variant.
    d.refuses(
        &[
            "compare",
            "paper-250kg",
            "paper-force-700mpa",
            "--set",
            "outer_loop.velocity.gain=3",
        ],
        &["variant `paper-force-700mpa`: --set outer_loop.velocity.gain=3"],
    );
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
