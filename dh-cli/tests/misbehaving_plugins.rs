//! Plug-ins of an outside crate that break their contracts at run time (a code beyond the
//! DFCU's openings, NaN predictions, an infinite force reference, a NaN velocity, friction
//! or reference, a plant whose state turns non-finite, a panic in `step` or in `build`),
//! run through every command of the command line in-process (`dh_cli::run_from`, the
//! documented route for a `dh` of one's own). Whatever the plug-in does, a command either
//! succeeds with every number of its files finite, or fails with an error and leaves no
//! output directory (docs/cli.md, "Exit codes"; docs/plugins.md, the contract of each trait).

mod common;
use common::{in_process as dh, simulate_in_process, write_scenario as write};

use std::path::Path;
use std::process::ExitCode;

use dh_core::{
    ChamberStep, ControlContext, Diagnostics, Estimator, EstimatorConfig, FilterContext,
    ForceController, ForceControllerConfig, FrictionModel, IntegrationSteps, Measurements,
    OuterLoop, OuterLoopConfig, Plant, PlantConfig, PlantContext, PlantState, Prediction,
    Reference, Result, SideCandidates, Trajectory, ValveCommand, ValveConditions, ValveFault,
    VelocityFilter, VelocityFilterConfig,
};
use serde::{Deserialize, Serialize};

/// What a misbehaving plug-in does wrong, from time `at` (s) on.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
enum Mode {
    /// Nothing: forwards to the wrapped plug-in.
    None,
    /// A value NaN.
    Nan,
    /// A value infinite.
    Inf,
    /// Panics.
    Panic,
    /// Panics in `build`.
    PanicBuild,
    /// A code beyond the DFCU's openings (a force controller).
    Beyond,
    /// Writes nothing (an estimator).
    Nothing,
    /// Claims bounds that bracket nothing (an estimator).
    LyingBounds,
    /// NaN in the true state only, the sensors fine (a plant).
    StateNan,
    /// NaN diagnostics.
    NanDiagnostics,
}

fn from_start() -> f64 {
    0.0
}

/// A misbehaving force controller, outer loop or plant: what it does wrong (`mode`), from
/// time `at` (s) on, and the plug-in it wraps (`C` its description, or the runtime built
/// from that).
#[derive(Debug, Clone, Serialize, Deserialize)]
struct Bad<C> {
    mode: Mode,
    #[serde(default = "from_start")]
    at: f64,
    inner: C,
}

impl<C> Bad<C> {
    /// The runtime of this description: the same misbehaviour around the wrapped plug-in,
    /// which `build` builds; as `tag`, panics first in mode [`Mode::PanicBuild`].
    fn around<R>(&self, tag: &str, build: impl FnOnce(&C) -> Result<R>) -> Result<Bad<R>> {
        if self.mode == Mode::PanicBuild {
            panic!("{tag} panics in build");
        }
        Ok(Bad {
            mode: self.mode,
            at: self.at,
            inner: build(&self.inner)?,
        })
    }
}

// ---------------------------------------------------------------- force controller

#[typetag::serde(name = "adv_controller")]
impl ForceControllerConfig for Bad<Box<dyn ForceControllerConfig>> {
    fn build(&self, ctx: &ControlContext<'_>) -> Result<Box<dyn ForceController>> {
        Ok(Box::new(BadController {
            bad: self.around("adv_controller", |c| c.build(ctx))?,
            now: 0.0,
        }))
    }
}

/// The time of the last step, beside the wrapped controller.
#[derive(Debug, Clone)]
struct BadController {
    bad: Bad<Box<dyn ForceController>>,
    now: f64,
}

impl ForceController for BadController {
    fn step(&mut self, m: &Measurements, f_ref: f64, command: &mut ValveCommand) {
        let bad = &mut self.bad;
        bad.inner.step(m, f_ref, command);
        self.now = m.time;
        if m.time >= bad.at {
            match bad.mode {
                Mode::Beyond => command.pa = 1 << 40,
                Mode::Panic => panic!("adv_controller panics in step at t = {}", m.time),
                _ => {}
            }
        }
    }

