//! For each check of the conformance kit, a plug-in broken in just that way fails it, with
//! an error naming the check; most of them pass the kit's other checks of their trait, which
//! shows the checks apart.

use std::hint::black_box;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};

use dh::controllers::Heun;
use dh::core::error::check_non_negative;
use dh::core::{
    build_tables, ChamberStep, ControlContext, CylinderGeometry, DhError, Estimator,
    EstimatorConfig, FilterContext, FlowClass, ForceController, ForceControllerConfig,
    FourWayValve, Measurements, OuterLoop, OuterLoopConfig, PerPath, Plant, PlantConfig,
    PlantContext, PlantState, Reference, Result, SideCandidates, Valve, ValveCommand, ValveElement,
    VelocityFilter, VelocityFilterConfig,
};
use dh::testkit::{self, strategy, Conformance};
use proptest::strategy::{Strategy, ValueTree};
use proptest::test_runner::TestRunner;
use serde::{Deserialize, Serialize};

/// A value of `strategy`, the same on every run.
fn draw<S: Strategy>(strategy: S) -> S::Value {
    strategy
        .new_tree(&mut TestRunner::deterministic())
        .expect("the strategy draws")
        .current()
}

/// Asserts that `result` is the failure of `check`, and returns its message.
#[track_caller]
fn fails(result: Conformance, check: &str) -> String {
    let e = result.expect_err("the broken plug-in passed");
    assert_eq!(e.check(), check, "{e}");
    let text = e.to_string();
    assert!(text.contains(&format!("`{check}`")), "{text}");
    text
}

/// A broken plug-in of a table: the kit's check it fails (from [`check!`]), phrases of the
/// failure's message, and checks of the same trait it passes.
struct Row<'a, B, C> {
    bug: B,
    fails: (C, &'static str),
    says: &'a [&'a str],
    passes: &'a [C],
}

/// The check `testkit::MODULE::CHECK` and its name, `MODULE::CHECK`.
macro_rules! check {
    ($module:ident :: $check:ident) => {
        (
            testkit::$module::$check as _,
            concat!(stringify!($module), "::", stringify!($check)),
        )
    };
}

/// For each row, `run(bug, check)` fails the row's check with every phrase of `says` in
/// the message, and passes each of `passes`.
#[track_caller]
fn check_rows<B: Copy + std::fmt::Debug, C: Copy>(
    rows: &[Row<'_, B, C>],
    run: impl Fn(B, C) -> Conformance,
) {
    for row in rows {
        let (check, name) = row.fails;
        let text = fails(run(row.bug, check), name);
        for phrase in row.says {
            assert!(text.contains(phrase), "{:?}: {text}", row.bug);
        }
        for &pass in row.passes {
            run(row.bug, pass).unwrap_or_else(|e| panic!("{:?}: {e}", row.bug));
        }
    }
}

const SAMPLE_TIME: f64 = 4e-3;

/// The paper's valve and cylinder, the context every broken plug-in is built against.
struct Setup {
    geometry: CylinderGeometry,
    valve: FourWayValve,
}

impl Setup {
    fn new() -> Self {
        Self {
            geometry: CylinderGeometry::paper(),
            valve: dh::valves::paper_equal_4x16(),
        }
    }

    fn ctx(&self) -> ControlContext<'_> {
        ControlContext {
            geometry: &self.geometry,
            valve: &self.valve,
            sample_time: SAMPLE_TIME,
        }
    }

    fn plant_ctx(&self) -> PlantContext<'_> {
        PlantContext {
            geometry: &self.geometry,
            valve: &self.valve,
        }
    }

    /// Eight force-controller inputs (not a multiple of the 17 openings per path).
    fn control_inputs(&self) -> Vec<(Measurements, f64)> {
        draw(strategy::control_inputs(self.geometry, 8))
    }
}

// ---------------------------------------------------------------------------------------
// Force controllers

