//! `dh robust SCENARIO` with outer loops of an outside crate, run in-process
//! (`dh_cli::run_from`, the route of a `dh` of one's own): a loop that declares its linear
//! model (`OuterLoopConfig::linear_model`) is analysed with its own gains, exactly as the
//! same gains given by `--set`; one that declares none is refused naming `outer_loop`, its
//! type and how a plug-in provides a model (docs/plugins.md).

mod common;
use common::in_process as dh;

use std::path::Path;
use std::process::ExitCode;

use dh_controllers::{PositionPidConfig, VelocityLoopConfig};
use dh_core::{
    ControlContext, LinearOuterLoop, Measurements, ModifiedPid, OuterLoop, OuterLoopConfig,
    Reference, Result,
};
use serde::{Deserialize, Serialize};
use toml::Table;

/// A plug-in outer loop: the paper's structure (a P velocity loop inside the PID of eq 24)
/// with a saturated force reference, which the linear model leaves out.
#[derive(Debug, Clone, Copy, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct SaturatedPidConfig {
    /// K_Pvel (N s/m).
    velocity_gain: f64,
    /// The position PID (eq 24).
    pid: ModifiedPid,
    /// The largest force reference (N, > 0).
    force_limit: f64,
}

#[typetag::serde(name = "test_saturated_pid")]
impl OuterLoopConfig for SaturatedPidConfig {
    fn build(&self, ctx: &ControlContext<'_>) -> Result<Box<dyn OuterLoop>> {
        dh_core::error::check_positive("force_limit", self.force_limit)?;
        let inner = PositionPidConfig {
            pid: self.pid,
            velocity: VelocityLoopConfig {
                gain: self.velocity_gain,
                ..VelocityLoopConfig::paper()
            },
            ..PositionPidConfig::paper()
        };
        Ok(Box::new(Saturated {
            inner: inner.build(ctx)?,
            limit: self.force_limit,
        }))
    }

    fn linear_model(&self) -> Option<LinearOuterLoop> {
        Some(LinearOuterLoop::velocity(self.velocity_gain).with_position(self.pid))
    }
}

#[derive(Debug, Clone)]
struct Saturated {
    inner: Box<dyn OuterLoop>,
    limit: f64,
}

impl OuterLoop for Saturated {
    fn force_reference(&mut self, m: &Measurements, r: &Reference) -> f64 {
        self.inner
            .force_reference(m, r)
            .clamp(-self.limit, self.limit)
    }
}

/// A plug-in outer loop without a linear model (the trait's default): a bang-bang
/// position controller.
#[derive(Debug, Clone, Copy, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct BangBangConfig {
    /// The force applied towards the reference (N).
    force: f64,
}

#[typetag::serde(name = "test_bang_bang_position")]
impl OuterLoopConfig for BangBangConfig {
    fn build(&self, _ctx: &ControlContext<'_>) -> Result<Box<dyn OuterLoop>> {
        dh_core::error::check_positive("force", self.force)?;
        Ok(Box::new(*self))
    }
}

impl OuterLoop for BangBangConfig {
    fn force_reference(&mut self, m: &Measurements, r: &Reference) -> f64 {
        self.force * (r.value - m.position).signum()
    }
}

/// paper-250kg with `outer_loop` replaced by `outer` (typetag writes its `type`), written
/// to `dir/name.toml`.
fn scenario(dir: &Path, name: &str, outer: Box<dyn OuterLoopConfig>) -> String {
    let mut doc: Table =
        toml::from_str(dh_cli::scenario::builtin("paper-250kg").unwrap().text).unwrap();
    doc.insert("name".to_owned(), name.into());
    doc.insert(
        "outer_loop".to_owned(),
        toml::Value::try_from(&outer).unwrap(),
    );
    let path = dir.join(format!("{name}.toml"));
    std::fs::write(&path, toml::to_string(&doc).unwrap()).unwrap();
    path.to_str().unwrap().to_owned()
}

#[test]
fn a_plugin_loop_with_a_linear_model_is_analysed_with_its_gains() {
    let dir = tempfile::tempdir().unwrap();
    let pid = ModifiedPid {
        kp: 25.0,
        ki: 90.0,
        ..ModifiedPid::paper()
    };
    let outer = SaturatedPidConfig {
        velocity_gain: 17000.0,
        pid,
        force_limit: 5000.0,
    };
    let file = scenario(dir.path(), "saturated", Box::new(outer));
    // The scenario simulates: the plug-in is a working loop.
    let sim = dir.path().join("sim");
    let args = ["simulate", &file, "--no-plots", "--set", "run.duration=0.1"];
    assert_eq!(
        dh(&[&args[..], &["--out", sim.to_str().unwrap()]].concat()),
        ExitCode::SUCCESS
    );

    let from_scenario = dir.path().join("from-scenario");
    let by_set = dir.path().join("by-set");
    let code = dh(&[
        &["robust", &file][..],
        &common::SMALL_ROBUST_GRID,
        &["--out", from_scenario.to_str().unwrap()],
    ]
    .concat());
    assert_eq!(code, ExitCode::SUCCESS);
    let code = dh(&[
        &["robust"][..],
        &common::SMALL_ROBUST_GRID,
        &[
            "--set",
            "k_pvel=17000",
            "--set",
            "kp=25",
            "--set",
            "ki=90",
            "--out",
            by_set.to_str().unwrap(),
        ],
    ]
    .concat());
    assert_eq!(code, ExitCode::SUCCESS);

    // The configuration as run holds the plug-in's gains ...
    let config: Table =
        toml::from_str(&std::fs::read_to_string(from_scenario.join("robust_config.toml")).unwrap())
            .unwrap();
    assert_eq!(config["velocity_gain"].as_float(), Some(17000.0));
    let p = config["position_pid"].as_table().unwrap();
    assert_eq!(p["kp"].as_float(), Some(25.0));
    assert_eq!(p["ki"].as_float(), Some(90.0));
    assert_eq!(p["kd"].as_float(), Some(ModifiedPid::paper().kd));
    // ... and the analysis is the one of those gains, bit for bit.
    for f in ["robust_curves.csv", "robust_steps.csv"] {
        assert_eq!(
            std::fs::read(from_scenario.join(f)).unwrap(),
            std::fs::read(by_set.join(f)).unwrap(),
            "{f}"
        );
    }
    let json = |d: &Path| -> serde_json::Value {
        let mut v: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(d.join("robust.json")).unwrap()).unwrap();
        v.as_object_mut().unwrap().remove("wall_s");
        v
    };
    assert_eq!(json(&from_scenario), json(&by_set));
}

#[test]
fn a_plugin_loop_without_a_linear_model_is_refused_naming_it() {
    let dir = tempfile::tempdir().unwrap();
    let file = scenario(
        dir.path(),
        "bang",
        Box::new(BangBangConfig { force: 2000.0 }),
    );
    let out = dir.path().join("out");
    let code = dh(&["robust", &file, "--out", out.to_str().unwrap()]);
    assert_eq!(code, ExitCode::from(2), "bad input");
    assert!(!out.exists(), "bad input writes nothing");

    let resolved = dh_cli::scenario::load(&file, &[] as &[&str]).unwrap();
    let e = dh_cli::commands::robust::ScenarioGains::of(&resolved)
        .unwrap_err()
        .to_string();
    for part in [
        "scenario `bang`",
        "`outer_loop`",
        "`test_bang_bang_position`",
        "has no linear model",
        "OuterLoopConfig::linear_model",
        "docs/plugins.md",
    ] {
        assert!(e.contains(part), "{part:?} missing from: {e}");
    }
}