    fn prediction(&self) -> Prediction {
        let mut p = self.bad.inner.prediction();
        if self.now >= self.bad.at && self.bad.mode == Mode::Nan {
            p.force = f64::NAN;
        }
        p
    }

    fn diagnostics(&self) -> Diagnostics {
        let mut d = self.bad.inner.diagnostics();
        if self.bad.mode == Mode::NanDiagnostics {
            d.push(("bad_nan".to_owned(), f64::NAN));
            d.push(("bad_inf".to_owned(), f64::INFINITY));
        }
        d
    }

    fn set_valve_conditions(&mut self, conditions: &ValveConditions) -> bool {
        self.bad.inner.set_valve_conditions(conditions)
    }

    fn set_wear_levelling(&mut self, on: bool) -> bool {
        self.bad.inner.set_wear_levelling(on)
    }
}

// ---------------------------------------------------------------- estimator

#[derive(Debug, Clone, Serialize, Deserialize)]
struct BadEstimatorConfig {
    mode: Mode,
    inner: Box<dyn EstimatorConfig>,
}

#[typetag::serde(name = "adv_estimator")]
impl EstimatorConfig for BadEstimatorConfig {
    fn build(&self, ctx: &ControlContext<'_>) -> Result<Box<dyn Estimator>> {
        Ok(Box::new(BadEstimator {
            mode: self.mode,
            inner: self.inner.build(ctx)?,
        }))
    }
}

#[derive(Debug, Clone)]
struct BadEstimator {
    mode: Mode,
    inner: Box<dyn Estimator>,
}

impl BadEstimator {
    /// In mode [`Mode::LyingBounds`], fills `lower` with `lo` and `upper` with `hi` and
    /// claims bounds (returns true); otherwise has none (returns false).
    fn lie(&self, lower: &mut [f64], upper: &mut [f64], lo: f64, hi: f64) -> bool {
        if self.mode != Mode::LyingBounds {
            return false;
        }
        lower.fill(lo);
        upper.fill(hi);
        true
    }
}

impl Estimator for BadEstimator {
    fn predict(&self, step: &ChamberStep, candidates: &SideCandidates, out: &mut [f64]) {
        match self.mode {
            Mode::Nan => out.fill(f64::NAN),
            Mode::Nothing => {}
            _ => self.inner.predict(step, candidates, out),
        }
    }

    fn order(&self) -> u32 {
        self.inner.order()
    }

    fn predict_bounds(
        &self,
        _step: &ChamberStep,
        _candidates: &SideCandidates,
        lower: &mut [f64],
        upper: &mut [f64],
    ) -> bool {
        self.lie(lower, upper, f64::NAN, f64::NAN)
    }

    fn predict_bounds_subset(
        &self,
        _step: &ChamberStep,
        _candidates: &SideCandidates,
        indices: &[usize],
        lower: &mut [f64],
        upper: &mut [f64],
    ) -> bool {
        if self.mode != Mode::LyingBounds {
            return false;
        }
        for &j in indices {
            lower[j] = f64::INFINITY;
            upper[j] = f64::NEG_INFINITY;
        }
        true
    }

    fn predict_bounds_boxes(
        &self,
        _step: &ChamberStep,
        _candidates: &SideCandidates,
        _boxes: &[[f64; 4]],
        lower: &mut [f64],
        upper: &mut [f64],
    ) -> bool {
        self.lie(lower, upper, f64::INFINITY, f64::NEG_INFINITY)
    }

    fn predict_subset(
        &self,
        _step: &ChamberStep,
        _candidates: &SideCandidates,
        _indices: &[usize],
        _out: &mut [f64],
    ) -> bool {
        // Claims to have written the subset and wrote nothing.
        self.mode == Mode::LyingBounds
    }
}

// ---------------------------------------------------------------- outer loop

#[typetag::serde(name = "adv_outer")]
impl OuterLoopConfig for Bad<Box<dyn OuterLoopConfig>> {
    fn build(&self, ctx: &ControlContext<'_>) -> Result<Box<dyn OuterLoop>> {
        Ok(Box::new(self.around("adv_outer", |c| c.build(ctx))?))
    }
}

