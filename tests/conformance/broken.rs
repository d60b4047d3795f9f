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
    FourWayValve, LinearOuterLoop, Measurements, ModifiedPid, OuterLoop, OuterLoopConfig, PerPath,
    Plant, PlantConfig, PlantContext, PlantState, Reference, Result, SideCandidates, Valve,
    ValveCommand, ValveConditions, ValveElement, VelocityFilter, VelocityFilterConfig,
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

/// Checks a table of broken plug-ins of one trait. `|BUG, CHECK| CALL` runs the check
/// `CHECK` on the plug-in with the bug `BUG`; then each row
/// `BUG => fails MODULE::NAME ["PHRASE", ...], passes [OTHER, ...];` says that
/// `testkit::MODULE::NAME` fails, with each phrase in its message (the list may be left
/// out), and that each `testkit::MODULE::OTHER` passes.
macro_rules! broken_rows {
    (
        |$bug:ident, $check:ident| $call:expr;
        $(
            $row:expr => fails $module:ident::$fails:ident $([$($says:literal),*])?,
            passes [$($passes:ident),*];
        )+
    ) => {
        $({
            let row = $row;
            let result = {
                let ($bug, $check) = (row, testkit::$module::$fails);
                $call
            };
            let text = fails(result, concat!(stringify!($module), "::", stringify!($fails)));
            let says: &[&str] = &[$($($says),*)?];
            for phrase in says {
                assert!(text.contains(phrase), "{row:?}: {text}");
            }
            $({
                let ($bug, $check) = (row, testkit::$module::$passes);
                $call
            }
            .unwrap_or_else(|e| panic!("{row:?}: {e}"));)*
        })+
    };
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

    fn estimator_inputs(&self) -> Vec<Measurements> {
        draw(proptest::collection::vec(
            strategy::measurements(self.geometry),
            4,
        ))
    }

    /// Eight outer-loop inputs, the first at rest.
    fn loop_inputs(&self) -> Vec<(Measurements, Reference)> {
        let mut inputs = draw(strategy::outer_loop_inputs(self.geometry, 8));
        inputs[0].0.velocity = 0.0;
        inputs[1].0.velocity = 0.1;
        inputs
    }

    fn plant_inputs(&self) -> Vec<(ValveCommand, f64)> {
        draw(strategy::plant_inputs(&self.valve, 4))
    }
}

/// The description of a broken estimator, outer loop, filter or plant: its bug (`B`, one
/// enum per trait).
#[derive(Debug, Clone, Serialize, Deserialize)]
struct Broken<B> {
    bug: B,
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
    /// Takes valve conditions, and once told any (even every valve healthy) chooses the
    /// next opening: a penalty changed by the call itself.
    ConditionsChangeChoice,
    /// Takes valve conditions and ignores them: it still commands the faulty valves.
    CommandsFaultyValves,
    /// Panics on a NaN force reference.
    PanicsOnNan,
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
            told: false,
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
    /// Whether it has been told valve conditions.
    told: bool,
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
            ControllerBug::ConditionsChangeChoice => u64::from(f > 0.0) + u64::from(self.told),
            _ => u64::from(f > 0.0),
        };
        *command = self.codes.map(|_, c| c[k as usize % c.len()]);
        match self.bug {
            ControllerBug::InvalidCode => command.pa = 1 << 63,
            ControllerBug::Allocates => {
                black_box(vec![f; 4]);
            }
            ControllerBug::PanicsOnNan => assert!(!f.is_nan(), "the force reference is NaN"),
            _ => {}
        }
    }

    fn set_valve_conditions(&mut self, _conditions: &ValveConditions) -> bool {
        match self.bug {
            ControllerBug::ConditionsChangeChoice | ControllerBug::CommandsFaultyValves => {
                self.told = true;
                true
            }
            _ => false,
        }
    }
}

