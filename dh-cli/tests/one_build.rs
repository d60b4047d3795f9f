//! `dh simulate` builds the scenario once: a large valve's tables (hundreds of MB at the
//! layout limits) are built for the validation and used for the run, not built again
//! (three builds took 1.33 s of a 4-ms run with 4 x 11-bit valves, one takes 0.46 s).
//! Likewise each variant of `dh compare` and each run of `dh sweep` and `dh faults`.

mod common;
use common::{in_process as dh, write_scenario};

use std::process::ExitCode;
use std::sync::atomic::{AtomicUsize, Ordering};

use dh_core::{ControlContext, ForceController, ForceControllerConfig, Result};
use serde::{Deserialize, Serialize};

static BUILDS: AtomicUsize = AtomicUsize::new(0);

/// The paper's search, counting its builds.
#[derive(Debug, Clone, Serialize, Deserialize)]
struct Counted {
    inner: Box<dyn ForceControllerConfig>,
}

#[typetag::serde(name = "test_counted_controller")]
impl ForceControllerConfig for Counted {
    fn build(&self, ctx: &ControlContext<'_>) -> Result<Box<dyn ForceController>> {
        BUILDS.fetch_add(1, Ordering::SeqCst);
        self.inner.build(ctx)
    }
}

/// How many times `dh ARGS` (in this process) built the controller; asserts that it
/// succeeded.
fn builds(args: &[&str]) -> usize {
    BUILDS.store(0, Ordering::SeqCst);
    assert_eq!(dh(args), ExitCode::SUCCESS, "dh {args:?}");
    BUILDS.load(Ordering::SeqCst)
}

#[test]
fn every_command_builds_each_run_once() {
    let mut doc: toml::Table =
        toml::from_str(dh_cli::scenario::builtin("paper-250kg").unwrap().text).unwrap();
    let inner = doc.remove("controller").unwrap();
    let mut controller = toml::Table::new();
    controller.insert("type".into(), "test_counted_controller".into());
    controller.insert("inner".into(), inner);
    doc.insert("controller".into(), controller.into());
    let mut run = toml::Table::new();
    run.insert("duration".into(), 0.01.into());
    doc.insert("run".into(), run.into());
    let dir = std::env::temp_dir().join(format!("dh-one-build-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    // The output directory `name` of a command.
    let out = |name: &str| dir.join(name).to_str().unwrap().to_owned();
    let file = write_scenario(&dir, "counted", &doc);
    assert_eq!(
        builds(&["simulate", &file, "--no-plots", "--out", &out("out")]),
        1
    );
    // The check alone builds it once too.
    assert_eq!(builds(&["scenario", "check", &file]), 1);

    // `dh compare` validates every variant before the first runs, and runs the simulation
    // that validation built: one build a variant (it built each twice).
    let other = write_scenario(&dir, "counted-2", &doc);
    let compare = builds(&[
        "compare",
        &file,
        &other,
        "--no-plots",
        "--out",
        &out("compare"),
    ]);
    assert_eq!(compare, 2);

    // `dh sweep`: the plan's checks (the scenario once, each value of the grid key once at
    // the scenario's other values), then each run once (its validation is its build).
    let sweep = |runs: usize| {
        let values = ["0", "10", "20", "30"][..runs].join(",");
        let vary = format!("controller.inner.switch_weight={values}");
        builds(&[
            "sweep",
            &file,
            "--vary",
            &vary,
            "--no-plots",
            "-j",
            "1",
            "--out",
            &out("sweep"),
        ])
    };
    assert_eq!(sweep(2), 1 + 2 + 2);
    assert_eq!(sweep(4), 1 + 4 + 4);
    // Monte Carlo: the scenario once (a random key is checked without a build), then each
    // run once.
    let monte_carlo = builds(&[
        "sweep",
        &file,
        "--vary",
        "plant.mass=uniform:200:300",
        "--samples",
        "3",
        "--no-plots",
        "--out",
        &out("mc"),
    ]);
    assert_eq!(monte_carlo, 1 + 3);

    // `dh faults` builds each run once too; its checks build the scenario once and, per
    // --handling mode, a probe with a fault at 0 s (no run's scenario: the runs' faults
    // begin at --at).
    let map = builds(&[
        "faults",
        &file,
        "--kind",
        "stuck_closed",
        "--handling",
        "none",
        "--at",
        "0.005",
        "--out",
        &out("faults"),
    ]);
    // The healthy run and one run per valve (4 x 16).
    assert_eq!(map, 1 + 1 + (1 + 4 * 16));
    std::fs::remove_dir_all(&dir).unwrap();
}