impl OuterLoop for Bad<Box<dyn OuterLoop>> {
    fn force_reference(&mut self, m: &Measurements, r: &Reference) -> f64 {
        let f = self.inner.force_reference(m, r);
        if m.time < self.at {
            return f;
        }
        match self.mode {
            Mode::Inf => f64::INFINITY,
            Mode::Nan => f64::NAN,
            Mode::Panic => panic!("adv_outer panics"),
            _ => f,
        }
    }

    fn diagnostics(&self) -> Diagnostics {
        let mut d = self.inner.diagnostics();
        if self.mode == Mode::NanDiagnostics {
            d.push(("bad_nan".to_owned(), f64::NAN));
        }
        d
    }
}

// ---------------------------------------------------------------- velocity filter

#[derive(Debug, Clone, Serialize, Deserialize)]
struct BadFilterConfig {
    mode: Mode,
    /// From this update on.
    after: u64,
    inner: Box<dyn VelocityFilterConfig>,
}

#[typetag::serde(name = "adv_filter")]
impl VelocityFilterConfig for BadFilterConfig {
    fn build(&self, ctx: &FilterContext) -> Result<Box<dyn VelocityFilter>> {
        Ok(Box::new(BadFilter {
            mode: self.mode,
            after: self.after,
            updates: 0,
            inner: self.inner.build(ctx)?,
        }))
    }
}

#[derive(Debug, Clone)]
struct BadFilter {
    mode: Mode,
    after: u64,
    updates: u64,
    inner: Box<dyn VelocityFilter>,
}

impl VelocityFilter for BadFilter {
    fn update(&mut self, position: f64) -> f64 {
        let v = self.inner.update(position);
        self.updates += 1;
        if self.updates >= self.after && self.mode == Mode::Nan {
            return f64::NAN;
        }
        v
    }
}

// ---------------------------------------------------------------- friction

/// Viscous friction, NaN above a speed.
#[derive(Debug, Clone, Serialize, Deserialize)]
struct BadFriction {
    viscous: f64,
    nan_above: f64,
}

#[typetag::serde(name = "adv_friction")]
impl FrictionModel for BadFriction {
    fn validate(&self) -> Result<()> {
        Ok(())
    }

    fn force(&self, v: f64) -> f64 {
        if v.abs() > self.nan_above {
            f64::NAN
        } else {
            self.viscous * v
        }
    }
}

// ---------------------------------------------------------------- trajectory

/// The wrapped trajectory, with its value (`field = "value"`) or rate NaN on
/// `[at, at + 0.01)`.
#[derive(Debug, Clone, Serialize, Deserialize)]
struct BadTrajectory {
    at: f64,
    field: String,
    inner: Box<dyn Trajectory>,
}

#[typetag::serde(name = "adv_trajectory")]
impl Trajectory for BadTrajectory {
    fn validate(&self) -> Result<()> {
        self.inner.validate()
    }

    fn sample(&self, t: f64) -> Reference {
        let mut r = self.inner.sample(t);
        if (self.at..self.at + 0.01).contains(&t) {
            match self.field.as_str() {
                "value" => r.value = f64::NAN,
                "rate" => r.rate = f64::NAN,
                _ => r.acceleration = f64::NAN,
            }
        }
        r
    }

    fn duration(&self) -> f64 {
        self.inner.duration()
    }
}

// ---------------------------------------------------------------- plant

#[typetag::serde(name = "adv_plant")]
impl PlantConfig for Bad<Box<dyn PlantConfig>> {
    fn build(&self, ctx: &PlantContext<'_>) -> Result<Box<dyn Plant>> {
        Ok(Box::new(self.around("adv_plant", |c| c.build(ctx))?))
    }
}

impl Bad<Box<dyn Plant>> {
    fn late(&self) -> bool {
        self.inner.state().time >= self.at
    }
}