#[test]
fn each_broken_controller_fails_its_check() {
    let s = Setup::new();
    let inputs = s.control_inputs();
    broken_rows! {
        |bug, check| check(&BrokenControllerConfig::new(bug), &s.ctx(), &inputs);
        ControllerBug::InvalidCode => fails force_controller::commands_valid
            ["input 0: code 0b1000", "path pa"],
            passes [deterministic, clones_independent, no_allocation];
        ControllerBug::Nondeterministic => fails force_controller::deterministic
            ["input 0: the first build chose"],
            passes [commands_valid, no_allocation];
        ControllerBug::SharedClones => fails force_controller::clones_independent
            ["input 4: the original, after its clone stepped,"],
            passes [commands_valid, deterministic];
        ControllerBug::Allocates => fails force_controller::no_allocation
            ["input 0: the call allocated (1 allocation)"],
            passes [conforms];
        ControllerBug::ConditionsChangeChoice => fails force_controller::healthy_conditions_neutral
            ["input 0: a fresh build chose", "a build told every valve is healthy"],
            passes [commands_valid, deterministic, clones_independent, no_allocation];
        ControllerBug::CommandsFaultyValves => fails force_controller::faults_respected
            ["stuck closed", "opening valve 0, and it is faulty"],
            passes [commands_valid, deterministic, clones_independent, healthy_conditions_neutral];
        ControllerBug::PanicsOnNan => fails force_controller::extreme_inputs
            ["step panicked with force reference = NaN", "the force reference is NaN"],
            passes [commands_valid, deterministic, clones_independent, healthy_conditions_neutral,
                faults_respected, no_allocation];
    }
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

/// How a broken estimator (Heun's predictions) is broken.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
enum EstimatorBug {
    /// Its bounds lie 1 to 2 Pa above the predictions.
    BoundsAbove,
    /// Its subset predictions are one unit in the last place off.
    SubsetOff,
    /// Its bounds of boxes of candidates are Heun's lower bounds alone (no width).
    BoxesFlat,
    /// Copies the index set in every subset prediction.
    Allocates,
    /// Leaves the last candidate's entry of `predict` as it was.
    SkipsLast,
    /// Predicts half of Heun's change of the pressure (a wrong model), and is consistent
    /// about it: its subset predictions and bounds are of that model too.
    HalfStep,
}

/// A broken estimator keeps no state: the description is its own runtime.
#[typetag::serde(name = "conformance_broken_estimator")]
impl EstimatorConfig for Broken<EstimatorBug> {
    fn build(&self, _ctx: &ControlContext<'_>) -> Result<Box<dyn Estimator>> {
        Ok(Box::new(self.clone()))
    }
}

impl Estimator for Broken<EstimatorBug> {
    fn predict(&self, step: &ChamberStep, candidates: &SideCandidates, out: &mut [f64]) {
        let before = out.last().copied();
        Heun {}.predict(step, candidates, out);
        if let (EstimatorBug::SkipsLast, Some(b), Some(last)) = (self.bug, before, out.last_mut()) {
            *last = b;
        }
        if self.bug == EstimatorBug::HalfStep {
            for p in out.iter_mut() {
                *p = step.pressure + 0.5 * (*p - step.pressure);
            }
        }
    }

    fn order(&self) -> u32 {
        Heun {}.order()
    }

    fn predict_bounds(
        &self,
        step: &ChamberStep,
        candidates: &SideCandidates,
        lower: &mut [f64],
        upper: &mut [f64],
    ) -> bool {
        if self.bug == EstimatorBug::HalfStep {
            return false; // no fast path: `predict` alone
        }
        if self.bug == EstimatorBug::BoundsAbove {
            Heun {}.predict(step, candidates, lower);
            for (lo, hi) in lower.iter_mut().zip(upper.iter_mut()) {
                *lo += 1.0;
                *hi = *lo + 1.0;
            }
            return true;
        }
        Heun {}.predict_bounds(step, candidates, lower, upper)
    }

    fn predict_bounds_boxes(
        &self,
        step: &ChamberStep,
        candidates: &SideCandidates,
        boxes: &[[f64; 4]],
        lower: &mut [f64],
        upper: &mut [f64],
    ) -> bool {
        if self.bug == EstimatorBug::HalfStep {
            return false;
        }
        let done = Heun {}.predict_bounds_boxes(step, candidates, boxes, lower, upper);
        if self.bug == EstimatorBug::BoxesFlat {
            upper.copy_from_slice(lower);
        }
        done
    }

    fn predict_subset(
        &self,
        step: &ChamberStep,
        candidates: &SideCandidates,
        indices: &[usize],
        out: &mut [f64],
    ) -> bool {
        if self.bug == EstimatorBug::HalfStep {
            return false;
        }
        if self.bug == EstimatorBug::Allocates {
            black_box(indices.to_vec());
        }
        let done = Heun {}.predict_subset(step, candidates, indices, out);
        if self.bug == EstimatorBug::SubsetOff {
            for &j in indices {
                out[j] = f64::from_bits(out[j].to_bits() + 1);
            }
        }
        done
    }
}

#[test]
fn each_broken_estimator_fails_its_check() {
    let s = Setup::new();
    broken_rows! {
        |bug, check| check(&Broken { bug }, &s.ctx(), &s.estimator_inputs());
        EstimatorBug::BoundsAbove => fails estimator::bounds_bracket
            ["do not bracket the prediction"],
            passes [subset_matches_predict];
        EstimatorBug::SubsetOff => fails estimator::subset_matches_predict
            ["candidate 0: predict_subset wrote"],
            passes [bounds_bracket];
        EstimatorBug::BoxesFlat => fails estimator::bounds_bracket
            ["predict_bounds_boxes' box"],
            passes [subset_matches_predict, no_allocation];
        EstimatorBug::Allocates => fails estimator::no_allocation
            ["predict_subset allocated (1 allocation)"],
            passes [subset_matches_predict, bounds_bracket, predict_writes_every_candidate];
        EstimatorBug::SkipsLast => fails estimator::predict_writes_every_candidate
            ["predict left it as it was"],
            passes [no_allocation];
        EstimatorBug::HalfStep => fails estimator::near_true_solution
            ["the chamber's true pressure after the sample is"],
            passes [predict_writes_every_candidate, subset_matches_predict, bounds_bracket];
    }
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
    /// Declares a linear model whose position PID has no gain.
    InvalidModel,
}

#[typetag::serde(name = "conformance_broken_outer_loop")]
impl OuterLoopConfig for Broken<LoopBug> {
    fn build(&self, _ctx: &ControlContext<'_>) -> Result<Box<dyn OuterLoop>> {
        Ok(Box::new(BrokenLoop {
            bug: self.bug,
            integrator: 0.0,
            shared: Arc::new(Mutex::new(0.0)),
        }))
    }

    fn linear_model(&self) -> Option<LinearOuterLoop> {
        let model = LinearOuterLoop::velocity(19000.0);
        match self.bug {
            LoopBug::InvalidModel => Some(model.with_position(ModifiedPid {
                kp: 0.0,
                ki: 0.0,
                kd: 0.0,
                ..ModifiedPid::paper()
            })),
            _ => Some(model),
        }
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
            LoopBug::SharedClones | LoopBug::InvalidModel => {}
        }
        f
    }
}

