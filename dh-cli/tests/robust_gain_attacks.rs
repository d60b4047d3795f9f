//! Hostile linear models of plug-in outer loops (`OuterLoopConfig::linear_model`, docs/
//! plugins.md "The linear model, for dh robust") and hostile gains of the built-in loops,
//! against `dh robust SCENARIO`, in-process: NaN, infinite, negative or huge gains and a
//! model that differs between calls are refused with an error naming the gain, never a
//! panic, a NaN in the outputs, or an error that blames the frequency grid.

use std::path::Path;
use std::process::ExitCode;
use std::sync::atomic::{AtomicUsize, Ordering};

use dh_controllers::linear::{analyse, RobustConfig};
use dh_controllers::{PositionPidConfig, VelocityLoopConfig};
use dh_core::{ControlContext, LinearOuterLoop, ModifiedPid, OuterLoop, OuterLoopConfig, Result};
use serde::{Deserialize, Serialize};
use toml::Table;

/// How many times any `a3_loop` model was asked for (for the model that changes).
static CALLS: AtomicUsize = AtomicUsize::new(0);

/// The paper's PID loop with its linear model's gains replaced (`model_gain`, `model_pid`);
/// with `flip`, every second call of `linear_model` gives a NaN velocity gain.
#[derive(Debug, Clone, Copy, Serialize, Deserialize)]
struct HostileModelConfig {
    model_gain: f64,
    model_pid: Option<ModifiedPid>,
    #[serde(default)]
    flip: bool,
}

#[typetag::serde(name = "a3_loop")]
impl OuterLoopConfig for HostileModelConfig {
    fn build(&self, ctx: &ControlContext<'_>) -> Result<Box<dyn OuterLoop>> {
        PositionPidConfig::paper().build(ctx)
    }

    fn linear_model(&self) -> Option<LinearOuterLoop> {
        let n = CALLS.fetch_add(1, Ordering::SeqCst);
        let gain = if self.flip && n % 2 == 1 {
            f64::NAN
        } else {
            self.model_gain
        };
        let model = LinearOuterLoop::velocity(gain);
        Some(match self.model_pid {
            Some(pid) => model.with_position(pid),
            None => model,
        })
    }
}

fn pid(f: impl FnOnce(&mut ModifiedPid)) -> ModifiedPid {
    let mut p = ModifiedPid::paper();
    f(&mut p);
    p
}

/// The hostile models, with the field the refusal must name.
fn models() -> Vec<(&'static str, HostileModelConfig, &'static str)> {
    let m = |model_gain, model_pid| HostileModelConfig {
        model_gain,
        model_pid,
        flip: false,
    };
    let paper = VelocityLoopConfig::paper().gain;
    vec![
        ("gain NaN", m(f64::NAN, None), "velocity_gain"),
        ("gain inf", m(f64::INFINITY, None), "velocity_gain"),
        ("gain negative", m(-19000.0, None), "velocity_gain"),
        ("gain 1e300", m(1e300, None), "velocity_gain"),
        (
            "kp 1e300",
            m(paper, Some(pid(|p| p.kp = 1e300))),
            "position_pid",
        ),
        (
            "ki 1e300",
            m(paper, Some(pid(|p| p.ki = 1e300))),
            "position_pid",
        ),
        (
            "kd 1e200",
            m(paper, Some(pid(|p| p.kd = 1e200))),
            "position_pid",
        ),
        (
            "tau_p NaN",
            m(paper, Some(pid(|p| p.tau_p = f64::NAN))),
            "tau_p",
        ),
        (
            "tau_d NaN",
            m(paper, Some(pid(|p| p.tau_d = f64::NAN))),
            "tau_d",
        ),
        (
            "tau_p 1e-320",
            m(paper, Some(pid(|p| p.tau_p = 1e-320))),
            "position_pid",
        ),
    ]
}

/// The robust analysis of each model, at the library level: an error naming the field.
#[test]
fn hostile_models_are_refused_naming_the_gain() {
    let mut bad = Vec::new();
    for (what, model, field) in models() {
        let err = match dh_cli::commands::robust::ScenarioGains::of_outer_loop(&model) {
            Err(e) => e,
            Ok(gains) => {
                let mut c = RobustConfig::paper();
                gains.apply(&mut c);
                c.series = dh_controllers::linear::SeriesSelection::None;
                match c.validate().and_then(|()| analyse(&c).map(|_| ())) {
                    Err(e) => e.to_string(),
                    Ok(()) => "analysed without an error".to_owned(),
                }
            }
        };
        if !err.contains(&format!("`{field}`")) && !err.contains(&format!("{field}`")) {
            bad.push(format!("{what}: {err}"));
        }
    }
    assert!(bad.is_empty(), "{}", bad.join("\n"));
}

/// Through the command line: exit 2, no output directory, no panic.
#[test]
fn hostile_models_exit_2_through_the_cli() {
    let dir = tempfile::tempdir().unwrap();
    let mut bad = Vec::new();
    for (i, (what, model, _)) in models().into_iter().enumerate() {
        let file = scenario(dir.path(), &format!("m{i}"), &model);
        let out = dir.path().join(format!("out{i}"));
        let code = dh(&["robust", &file, "--out", out.to_str().unwrap()]);
        if code != ExitCode::from(2) || out.exists() {
            bad.push(format!(
                "{what}: {code:?}, output written: {}",
                out.exists()
            ));
        }
    }
    assert!(bad.is_empty(), "{}", bad.join("\n"));
}

/// A model that changes between calls: whichever call the analysis takes its gains from,
/// the result is the paper's analysis or a refusal naming the gain.
#[test]
fn a_model_that_changes_between_calls() {
    let dir = tempfile::tempdir().unwrap();
    let model = HostileModelConfig {
        model_gain: VelocityLoopConfig::paper().gain,
        model_pid: Some(ModifiedPid::paper()),
        flip: true,
    };
    let file = scenario(dir.path(), "flip", &model);
    for i in 0..2 {
        let out = dir.path().join(format!("out{i}"));
        let code = dh(&["robust", &file, "--out", out.to_str().unwrap()]);
        assert!(
            code == ExitCode::SUCCESS || code == ExitCode::from(2),
            "{code:?}"
        );
        if code == ExitCode::SUCCESS {
            let json = std::fs::read_to_string(out.join("robust.json")).unwrap_or_default();
            assert!(
                !json.to_ascii_lowercase().contains("nan"),
                "NaN in robust.json"
            );
        }
    }
}

fn scenario(dir: &Path, name: &str, model: &HostileModelConfig) -> String {
    let mut doc: Table =
        toml::from_str(dh_cli::scenario::builtin("paper-250kg").unwrap().text).unwrap();
    let mut t: Table = toml::from_str(&toml::to_string(model).unwrap()).unwrap();
    t.insert("type".to_owned(), "a3_loop".into());
    doc.insert("outer_loop".to_owned(), t.into());
    doc.insert("name".to_owned(), name.into());
    let path = dir.join(format!("{name}.toml"));
    std::fs::write(&path, toml::to_string(&doc).unwrap()).unwrap();
    path.to_str().unwrap().to_owned()
}

fn dh(args: &[&str]) -> ExitCode {
    let mut all = vec!["dh", "-q", "--no-progress", "-j", "2"];
    all.extend_from_slice(args);
    match std::panic::catch_unwind(|| dh_cli::run_from(&all)) {
        Ok(code) => code,
        Err(_) => ExitCode::from(101),
    }
}