impl Plant for Bad<Box<dyn Plant>> {
    fn command(&mut self, command: &ValveCommand) {
        self.inner.command(command)
    }

    fn advance(&mut self, duration: f64) -> Result<()> {
        if self.mode == Mode::Panic && self.late() {
            panic!("adv_plant panics in advance");
        }
        self.inner.advance(duration)
    }

    fn state(&self) -> PlantState {
        let mut s = self.inner.state();
        if self.late() && matches!(self.mode, Mode::StateNan | Mode::Nan) {
            s.velocity = f64::NAN;
        }
        s
    }

    fn sense(&self) -> Measurements {
        let mut m = self.inner.sense();
        if self.late() && self.mode == Mode::Nan {
            m.pressure_a = f64::NAN;
        }
        m
    }

    fn diagnostics(&self) -> Diagnostics {
        let mut d = self.inner.diagnostics();
        if self.mode == Mode::NanDiagnostics {
            d.push(("bad_nan".to_owned(), f64::NAN));
        }
        d
    }

    fn apply_fault(&mut self, fault: &ValveFault) -> Result<()> {
        self.inner.apply_fault(fault)
    }

    fn energy(&self) -> Option<dh_core::EnergyIntegrals> {
        self.inner.energy()
    }

    fn integration_steps(&self, duration: f64) -> IntegrationSteps {
        self.inner.integration_steps(duration)
    }
}

// ---------------------------------------------------------------- scenarios

type Table = toml::Table;

fn builtin(name: &str) -> Table {
    toml::from_str(dh_cli::scenario::builtin(name).unwrap().text).unwrap()
}

/// Wraps a plug-in of `doc`: `wrapper` names one table of `doc` by a path of keys (e.g.
/// `controller.estimator = { .. }`); the table it names there replaces the table of `doc`,
/// which becomes its `inner`.
fn wrap(doc: &mut Table, wrapper: &Table) {
    let (key, fields) = wrapper.iter().next().unwrap();
    let fields = fields.as_table().unwrap();
    if !fields.contains_key("type") {
        return wrap(doc[key].as_table_mut().unwrap(), fields);
    }
    let mut w = fields.clone();
    w.insert("inner".to_owned(), doc.remove(key).unwrap());
    doc.insert(key.clone(), w.into());
}

/// The misbehaving plug-ins, by case name: the plug-in wrapped (its key) and the wrapper;
/// in paper-250kg or the `base` named.
const WRAPPED: &str = r#"
ctrl-beyond.controller = { type = "adv_controller", mode = "beyond", at = 1.3 }
ctrl-nan-prediction.controller = { type = "adv_controller", mode = "nan", at = 1.3 }
ctrl-nan-diagnostics.controller = { type = "adv_controller", mode = "nan_diagnostics" }
ctrl-panic.controller = { type = "adv_controller", mode = "panic", at = 1.3 }
ctrl-panic-build.controller = { type = "adv_controller", mode = "panic_build" }
est-nan.controller.estimator = { type = "adv_estimator", mode = "nan" }
est-nothing.controller.estimator = { type = "adv_estimator", mode = "nothing" }
est-lying-bounds.controller.estimator = { type = "adv_estimator", mode = "lying_bounds" }
outer-inf.outer_loop = { type = "adv_outer", mode = "inf", at = 1.3 }
outer-panic.outer_loop = { type = "adv_outer", mode = "panic", at = 1.3 }
filter-nan.velocity_filter = { type = "adv_filter", mode = "nan", after = 1300 }
traj-nan-value.trajectory = { type = "adv_trajectory", at = 1.3, field = "value" }
traj-nan-rate.trajectory = { type = "adv_trajectory", at = 1.3, field = "rate" }
traj-nan-acc.trajectory = { type = "adv_trajectory", at = 1.3, field = "acceleration" }
plant-state-nan.plant = { type = "adv_plant", mode = "state_nan", at = 1.3 }
plant-sense-nan.plant = { type = "adv_plant", mode = "nan", at = 1.3 }
plant-panic.plant = { type = "adv_plant", mode = "panic", at = 1.3 }
plant-panic-build.plant = { type = "adv_plant", mode = "panic_build", at = 0.0 }
plant-nan-diagnostics.plant = { type = "adv_plant", mode = "nan_diagnostics", at = 0.0 }
[force-traj-nan-rate] # a force scenario, where nothing uses the reference's rate
base = "paper-force-700mpa"
trajectory = { type = "adv_trajectory", at = 0.3, field = "rate" }
"#;