#[test]
fn each_broken_outer_loop_fails_its_check() {
    let s = Setup::new();
    broken_rows! {
        |bug, check| check(&Broken { bug }, &s.ctx(), &s.loop_inputs());
        LoopBug::Nondeterministic => fails outer_loop::deterministic, passes [finite_output];
        LoopBug::SharedClones => fails outer_loop::clones_independent,
            passes [deterministic, no_allocation];
        LoopBug::Allocates => fails outer_loop::no_allocation, passes [conforms];
        LoopBug::DividesByVelocity => fails outer_loop::finite_output
            ["input 0: the output is inf"],
            passes [deterministic, linear_model_valid];
        LoopBug::InvalidModel => fails outer_loop::linear_model_valid
            ["linear model", "`position_pid.kp`", "at least one of kp, ki, kd"],
            passes [deterministic, clones_independent, finite_output, no_allocation];
    }
}

#[test]
fn a_non_finite_outer_loop_input_is_refused_not_blamed_on_the_loop() {
    let s = Setup::new();
    let mut nan = s.loop_inputs();
    nan[0].1.rate = f64::NAN;
    let ok = Broken {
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
    /// Forgets the initial position: starts as if every past sample were 0 m.
    ForgetsInitialPosition,
}

#[typetag::serde(name = "conformance_broken_filter")]
impl VelocityFilterConfig for Broken<FilterBug> {
    fn build(&self, ctx: &FilterContext) -> Result<Box<dyn VelocityFilter>> {
        Ok(Box::new(BrokenFilter {
            bug: self.bug,
            period: if self.bug == FilterBug::ForgetsSampleTime {
                0.0
            } else {
                ctx.sample_time
            },
            previous: if self.bug == FilterBug::ForgetsInitialPosition {
                0.0
            } else {
                ctx.initial_position
            },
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

#[test]
fn each_broken_filter_fails_its_check() {
    let (ctx, x) = filter_setup();
    broken_rows! {
        |bug, check| check(&Broken { bug }, &ctx, &x);
        FilterBug::Nondeterministic => fails velocity_filter::deterministic,
            passes [no_allocation];
        FilterBug::SharedClones => fails velocity_filter::clones_independent,
            passes [deterministic, finite_output];
        FilterBug::GrowingHistory => fails velocity_filter::no_allocation
            ["input 0: the call allocated (1 allocation)"],
            passes [conforms];
        FilterBug::ForgetsSampleTime => fails velocity_filter::finite_output
            ["input 0: the output is NaN"],
            passes [];
        FilterBug::ForgetsInitialPosition => fails velocity_filter::starts_at_rest
            ["sample 0 estimates"],
            passes [deterministic, clones_independent, finite_output, no_allocation];
    }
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

#[typetag::serde(name = "conformance_broken_plant")]
impl PlantConfig for Broken<PlantBug> {
    fn build(&self, ctx: &PlantContext<'_>) -> Result<Box<dyn Plant>> {
        let inner = dh::plants::CylinderConfig::paper(250.0).build(ctx)?;
        Ok(Box::new(BrokenPlant {
            bug: self.bug,
            inner,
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

#[test]
fn each_broken_plant_fails_its_check() {
    let s = Setup::new();
    broken_rows! {
        |bug, check| check(&Broken { bug }, &s.plant_ctx(), &s.plant_inputs());
        PlantBug::Nondeterministic => fails plant::deterministic
            ["after input 0: the first build's state"],
            passes [finite_state];
        PlantBug::ForgetsMass => fails plant::finite_state
            ["after input 0: the state is not finite"],
            passes [deterministic];
    }
}

// ---------------------------------------------------------------------------------------
// Trajectories, friction and loads

/// A trajectory, friction model and load broken in one way each (`bug` 0, 1 or 2: sound).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
struct BrokenModel {
    /// 0: NaN after 1.3 s (trajectory), a force that drives the motion above 0.1 m/s
    /// (friction), NaN beyond half the stroke (load); 1: a value that changes from one
    /// call to the next; 2: none; 3: a load that declares a constant force (0 N) it does
    /// not have.
    bug: u8,
}

/// Calls of the broken models, for the bug that changes from one call to the next.
static MODEL_CALLS: AtomicU64 = AtomicU64::new(0);

/// A tiny value that changes on every call, for bug 1.
fn drift(bug: u8) -> f64 {
    if bug == 1 {
        MODEL_CALLS.fetch_add(1, Ordering::Relaxed) as f64 * 1e-9
    } else {
        0.0
    }
}

#[typetag::serde(name = "conformance_broken_trajectory")]
impl dh::core::Trajectory for BrokenModel {
    fn validate(&self) -> Result<()> {
        Ok(())
    }
    fn sample(&self, t: f64) -> Reference {
        let value = if self.bug == 0 && t > 1.3 {
            f64::NAN
        } else {
            0.1 * t
        };
        Reference {
            value: value + drift(self.bug),
            rate: 0.1,
            acceleration: 0.0,
        }
    }
    fn duration(&self) -> f64 {
        2.0
    }
}

#[typetag::serde(name = "conformance_broken_friction")]
impl dh::core::FrictionModel for BrokenModel {
    fn validate(&self) -> Result<()> {
        Ok(())
    }
    fn force(&self, v: f64) -> f64 {
        let f = 100.0 * v + drift(self.bug) * v.signum();
        if self.bug == 0 && v > 0.1 {
            -f
        } else {
            f
        }
    }
}

#[typetag::serde(name = "conformance_broken_load")]
impl dh::core::LoadModel for BrokenModel {
    fn validate(&self) -> Result<()> {
        Ok(())
    }
    fn force(&self, t: f64, x: f64, _v: f64) -> f64 {
        if self.bug == 0 && x > 0.25 {
            f64::NAN
        } else {
            100.0 * t + drift(self.bug)
        }
    }
    fn constant_force(&self) -> Option<f64> {
        (self.bug == 3).then_some(0.0)
    }
}

#[test]
fn each_broken_model_fails_its_check() {
    use dh::testkit::models::{friction_opposes_motion, load_finite, trajectory_finite};
    let (nan, drifts, sound) = (
        BrokenModel { bug: 0 },
        BrokenModel { bug: 1 },
        BrokenModel { bug: 2 },
    );
    let text = fails(trajectory_finite(&nan, 4.0), "models::trajectory_finite");
    assert!(text.contains("the value is NaN"), "{text}");
    let text = fails(trajectory_finite(&drifts, 4.0), "models::trajectory_finite");
    assert!(text.contains("sampled twice at t = 0.0 s"), "{text}");
    trajectory_finite(&sound, 4.0).unwrap();
    let text = fails(
        friction_opposes_motion(&nan, 0.3),
        "models::friction_opposes_motion",
    );
    assert!(
        text.contains("drives the motion instead of opposing it"),
        "{text}"
    );
    let text = fails(
        friction_opposes_motion(&drifts, 0.3),
        "models::friction_opposes_motion",
    );
    assert!(text.contains("asked twice"), "{text}");
    friction_opposes_motion(&sound, 0.3).unwrap();
    let text = fails(load_finite(&nan, 4.0, 0.5, 0.3), "models::load_finite");
    assert!(
        text.contains("x = 0.3 m") && text.contains("the force is NaN"),
        "{text}"
    );
    let text = fails(load_finite(&drifts, 4.0, 0.5, 0.3), "models::load_finite");
    assert!(text.contains("asked twice"), "{text}");
    load_finite(&sound, 4.0, 0.5, 0.3).unwrap();
    let text = fails(
        load_finite(&BrokenModel { bug: 3 }, 4.0, 0.5, 0.3),
        "models::load_finite",
    );
    assert!(
        text.contains("declares the constant force 0.0 N, but at t = 0.2 s"),
        "{text}"
    );
    // Ranges that are no ranges are refused, naming them.
    let text = fails(load_finite(&sound, 4.0, 0.0, 0.3), "models::load_finite");
    assert!(text.contains("the stroke must be finite and > 0"), "{text}");
}
