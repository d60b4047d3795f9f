//! `dh_cli` as a library: a binary of one's own whose `main` is `dh_cli::run()` and which
//! links its own plug-in crate is a complete `dh` that accepts that crate's tags. This test
//! binary is such a program: it registers a velocity filter of its own (`test_scaled_difference`)
//! and runs the command line in-process with `dh_cli::run_from`.

use std::process::ExitCode;

use dh_core::error::check_positive;
use dh_core::{Diagnostics, FilterContext, Result, VelocityFilter, VelocityFilterConfig};
use serde::{Deserialize, Serialize};

/// A backward difference times a gain: a plug-in dh does not know.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct ScaledDifferenceConfig {
    /// Gain on the difference (> 0).
    #[serde(default = "one")]
    gain: f64,
}

fn one() -> f64 {
    1.0
}

#[typetag::serde(name = "test_scaled_difference")]
impl VelocityFilterConfig for ScaledDifferenceConfig {
    fn build(&self, ctx: &FilterContext) -> Result<Box<dyn VelocityFilter>> {
        check_positive("gain", self.gain)?;
        Ok(Box::new(ScaledDifference {
            previous: ctx.initial_position,
            scale: self.gain / ctx.sample_time,
            updates: 0,
        }))
    }
}

#[derive(Debug, Clone)]
struct ScaledDifference {
    previous: f64,
    scale: f64,
    updates: u64,
}

impl VelocityFilter for ScaledDifference {
    fn update(&mut self, position: f64) -> f64 {
        let v = (position - self.previous) * self.scale;
        self.previous = position;
        self.updates += 1;
        v
    }

    fn diagnostics(&self) -> Diagnostics {
        vec![("updates".to_owned(), self.updates as f64)]
    }
}

/// `paper-250kg` with the filter of this crate, in `dir`.
fn scenario_file(dir: &std::path::Path, tag: &str) -> String {
    let base = dh_cli::scenario::builtin("paper-250kg").unwrap().text;
    let text = base
        .replace("name = \"paper-250kg\"", "name = \"own-filter\"")
        .replace(
            "[velocity_filter]\ntype = \"least_squares\"",
            &format!("[velocity_filter]\ntype = \"{tag}\"\ngain = 1.0"),
        );
    assert!(text.contains(tag), "the built-in names its velocity filter");
    let path = dir.join(format!("{tag}.toml"));
    std::fs::write(&path, text).unwrap();
    path.to_str().unwrap().to_owned()
}

#[test]
fn every_command_accepts_a_tag_of_the_linking_crate() {
    let dir = tempfile::tempdir().unwrap();
    let file = scenario_file(dir.path(), "test_scaled_difference");
    let out = dir.path().join("out");
    let out = out.to_str().unwrap();
    let ok = |args: &[&str]| {
        let mut all = vec!["dh", "-q"];
        all.extend_from_slice(args);
        assert_eq!(dh_cli::run_from(&all), ExitCode::SUCCESS, "dh {args:?}");
    };
    ok(&["scenario", "check", &file]);
    // `dh scenario keys` prints the leaves of the resolved document (here, not to stdout).
    let r = dh_cli::scenario::load(&file, &["velocity_filter.gain=2"]).unwrap();
    let keys = dh_cli::keys::leaves(&r.document);
    assert!(keys
        .iter()
        .any(|(k, v)| k == "velocity_filter.gain" && v.as_float() == Some(2.0)));
    ok(&[
        "simulate",
        &file,
        "--no-plots",
        "--set",
        "velocity_filter.gain=1.5",
        "--set",
        "run.duration=0.05",
        "--out",
        out,
    ]);
    let summary: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(dir.path().join("out/summary.json")).unwrap(),
    )
    .unwrap();
    let filter = &summary["diagnostics"]["velocity_filter"];
    assert_eq!(filter["type"], "test_scaled_difference");
    assert_eq!(filter["updates"], 51.0, "one update per 1 ms sensor sample");
    // Beside `out`, not in it: an output inside a dh-made directory is refused.
    let compare_out = dir.path().join("compare");
    let compare_out = compare_out.to_str().unwrap();
    ok(&[
        "compare",
        "paper-250kg",
        &file,
        "--set",
        "run.duration=0.05",
        "--out",
        compare_out,
    ]);
    let sweep_out = dir.path().join("sweep");
    let sweep_out = sweep_out.to_str().unwrap();
    ok(&[
        "sweep",
        &file,
        "--vary",
        "velocity_filter.gain=1,2",
        "--set",
        "run.duration=0.02",
        "--out",
        sweep_out,
    ]);

    // The keys of `--set` and the "did you mean" lists come from the document and the
    // registry, so they know the new plug-in's fields and tag.
    let e = dh_cli::scenario::load(&file, &["velocity_filter.gian=2"]).unwrap_err();
    assert!(
        e.to_string()
            .contains("did you mean `velocity_filter.gain`"),
        "{e}"
    );
    let e = dh_cli::scenario::load(&file, &["velocity_filter.gain=-1"]).unwrap_err();
    assert!(e.to_string().contains("velocity_filter.gain"), "{e}");
    assert_eq!(dh_cli::error::exit_code(&e), dh_cli::error::EXIT_BAD_INPUT);
    let typo = scenario_file(dir.path(), "test_scaled_diference");
    let e = dh_cli::scenario::load(&typo, &[] as &[&str]).unwrap_err();
    assert!(
        e.to_string().contains("test_scaled_difference") && e.to_string().contains("least_squares"),
        "the known tags, the built-ins' and this crate's: {e}"
    );
    let e = dh_cli::scenario::load(
        "paper-250kg",
        &["velocity_filter.type=test_scaled_difference"],
    );
    assert!(e.is_ok(), "an override may switch to the new tag: {e:?}");
}

#[test]
fn run_from_returns_the_exit_status() {
    assert_eq!(dh_cli::run_from(["dh", "--version"]), ExitCode::SUCCESS);
    assert_eq!(
        dh_cli::run_from(["dh", "-q", "scenario", "list"]),
        ExitCode::SUCCESS
    );
    assert_eq!(
        dh_cli::run_from(["dh", "no-such-command"]),
        ExitCode::from(2)
    );
    assert_eq!(
        dh_cli::run_from(["dh", "simulate", "no-such-scenario"]),
        ExitCode::from(2)
    );
}