/// The misbehaving scenarios: those of [`WRAPPED`], and paper-250kg with a friction that
/// turns NaN above 0.05 m/s.
fn cases() -> Vec<(String, Table)> {
    let wrapped: Table = toml::from_str(WRAPPED).unwrap();
    let mut out: Vec<(String, Table)> = wrapped
        .into_iter()
        .map(|(name, wrapper)| {
            let mut wrapper = wrapper.as_table().unwrap().clone();
            let base = wrapper.remove("base");
            let mut doc = builtin(base.as_ref().map_or("paper-250kg", |b| b.as_str().unwrap()));
            wrap(&mut doc, &wrapper);
            (name, doc)
        })
        .collect();
    let mut doc = builtin("paper-250kg");
    let friction: Table =
        toml::from_str("type = 'adv_friction'\nviscous = 100.0\nnan_above = 0.05").unwrap();
    doc["plant"]
        .as_table_mut()
        .unwrap()
        .insert("friction".to_owned(), friction.into());
    out.push(("friction-nan".to_owned(), doc));
    out
}

/// Every number in the text files under `dir` is finite (no `NaN`, `inf`, `null` where
/// a number belongs).
fn non_finite_in(dir: &Path) -> Vec<String> {
    let mut bad = Vec::new();
    for entry in walk(dir) {
        let text = match std::fs::read_to_string(&entry) {
            Ok(t) => t,
            Err(_) => continue,
        };
        for (n, line) in text.lines().enumerate() {
            let l = line.to_ascii_lowercase();
            let found = l
                .split(|c: char| !(c.is_ascii_alphanumeric() || c == '_' || c == '-'))
                .any(|w| {
                    matches!(
                        w,
                        "nan" | "inf" | "-inf" | "infinity" | "-infinity" | "null"
                    )
                });
            if found {
                bad.push(format!(
                    "{}:{}: {}",
                    entry.display(),
                    n + 1,
                    &line[..line.len().min(160)]
                ));
            }
        }
    }
    bad
}

fn walk(dir: &Path) -> Vec<std::path::PathBuf> {
    let mut out = Vec::new();
    if let Ok(rd) = std::fs::read_dir(dir) {
        for e in rd.flatten() {
            let p = e.path();
            if p.is_dir() {
                out.extend(walk(&p));
            } else {
                out.push(p);
            }
        }
    }
    out
}

#[test]
#[ignore = "exploration: prints what every command does with every misbehaving plug-in"]
fn explore() {
    let dir = tempfile::tempdir().unwrap();
    // Kept, to be looked at.
    let dir = dir.keep();
    let dir = &dir;
    println!("files in {}", dir.display());
    let only = std::env::var("ADV_ONLY").unwrap_or_default();
    let cmds = std::env::var("ADV_CMDS").unwrap_or_else(|_| "simulate".to_owned());
    for (name, doc) in cases() {
        if !only.is_empty() && !only.split(',').any(|o| o == name) {
            continue;
        }
        let file = write(dir, &name, &doc);
        for cmd in cmds.split(',') {
            let out = dir.join(format!("{name}-{cmd}"));
            let o = out.to_str().unwrap();
            let code = match cmd {
                "simulate" => dh(&["simulate", &file, "--no-plots", "--out", o]),
                "simplots" => dh(&["simulate", &file, "--out", o]),
                "sweep" => dh(&[
                    "-j",
                    "2",
                    "sweep",
                    &file,
                    "--vary",
                    "run.sample_time=0.004,0.002",
                    "--out",
                    o,
                ]),
                "compare" => dh(&["compare", "paper-250kg", &file, "--out", o]),
                "faults" => dh(&[
                    "-j",
                    "2",
                    "faults",
                    &file,
                    "--kind",
                    "stuck_closed",
                    "--handling",
                    "none,known",
                    "--out",
                    o,
                ]),
                "bode" => dh(&["-j", "2", "bode", &file, "--omega", "10:100:2", "--out", o]),
                other => panic!("{other}"),
            };
            let exists = out.exists();
            let bad = non_finite_in(&out);
            println!(
                "RESULT {name} {cmd}: {code:?} out_exists={exists} non_finite={}",
                bad.len()
            );
            for b in bad.iter().take(3) {
                println!("    {b}");
            }
        }
    }
}