/// How a [`BrokenController`] is broken.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
enum ControllerBug {
    /// Writes a code that is not one of the DFCU's openings.
    InvalidCode,
    /// Chooses by a counter in a static, shared by every instance.
    Nondeterministic,
    /// Chooses by a counter behind an `Arc<Mutex>`, shared with its clones.
    SharedClones,
    /// Allocates a buffer every step.
    Allocates,
    /// Refuses a bad `gain` with an error that names no field.
    ErrorWithoutField,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
struct BrokenControllerConfig {
    bug: ControllerBug,
    gain: f64,
}

impl BrokenControllerConfig {
    fn new(bug: ControllerBug) -> Self {
        Self { bug, gain: 1.0 }
    }
}

#[typetag::serde(name = "conformance_broken_controller")]
impl ForceControllerConfig for BrokenControllerConfig {
    fn build(&self, ctx: &ControlContext<'_>) -> Result<Box<dyn ForceController>> {
        if self.bug == ControllerBug::ErrorWithoutField && self.gain < 0.0 {
            return Err(DhError::NonFiniteState {
                time: 0.0,
                state: "gain",
            });
        }
        check_non_negative("gain", self.gain)?;
        let tables = build_tables(ctx.valve)?;
        Ok(Box::new(BrokenController {
            bug: self.bug,
            codes: tables.map(|_, t| t.codes.clone()),
            shared: Arc::new(Mutex::new(0)),
        }))
    }
}

static CONTROLLER_STEPS: AtomicU64 = AtomicU64::new(0);

/// Chooses, on each path, the opening of index `k` modulo the number of openings, where `k`
/// is 0 unless the bug makes it a counter.
#[derive(Debug, Clone)]
struct BrokenController {
    bug: ControllerBug,
    codes: PerPath<Vec<u64>>,
    shared: Arc<Mutex<u64>>,
}

impl ForceController for BrokenController {
    fn step(&mut self, _m: &Measurements, f: f64, command: &mut ValveCommand) {
        let k = match self.bug {
            ControllerBug::Nondeterministic => CONTROLLER_STEPS.fetch_add(1, Ordering::Relaxed),
            ControllerBug::SharedClones => {
                let mut n = self.shared.lock().unwrap();
                *n += 1;
                *n
            }
            _ => u64::from(f > 0.0),
        };
        *command = self.codes.map(|_, c| c[k as usize % c.len()]);
        match self.bug {
            ControllerBug::InvalidCode => command.pa = 1 << 63,
            ControllerBug::Allocates => {
                black_box(vec![f; 4]);
            }
            _ => {}
        }
    }
}

type ControllerCheck =
    fn(&dyn ForceControllerConfig, &ControlContext<'_>, &[(Measurements, f64)]) -> Conformance;

#[test]
fn each_broken_controller_fails_its_check() {
    use testkit::force_controller::{
        clones_independent, commands_valid, conforms, deterministic, no_allocation,
    };
    let s = Setup::new();
    let inputs = s.control_inputs();
    let rows: [Row<'_, ControllerBug, ControllerCheck>; 4] = [
        Row {
            bug: ControllerBug::InvalidCode,
            fails: check!(force_controller::commands_valid),
            says: &["input 0: code 0b1000", "path pa"],
            passes: &[deterministic, clones_independent, no_allocation],
        },
        Row {
            bug: ControllerBug::Nondeterministic,
            fails: check!(force_controller::deterministic),
            says: &["input 0: the first build chose"],
            passes: &[commands_valid, no_allocation],
        },
        Row {
            bug: ControllerBug::SharedClones,
            fails: check!(force_controller::clones_independent),
            says: &["input 4: the original, after its clone stepped,"],
            passes: &[commands_valid, deterministic],
        },
        Row {
            bug: ControllerBug::Allocates,
            fails: check!(force_controller::no_allocation),
            says: &["input 0: the call allocated 1 times"],
            passes: &[conforms],
        },
    ];
    check_rows(&rows, |bug, check| {
        check(&BrokenControllerConfig::new(bug), &s.ctx(), &inputs)
    });
}

#[test]
fn a_controller_error_without_a_field_fails_errors_name_field() {
    let s = Setup::new();
    let mut bad = BrokenControllerConfig::new(ControllerBug::ErrorWithoutField);
    bad.gain = -1.0;
    let text = fails(
        testkit::force_controller::errors_name_field(&bad, &s.ctx()),
        "force_controller::errors_name_field",
    );
    assert!(text.contains("names no field"), "{text}");
    // Accepting a bad value fails too; refusing it by name passes.
    let good = BrokenControllerConfig::new(ControllerBug::ErrorWithoutField);
    let text = fails(
        testkit::force_controller::errors_name_field(&good, &s.ctx()),
        "force_controller::errors_name_field",
    );
    assert!(text.contains("was accepted"), "{text}");
    let mut named = BrokenControllerConfig::new(ControllerBug::InvalidCode);
    named.gain = -1.0;
    testkit::force_controller::errors_name_field(&named, &s.ctx()).unwrap();
    fails(
        testkit::error_names_field(bad.build(&s.ctx())),
        "error_names_field",
    );
}

// ---------------------------------------------------------------------------------------
// Estimators

/// How a [`BrokenEstimator`] (Heun's predictions) is broken.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
enum EstimatorBug {
    /// Its bounds lie 1 to 2 Pa above the predictions.
    BoundsAbove,
    /// Its subset predictions are one unit in the last place off.
    SubsetOff,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
struct BrokenEstimatorConfig {
    bug: EstimatorBug,
}

#[typetag::serde(name = "conformance_broken_estimator")]
impl EstimatorConfig for BrokenEstimatorConfig {
    fn build(&self, _ctx: &ControlContext<'_>) -> Result<Box<dyn Estimator>> {
        Ok(Box::new(BrokenEstimator {
            bug: self.bug,
            inner: Heun {},
        }))
    }
}

#[derive(Debug, Clone)]
struct BrokenEstimator {
    bug: EstimatorBug,
    inner: Heun,
}

impl Estimator for BrokenEstimator {
    fn predict(&self, step: &ChamberStep, candidates: &SideCandidates, out: &mut [f64]) {
        self.inner.predict(step, candidates, out);
    }

    fn order(&self) -> u32 {
        2
    }

    fn predict_bounds(
        &self,
        step: &ChamberStep,
        candidates: &SideCandidates,
        lower: &mut [f64],
        upper: &mut [f64],
    ) -> bool {
        if self.bug == EstimatorBug::BoundsAbove {
            self.inner.predict(step, candidates, lower);
            for (lo, hi) in lower.iter_mut().zip(upper.iter_mut()) {
                *lo += 1.0;
                *hi = *lo + 1.0;
            }
            return true;
        }
        self.inner.predict_bounds(step, candidates, lower, upper)
    }

    fn predict_subset(
        &self,
        step: &ChamberStep,
        candidates: &SideCandidates,
        indices: &[usize],
        out: &mut [f64],
    ) -> bool {
        let done = self.inner.predict_subset(step, candidates, indices, out);
        if self.bug == EstimatorBug::SubsetOff {
            for &j in indices {
                out[j] = f64::from_bits(out[j].to_bits() + 1);
            }
        }
        done
    }
}

fn estimator_inputs(s: &Setup) -> Vec<Measurements> {
    draw(proptest::collection::vec(
        strategy::measurements(s.geometry),
        4,
    ))
}

type EstimatorCheck = fn(&dyn EstimatorConfig, &ControlContext<'_>, &[Measurements]) -> Conformance;

#[test]
fn each_broken_estimator_fails_its_check() {
    use testkit::estimator::{bounds_bracket, subset_matches_predict};
    let s = Setup::new();
    let inputs = estimator_inputs(&s);
    let rows: [Row<'_, EstimatorBug, EstimatorCheck>; 2] = [
        Row {
            bug: EstimatorBug::BoundsAbove,
            fails: check!(estimator::bounds_bracket),
            says: &["do not bracket the prediction"],
            passes: &[subset_matches_predict],
        },
        Row {
            bug: EstimatorBug::SubsetOff,
            fails: check!(estimator::subset_matches_predict),
            says: &["candidate 0: predict_subset wrote"],
            passes: &[bounds_bracket],
        },
    ];
    check_rows(&rows, |bug, check| {
        check(&BrokenEstimatorConfig { bug }, &s.ctx(), &inputs)
    });
}

// ---------------------------------------------------------------------------------------
// Outer loops

/// How a [`BrokenLoop`] (a P velocity loop with a position integrator) is broken.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
enum LoopBug {
    /// Adds a counter in a static, shared by every instance.
    Nondeterministic,
    /// Keeps its integrator behind an `Arc<Mutex>`, shared with its clones.
    SharedClones,
    /// Allocates every call.
    Allocates,
    /// Divides its friction compensation by the velocity estimate: infinite at rest.
    DividesByVelocity,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
struct BrokenLoopConfig {
    bug: LoopBug,
}

#[typetag::serde(name = "conformance_broken_outer_loop")]
impl OuterLoopConfig for BrokenLoopConfig {
    fn build(&self, _ctx: &ControlContext<'_>) -> Result<Box<dyn OuterLoop>> {
        Ok(Box::new(BrokenLoop {
            bug: self.bug,
            integrator: 0.0,
            shared: Arc::new(Mutex::new(0.0)),
        }))
    }
}

static LOOP_CALLS: AtomicU64 = AtomicU64::new(0);

#[derive(Debug, Clone)]
struct BrokenLoop {
    bug: LoopBug,
    integrator: f64,
    shared: Arc<Mutex<f64>>,
}

impl OuterLoop for BrokenLoop {
    fn force_reference(&mut self, m: &Measurements, r: &Reference) -> f64 {
        let error = r.value - m.position;
        let integrator = match self.bug {
            LoopBug::SharedClones => {
                let mut i = self.shared.lock().unwrap();
                *i += error;
                *i
            }
            _ => {
                self.integrator += error;
                self.integrator
            }
        };
        let mut f = 19000.0 * (r.rate - m.velocity) + 1000.0 * integrator;
        match self.bug {
            LoopBug::Nondeterministic => f += LOOP_CALLS.fetch_add(1, Ordering::Relaxed) as f64,
            LoopBug::Allocates => f += black_box(Box::new(1.0)).as_ref(),
            LoopBug::DividesByVelocity => f += 250.0 / m.velocity,
            LoopBug::SharedClones => {}
        }
        f
    }
}

/// Eight outer-loop inputs, the first at rest.
fn loop_inputs(s: &Setup) -> Vec<(Measurements, Reference)> {
    let mut inputs = draw(strategy::outer_loop_inputs(s.geometry, 8));
    inputs[0].0.velocity = 0.0;
    inputs[1].0.velocity = 0.1;
    inputs
}

type LoopCheck =
    fn(&dyn OuterLoopConfig, &ControlContext<'_>, &[(Measurements, Reference)]) -> Conformance;

#[test]
fn each_broken_outer_loop_fails_its_check() {
    use testkit::outer_loop::{conforms, deterministic, finite_output, no_allocation};
    let s = Setup::new();
    let inputs = loop_inputs(&s);
    let rows: [Row<'_, LoopBug, LoopCheck>; 4] = [
        Row {
            bug: LoopBug::Nondeterministic,
            fails: check!(outer_loop::deterministic),
            says: &[],
            passes: &[finite_output],
        },
        Row {
            bug: LoopBug::SharedClones,
            fails: check!(outer_loop::clones_independent),
            says: &[],
            passes: &[deterministic, no_allocation],
        },
        Row {
            bug: LoopBug::Allocates,
            fails: check!(outer_loop::no_allocation),
            says: &[],
            passes: &[conforms],
        },
        Row {
            bug: LoopBug::DividesByVelocity,
            fails: check!(outer_loop::finite_output),
            says: &["input 0: the output is inf"],
            passes: &[deterministic],
        },
    ];
    check_rows(&rows, |bug, check| {
        check(&BrokenLoopConfig { bug }, &s.ctx(), &inputs)
    });
}

#[test]
fn a_non_finite_outer_loop_input_is_refused_not_blamed_on_the_loop() {
    let s = Setup::new();
    let mut nan = loop_inputs(&s);
    nan[0].1.rate = f64::NAN;
    let ok = BrokenLoopConfig {
        bug: LoopBug::SharedClones,
    };
    let text = fails(
        testkit::outer_loop::finite_output(&ok, &s.ctx(), &nan),
        "outer_loop::finite_output",
    );
    assert!(text.contains("input 0 is not finite"), "{text}");
}

// ---------------------------------------------------------------------------------------
// Velocity filters

/// How a [`BrokenFilter`] (a backward difference) is broken.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
enum FilterBug {
    /// Adds a counter in a static, shared by every instance.
    Nondeterministic,
    /// Keeps the previous position behind an `Arc<Mutex>`, shared with its clones.
    SharedClones,
    /// Keeps every position in a growing history.
    GrowingHistory,
    /// Forgets the sample time: divides by zero.
    ForgetsSampleTime,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
struct BrokenFilterConfig {
    bug: FilterBug,
}

#[typetag::serde(name = "conformance_broken_filter")]
impl VelocityFilterConfig for BrokenFilterConfig {
    fn build(&self, ctx: &FilterContext) -> Result<Box<dyn VelocityFilter>> {
        Ok(Box::new(BrokenFilter {
            bug: self.bug,
            period: if self.bug == FilterBug::ForgetsSampleTime {
                0.0
            } else {
                ctx.sample_time
            },
            previous: ctx.initial_position,
            shared: Arc::new(Mutex::new(ctx.initial_position)),
            history: Vec::new(),
        }))
    }
}

static FILTER_CALLS: AtomicU64 = AtomicU64::new(0);

#[derive(Debug, Clone)]
struct BrokenFilter {
    bug: FilterBug,
    period: f64,
    previous: f64,
    shared: Arc<Mutex<f64>>,
    history: Vec<f64>,
}

impl VelocityFilter for BrokenFilter {
    fn update(&mut self, position: f64) -> f64 {
        let previous = match self.bug {
            FilterBug::SharedClones => {
                let mut p = self.shared.lock().unwrap();
                std::mem::replace(&mut *p, position)
            }
            _ => std::mem::replace(&mut self.previous, position),
        };
        let mut v = (position - previous) / self.period;
        match self.bug {
            FilterBug::Nondeterministic => {
                v += 1e-6 * FILTER_CALLS.fetch_add(1, Ordering::Relaxed) as f64
            }
            FilterBug::GrowingHistory => self.history.push(position),
            _ => {}
        }
        v
    }
}

fn filter_setup() -> (FilterContext, Vec<f64>) {
    let positions = draw(strategy::positions(CylinderGeometry::paper(), 12));
    let ctx = FilterContext {
        sample_time: 1e-3,
        initial_position: positions[0],
    };
    (ctx, positions)
}

type FilterCheck = fn(&dyn VelocityFilterConfig, &FilterContext, &[f64]) -> Conformance;

#[test]
fn each_broken_filter_fails_its_check() {
    use testkit::velocity_filter::{conforms, deterministic, finite_output, no_allocation};
    let (ctx, x) = filter_setup();
    let rows: [Row<'_, FilterBug, FilterCheck>; 4] = [
        Row {
            bug: FilterBug::Nondeterministic,
            fails: check!(velocity_filter::deterministic),
            says: &[],
            passes: &[no_allocation],
        },
        Row {
            bug: FilterBug::SharedClones,
            fails: check!(velocity_filter::clones_independent),
            says: &[],
            passes: &[deterministic, finite_output],
        },
        Row {
            bug: FilterBug::GrowingHistory,
            fails: check!(velocity_filter::no_allocation),
            says: &["input 0: the call allocated 1 times"],
            passes: &[conforms],
        },
        Row {
            bug: FilterBug::ForgetsSampleTime,
            fails: check!(velocity_filter::finite_output),
            says: &["input 0: the output is NaN"],
            passes: &[],
        },
    ];
    check_rows(&rows, |bug, check| {
        check(&BrokenFilterConfig { bug }, &ctx, &x)
    });
}

// ---------------------------------------------------------------------------------------
// Valves

/// How a [`BrokenValve`] (two paper valves) is broken.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
enum ValveBug {
    /// Lists an opening that names a third valve.
    CodeBeyondValves,
    /// Gives its valves the largest finite coefficient: every flow overflows to infinity.
    OverflowingCoefficients,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
struct BrokenValve {
    bug: ValveBug,
}

#[typetag::serde(name = "conformance_broken_valve")]
impl Valve for BrokenValve {
    fn elements(&self) -> Result<Vec<ValveElement>> {
        let paper = dh::valves::ValveSpec::paper().element(1.0, 1.0)?;
        let flow_coefficient = match self.bug {
            ValveBug::OverflowingCoefficients => f64::MAX,
            ValveBug::CodeBeyondValves => paper.flow_coefficient,
        };
        let e = ValveElement {
            flow_coefficient,
            class: FlowClass::PAPER,
            ..paper
        };
        Ok(vec![e; 2])
    }

    fn openings(&self) -> Result<Vec<u64>> {
        Ok(match self.bug {
            ValveBug::CodeBeyondValves => vec![0, 0b01, 0b100],
            ValveBug::OverflowingCoefficients => vec![0, 0b01, 0b11],
        })
    }
}

#[test]
fn a_valve_naming_a_missing_valve_fails_table_builds() {
    let v = BrokenValve {
        bug: ValveBug::CodeBeyondValves,
    };
    let text = fails(testkit::valve::table_builds(&v), "valve::table_builds");
    assert!(text.contains("openings"), "{text}");
}

#[test]
fn a_valve_whose_flows_overflow_fails_flows_monotone() {
    let v = BrokenValve {
        bug: ValveBug::OverflowingCoefficients,
    };
    testkit::valve::table_builds(&v).unwrap();
    let text = fails(
        testkit::valve::flows_monotone(&v, 21e6),
        "valve::flows_monotone",
    );
    assert!(
        text.contains("opening 1 (code 0b1) from 1.3125e6 Pa to 0e0 Pa is inf"),
        "{text}"
    );
}

// ---------------------------------------------------------------------------------------
// Plants

/// How a [`BrokenPlant`] is broken.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
enum PlantBug {
    /// The paper's cylinder, with a counter in a static added to its position.
    Nondeterministic,
    /// A toy mass driven by the number of open valves, which forgets its mass (zero).
    ForgetsMass,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
struct BrokenPlantConfig {
    bug: PlantBug,
}

#[typetag::serde(name = "conformance_broken_plant")]
impl PlantConfig for BrokenPlantConfig {
    fn build(&self, ctx: &PlantContext<'_>) -> Result<Box<dyn Plant>> {
        Ok(Box::new(BrokenPlant {
            bug: self.bug,
            inner: dh::plants::CylinderConfig::paper(250.0).build(ctx)?,
            noise: 0.0,
            toy: (0.2, 0.0),
            command: ValveCommand::default(),
            time: 0.0,
        }))
    }
}

static PLANT_ADVANCES: AtomicU64 = AtomicU64::new(0);

#[derive(Debug, Clone)]
struct BrokenPlant {
    bug: PlantBug,
    inner: Box<dyn Plant>,
    noise: f64,
    /// The toy's position and velocity.
    toy: (f64, f64),
    command: ValveCommand,
    time: f64,
}

impl Plant for BrokenPlant {
    fn command(&mut self, command: &ValveCommand) {
        self.inner.command(command);
        self.command = *command;
    }

    fn advance(&mut self, duration: f64) -> Result<()> {
        self.time += duration;
        match self.bug {
            PlantBug::Nondeterministic => {
                self.noise = 1e-9 * PLANT_ADVANCES.fetch_add(1, Ordering::Relaxed) as f64;
                self.inner.advance(duration)
            }
            PlantBug::ForgetsMass => {
                let c = self.command;
                let open = |code: u64| f64::from(code.count_ones());
                let force = 1000.0 * (open(c.pa) + open(c.bt) - open(c.pb) - open(c.at));
                let mass = 0.0;
                self.toy.1 += duration * force / mass;
                self.toy.0 += duration * self.toy.1;
                Ok(())
            }
        }
    }

    fn state(&self) -> PlantState {
        match self.bug {
            PlantBug::Nondeterministic => {
                let mut s = self.inner.state();
                s.position += self.noise;
                s
            }
            PlantBug::ForgetsMass => PlantState {
                time: self.time,
                position: self.toy.0,
                velocity: self.toy.1,
                ..PlantState::default()
            },
        }
    }

    fn sense(&self) -> Measurements {
        Measurements {
            position: self.state().position,
            ..self.inner.sense()
        }
    }
}

fn plant_inputs(s: &Setup) -> Vec<(ValveCommand, f64)> {
    draw(strategy::plant_inputs(&s.valve, 4))
}

type PlantCheck = fn(&dyn PlantConfig, &PlantContext<'_>, &[(ValveCommand, f64)]) -> Conformance;

#[test]
fn each_broken_plant_fails_its_check() {
    use testkit::plant::{deterministic, finite_state};
    let s = Setup::new();
    let inputs = plant_inputs(&s);
    let rows: [Row<'_, PlantBug, PlantCheck>; 2] = [
        Row {
            bug: PlantBug::Nondeterministic,
            fails: check!(plant::deterministic),
            says: &["after input 0: the first build's state"],
            passes: &[finite_state],
        },
        Row {
            bug: PlantBug::ForgetsMass,
            fails: check!(plant::finite_state),
            says: &["after input 0: the state is not finite"],
            passes: &[deterministic],
        },
    ];
    check_rows(&rows, |bug, check| {
        check(&BrokenPlantConfig { bug }, &s.plant_ctx(), &inputs)
    });
}