/// The first cell of `trace.csv` in `dir` that is not a finite number, with its column and
/// row (the writer leaves a non-finite value's cell empty). A column empty in the first
/// row is one the scenario does not have (the position error of a force scenario).
fn first_bad_cell(dir: &Path) -> Option<String> {
    let text = std::fs::read_to_string(dir.join("trace.csv")).unwrap();
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let mut first: Vec<bool> = Vec::new();
    for (n, line) in lines.enumerate() {
        let cells: Vec<&str> = line.split(',').collect();
        if n == 0 {
            first = cells.iter().map(|c| !c.is_empty()).collect();
        }
        for ((col, cell), present) in header.iter().zip(cells).zip(&first) {
            if *present && !cell.parse::<f64>().is_ok_and(f64::is_finite) {
                return Some(format!("{col} = {cell:?} in row {}", n + 1));
            }
        }
    }
    None
}

/// The error of running `doc` through the library (`None` if it ran).
fn run_error(dir: &Path, name: &str, doc: &Table) -> Option<String> {
    let file = write(dir, name, doc);
    let r = dh_cli::scenario::load(&file, &[] as &[&str]).unwrap();
    r.scenario
        .build()
        .unwrap()
        .run()
        .err()
        .map(|e| e.to_string())
}

fn case(name: &str) -> Table {
    cases().into_iter().find(|c| c.0 == name).unwrap().1
}

/// Whatever a plug-in does, `dh simulate` either succeeds with every cell of `trace.csv` a
/// finite number, or fails and leaves no output directory.
#[test]
fn simulate_writes_finite_numbers_or_nothing_whatever_a_plugin_does() {
    let dir = tempfile::tempdir().unwrap();
    for (name, doc) in cases() {
        let file = write(dir.path(), &name, &doc);
        let out = dir.path().join(format!("{name}-out"));
        let code = simulate_in_process(&file, &out);
        if code == ExitCode::SUCCESS {
            assert_eq!(
                first_bad_cell(&out),
                None,
                "{name}: a non-finite number in trace.csv"
            );
        } else {
            assert!(
                !out.exists(),
                "{name}: failed ({code:?}) and left {}",
                out.display()
            );
        }
    }
}

/// A force controller that commands a valve the DFCU does not have (bit 40 of a 16-valve
/// DFCU: the plant would ignore it, the trace and switch counts would not) stops the run
/// naming the path and the valve.
#[test]
fn a_code_naming_a_missing_valve_stops_the_run() {
    let dir = tempfile::tempdir().unwrap();
    let e = run_error(dir.path(), "ctrl-beyond", &case("ctrl-beyond")).expect("refused");
    assert!(
        e.contains("valve.pa") && e.contains("valve 40") && e.contains("t = 1.3 s"),
        "{e}"
    );
}

/// A plant whose true state turns NaN while its sensors read finite values (a broken
/// `Plant::advance` contract) stops the run, instead of an empty cell in `trace.csv`.
#[test]
fn a_non_finite_plant_state_stops_the_run() {
    let dir = tempfile::tempdir().unwrap();
    let e = run_error(dir.path(), "plant-state-nan", &case("plant-state-nan")).expect("refused");
    assert!(e.contains("velocity") && e.contains("t = 1.3"), "{e}");
}

/// A trajectory whose rate is NaN for a moment, in a force scenario (where nothing uses the
/// rate), stops the run instead of an empty `velocity_ref_m_per_s` cell.
#[test]
fn a_non_finite_reference_stops_the_run() {
    let dir = tempfile::tempdir().unwrap();
    let doc = case("force-traj-nan-rate");
    let e = run_error(dir.path(), "force-traj-nan-rate", &doc).expect("refused");
    assert!(
        e.contains("reference rate") && e.contains("t = 0.3 s"),
        "{e}"
    );
}

/// A plug-in that panics in `step` (or in `build`) unwinds through `simulate` and
/// `compare`, which leave the previous output directory as it was, no temporary beside it
/// and no lock. A sweep or a fault map records the panic as the error of each run that
/// panicked (exit 1, its files written, the other runs kept); the panic of a `build` met
/// while validating is not caught. With `--jobs 2`, no hang.
#[test]
fn a_panicking_plugin_loses_no_output() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out");
    let o = out.to_str().unwrap();
    for (name, cmd) in [
        ("ctrl-panic", "simulate"),
        ("ctrl-panic-build", "compare"),
        ("ctrl-panic-build", "sweep"),
        ("ctrl-panic", "sweep"),
        ("plant-panic", "sweep"),
        ("outer-panic", "faults"),
    ] {
        let mut doc = case(name);
        doc["run"]
            .as_table_mut()
            .unwrap()
            .insert("duration".to_owned(), 1.35.into());
        let file = write(dir.path(), name, &doc);
        assert_eq!(
            dh(&[
                "simulate",
                "paper-250kg",
                "--no-plots",
                "--set",
                "run.duration=0.05",
                "--out",
                o
            ]),
            ExitCode::SUCCESS
        );
        let before = std::fs::read(out.join("trace.csv")).unwrap();
        let code = match cmd {
            "simulate" => dh(&["simulate", &file, "--no-plots", "--out", o]),
            "compare" => dh(&["compare", "paper-250kg", &file, "--out", o]),
            // The panic comes at t = 1.3 s, so the run of 1.2 s succeeds.
            "sweep" => dh(&[
                "-j",
                "2",
                "sweep",
                &file,
                "--vary",
                "run.duration=1.2,1.35",
                "--out",
                o,
            ]),
            _ => dh(&[
                "-j",
                "2",
                "faults",
                &file,
                "--kind",
                "stuck_closed",
                "--handling",
                "none",
                "--out",
                o,
            ]),
        };
        let caught = cmd == "faults" || (cmd == "sweep" && name != "ctrl-panic-build");
        if caught {
            assert_eq!(code, ExitCode::from(1), "{name} {cmd}");
            let file = if cmd == "sweep" {
                "sweep.json"
            } else {
                "faults.json"
            };
            let runs: serde_json::Value =
                serde_json::from_str(&std::fs::read_to_string(out.join(file)).unwrap()).unwrap();
            let runs = runs["runs"].as_array().unwrap();
            let errors: Vec<&str> = runs.iter().filter_map(|r| r["error"].as_str()).collect();
            assert!(!errors.is_empty(), "{name} {cmd}");
            assert!(
                errors
                    .iter()
                    .all(|e| e.contains("the run panicked") && e.contains("panics")),
                "{errors:?}"
            );
            if cmd == "sweep" {
                assert_eq!(errors.len(), 1, "the 1.2-s run succeeded");
                assert!(runs[0]["metrics"].is_object());
            }
        } else {
            assert_eq!(
                code,
                ExitCode::from(101),
                "{name} {cmd}: the panic, caught by the test"
            );
            assert_eq!(
                std::fs::read(out.join("trace.csv")).unwrap(),
                before,
                "{name} {cmd}"
            );
        }
        let left: Vec<String> = std::fs::read_dir(dir.path())
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .filter(|n| n.starts_with(".dh-") || n.ends_with(".dh-lock"))
            .collect();
        assert!(left.is_empty(), "{name} {cmd} left {left:?}");
        std::fs::remove_dir_all(&out).unwrap();
    }
}

/// The separator of the arguments in `DH_CHILD_ARGS` ([`child_runs_dh`]).
const ARG_SEPARATOR: char = '\u{1f}';

/// Runs `dh -q --no-progress ARGS` as [`in_process`](common::in_process) does, but in a
/// child process (this test binary, running only [`child_runs_dh`]), so that its stderr,
/// where the panic hook writes, can be read; `RUST_BACKTRACE` is set to `backtrace`.
/// Returns the exit code and stderr.
fn dh_child(args: &[&str], backtrace: &str) -> (Option<i32>, String) {
    let out = std::process::Command::new(std::env::current_exe().unwrap())
        .args([
            "--exact",
            "child_runs_dh",
            "--nocapture",
            "--test-threads=1",
        ])
        .env("DH_CHILD_ARGS", args.join(&ARG_SEPARATOR.to_string()))
        .env("RUST_BACKTRACE", backtrace)
        .output()
        .unwrap();
    (
        out.status.code(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

/// Not a test of its own: with `DH_CHILD_ARGS` set (by [`dh_child`]) it runs `dh` with
/// those arguments in this process, which links the test's plug-ins, and exits with its
/// code; without it, it does nothing.
#[test]
fn child_runs_dh() {
    let Ok(args) = std::env::var("DH_CHILD_ARGS") else {
        return;
    };
    let mut all = vec!["dh", "-q", "--no-progress"];
    all.extend(args.split(ARG_SEPARATOR));
    let code = dh_cli::run_from(&all);
    let known = [0, 1, 2, 101]
        .into_iter()
        .find(|&c| code == ExitCode::from(c));
    std::process::exit(known.map_or(99, i32::from));
}

/// A plug-in that panics in every run of a sweep or a fault map prints its panic once
/// (with the backtrace under `RUST_BACKTRACE=1`), not once a run, and one line at the end
/// says how many runs panicked and where their messages are; every run still records its
/// panic (they printed one message and one backtrace a run, 65 for this fault map).
#[test]
fn a_panic_in_every_run_is_printed_once() {
    let dir = tempfile::tempdir().unwrap();
    let mut doc = case("ctrl-panic");
    doc["controller"]["at"] = 0.03.into();
    doc["run"]
        .as_table_mut()
        .unwrap()
        .insert("duration".to_owned(), 0.05.into());
    let file = write(dir.path(), "ctrl-panic", &doc);
    let out = dir.path().join("out");
    let o = out.to_str().unwrap();
    let sweep = [
        "-j",
        "2",
        "sweep",
        &file,
        "--vary",
        "plant.mass=200,250,300,350",
        "--out",
        o,
    ];
    let faults = [
        "-j",
        "2",
        "faults",
        &file,
        "--kind",
        "stuck_closed",
        "--handling",
        "none",
        "--at",
        "0.01",
        "--out",
        o,
    ];
    for (args, runs, place) in [
        (&sweep[..], 4, "the error column of sweep.csv"),
        (&faults[..], 65, "the error field of faults.json"),
    ] {
        for backtrace in ["0", "1"] {
            let (code, err) = dh_child(args, backtrace);
            assert_eq!(code, Some(1), "{args:?}: {err}");
            assert_eq!(err.matches("panicked at").count(), 1, "{args:?}: {err}");
            assert!(
                err.contains("adv_controller panics in step"),
                "{args:?}: {err}"
            );
            let backtraces = err.matches("stack backtrace:").count();
            assert_eq!(backtraces, usize::from(backtrace == "1"), "{args:?}: {err}");
            let note = format!(
                "note: {runs} runs panicked; the panic printed above is the first, the \
                 others were not printed: each run's message is in {place}"
            );
            assert!(err.contains(&note), "{args:?}: {err}");
            // Every run recorded its panic.
            let file = if args.contains(&"sweep") {
                "sweep.json"
            } else {
                "faults.json"
            };
            let text = std::fs::read_to_string(out.join(file)).unwrap();
            assert_eq!(text.matches("the run panicked").count(), runs, "{file}");
            std::fs::remove_dir_all(&out).unwrap();
        }
    }
}
