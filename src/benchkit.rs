//! The bench kit: realistic inputs for benchmarking a force controller, checks that it still
//! makes the right choices, and closures to time.
//!
//! A benchmark of a control step should cycle through the inputs a controller really sees,
//! so that nothing can be cached from one step to the next, and it should first check that
//! the fast code still chooses what a plain reference (or a recorded run) chooses. The kit
//! does both:
//!
//! * [`record`] runs a scenario and returns every control sample ([`ControlSample`]): the
//!   measurements the force controller saw, its force reference and the command the
//!   scenario's controller chose (recorded through a [`RunObserver`], for any
//!   `run.trace_every`);
//! * [`controller`] builds a scenario's force controller, ready to step, told what the
//!   simulator tells it (the valve conditions of `fault_handling.mode = "known"`, wear
//!   levelling), so that a run with faults or wear levelling replays bit for bit;
//! * [`replay`] steps a controller through the samples and returns its commands;
//!   [`check_choices`] compares them with a reference function and [`check_recorded`] with
//!   the recorded commands, each failing with a [`Mismatch`] that names the sample;
//! * [`controller_steps`] and [`scenario_runs`] return the closures a benchmark times: one
//!   control step per call, cycling through the samples, or one whole build-and-run of a
//!   scenario per call.
//!
//! The kit does not depend on criterion (or any harness): the closures go straight into
//! criterion's `Bencher::iter`, so a user's bench uses its own criterion version, and the
//! built-in benches (`benches/`) time exactly what a user's would.
//!
//! ```no_run
//! use criterion::Criterion;
//! use dh::benchkit;
//! use dh::core::ForceControllerConfig;
//!
//! fn bench(c: &mut Criterion) {
//!     let scenario = dh::presets::paper_tracking(250.0);
//!     let samples = benchkit::record(&scenario).unwrap();
//!     let mut controller = benchkit::controller(&scenario).unwrap();
//!     // Outside the timed loop: the controller chooses what the run chose.
//!     benchkit::check_recorded(&mut *controller.clone(), &samples).unwrap();
//!     let mut step = benchkit::controller_steps(&mut *controller, &samples);
//!     c.bench_function("my_controller", |b| b.iter(&mut step));
//! }
//! # fn main() {}
//! ```
//!
//! A scenario file (or a built-in name, with `--set` overrides) loads as `dh` loads it
//! with `dh_cli::scenario::load(path, &["run.duration=0.4"])?.scenario` (the `dh-cli`
//! crate; docs/testing.md, "The bench kit").

use std::fmt;
use std::hint::black_box;

use serde::{Deserialize, Serialize};

use dh_core::faults::healthy_conditions;
use dh_core::{
    DhError, Diagnostics, FaultMode, ForceController, Measurements, Prediction, Result,
    RunObserver, Scenario, Trace, ValveCommand, ValveConditions, ValveFault,
};

/// One control sample of a run: what the force controller saw, the force reference it was
/// given and the command it chose.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct ControlSample {
    /// The measurements of the sample, as the controller received them (quantised position,
    /// filtered velocity, pressures, time).
    pub measurements: Measurements,
    /// The force reference of the sample (N).
    pub force_reference: f64,
    /// The command the run's controller chose.
    pub command: ValveCommand,
}

/// The observer behind [`record`].
struct Recorder {
    samples: Vec<ControlSample>,
}

impl RunObserver for Recorder {
    fn after_step(
        &mut self,
        measurements: &Measurements,
        force_reference: f64,
        command: &ValveCommand,
    ) {
        self.samples.push(ControlSample {
            measurements: *measurements,
            force_reference,
            command: *command,
        });
    }
}

/// Builds and runs `scenario` and returns every control sample of the run, in order (one
/// per `run.sample_time`: 1001 for the paper's 4-s run). Errors are those of
/// [`Scenario::build`] and of the run.
pub fn record(scenario: &Scenario) -> Result<Vec<ControlSample>> {
    let mut recorder = Recorder {
        samples: Vec::new(),
    };
    scenario.build()?.run_observed(&mut recorder)?;
    Ok(recorder.samples)
}

/// The force controller of `scenario`, built and told what the simulator tells it (the
/// whole scenario is validated), at rest: what a step benchmark times, and what
/// [`check_recorded`] replays a run of the scenario with.
///
/// As in a run ([`ForceController::set_valve_conditions`] says when): under
/// `fault_handling.mode = "known"` the controller is told at build that every valve is
/// healthy, and with `fault_handling.wear_levelling` on its valves circulate; under
/// `known` with faults, the controller returned is the scenario's wrapped in a schedule of
/// the faults that, before each step, tells it every fault whose onset is at or before the
/// sample's time (`measurements.time`), as the simulator has by then: one
/// `set_valve_conditions` call per sample at which faults begin (the simulator makes one
/// per onset instant; the built-in searches choose the same either way, which
/// `tests/benchkit.rs` checks bit for bit). The schedule starts over, every valve healthy
/// again, when a sample's time is earlier than the previous one's (as when
/// [`controller_steps`] cycles). Its step does not allocate.
///
/// A scenario under `fault_handling.mode = "identify"` is refused, with an error naming
/// `fault_handling.mode`: what the identifier tells the controller depends on every sensor
/// sample, which the control samples do not hold, so no replay of such a run can be
/// exact.
pub fn controller(scenario: &Scenario) -> Result<Box<dyn ForceController>> {
    let handling = &scenario.fault_handling;
    if handling.mode == FaultMode::Identify {
        return Err(DhError::InvalidConfig {
            field: "fault_handling.mode".to_owned(),
            reason: "the bench kit cannot replay `identify`: what the identifier tells the \
                     controller depends on every sensor sample, which the control samples \
                     do not hold; use `known` (the faults at their onsets) or `none`"
                .to_owned(),
        });
    }
    let simulation = scenario.build()?;
    // The controller as the simulator built and told it (valve conditions, wear levelling).
    let built = dyn_clone::clone_box(simulation.controller());
    if handling.mode != FaultMode::Known || scenario.faults.is_empty() {
        return Ok(built);
    }
    let mut faults = scenario.faults.clone();
    faults.sort_by(|a, b| a.at.total_cmp(&b.at));
    Ok(Box::new(KnownFaults {
        inner: built,
        faults,
        next: 0,
        known: Box::new(healthy_conditions()),
        epsilon: 1e-6 * scenario.run.sensor_period,
        last_time: f64::NEG_INFINITY,
    }))
}

/// A controller under `fault_handling.mode = "known"`, told each fault at its onset as the
/// simulator tells it (see [`controller`]).
#[derive(Debug, Clone)]
struct KnownFaults {
    inner: Box<dyn ForceController>,
    /// The scenario's faults by onset (stable).
    faults: Vec<ValveFault>,
    /// Faults told so far (a prefix of `faults`).
    next: usize,
    /// What the controller has been told.
    known: Box<ValveConditions>,
    /// The simulator's tolerance for onsets at sample instants (s).
    epsilon: f64,
    /// The time of the previous sample (s).
    last_time: f64,
}

impl ForceController for KnownFaults {
    fn step(&mut self, m: &Measurements, force_reference: f64, command: &mut ValveCommand) {
        if m.time < self.last_time && self.next > 0 {
            self.next = 0;
            *self.known = healthy_conditions();
            self.inner.set_valve_conditions(&self.known);
        }
        self.last_time = m.time;
        let mut told = false;
        while let Some(f) = self.faults.get(self.next) {
            if f.at > m.time + self.epsilon {
                break;
            }
            self.known.get_mut(f.path).valves[f.valve] = f.condition();
            self.next += 1;
            told = true;
        }
        if told {
            self.inner.set_valve_conditions(&self.known);
        }
        self.inner.step(m, force_reference, command);
    }

    fn prediction(&self) -> Prediction {
        self.inner.prediction()
    }

    fn diagnostics(&self) -> Diagnostics {
        self.inner.diagnostics()
    }

    fn set_valve_conditions(&mut self, conditions: &ValveConditions) -> bool {
        self.inner.set_valve_conditions(conditions)
    }

    fn set_wear_levelling(&mut self, on: bool) -> bool {
        self.inner.set_wear_levelling(on)
    }
}

/// Steps `controller` once per sample, in order, and returns the command of each step. The
/// command buffer carries over from step to step, as in a simulation, starting from every
/// valve closed.
pub fn replay(
    controller: &mut dyn ForceController,
    samples: &[ControlSample],
) -> Vec<ValveCommand> {
    let mut command = ValveCommand::default();
    samples
        .iter()
        .map(|s| {
            controller.step(&s.measurements, s.force_reference, &mut command);
            command
        })
        .collect()
}

/// What a [`Mismatch`] compared the controller's command with.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Expected {
    /// The reference function of [`check_choices`].
    Reference,
    /// The command recorded in the sample ([`check_recorded`]).
    Recorded,
}

/// A sample on which a controller chose another command than expected.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Mismatch {
    /// Index of the sample in the slice checked.
    pub index: usize,
    /// Time of the sample (s), from its measurements.
    pub time: f64,
    /// Force reference of the sample (N).
    pub force_reference: f64,
    /// The command the controller chose.
    pub chosen: ValveCommand,
    /// The command expected.
    pub expected: ValveCommand,
    /// Where the expected command came from.
    pub source: Expected,
}

/// A command as `pa=.. at=.. pb=.. bt=..`.
struct Codes<'a>(&'a ValveCommand);

impl fmt::Display for Codes<'_> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let c = self.0;
        write!(f, "pa={} at={} pb={} bt={}", c.pa, c.at, c.pb, c.bt)
    }
}

impl fmt::Display for Mismatch {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let source = match self.source {
            Expected::Reference => "the reference",
            Expected::Recorded => "the recorded run",
        };
        write!(
            f,
            "sample {} at t = {} s (force reference {} N): the controller chose {}, {} chose {}",
            self.index,
            self.time,
            self.force_reference,
            Codes(&self.chosen),
            source,
            Codes(&self.expected)
        )
    }
}

impl std::error::Error for Mismatch {}

/// Steps `controller` through `samples` (as [`replay`] does) and checks each command against
/// `reference(measurements, force_reference)`: the first sample where they differ is the
/// error. Pass a freshly built controller: the check steps it once per sample.
pub fn check_choices(
    controller: &mut dyn ForceController,
    samples: &[ControlSample],
    mut reference: impl FnMut(&Measurements, f64) -> ValveCommand,
) -> std::result::Result<(), Mismatch> {
    check(controller, samples, Expected::Reference, |s| {
        reference(&s.measurements, s.force_reference)
    })
}

/// Steps `controller` through `samples` and checks each command against the one recorded in
/// the sample (the run's controller's): the first sample where they differ is the error.
/// Pass a freshly built controller (or a clone of one), since it is stepped once per sample.
pub fn check_recorded(
    controller: &mut dyn ForceController,
    samples: &[ControlSample],
) -> std::result::Result<(), Mismatch> {
    check(controller, samples, Expected::Recorded, |s| s.command)
}

fn check(
    controller: &mut dyn ForceController,
    samples: &[ControlSample],
    source: Expected,
    mut expected: impl FnMut(&ControlSample) -> ValveCommand,
) -> std::result::Result<(), Mismatch> {
    let mut command = ValveCommand::default();
    for (index, s) in samples.iter().enumerate() {
        controller.step(&s.measurements, s.force_reference, &mut command);
        let want = expected(s);
        if command != want {
            return Err(Mismatch {
                index,
                time: s.measurements.time,
                force_reference: s.force_reference,
                chosen: command,
                expected: want,
                source,
            });
        }
    }
    Ok(())
}

/// The closure a step benchmark times: each call steps `controller` once, through the trait
/// object as a simulation does, on the next sample, cycling through `samples`. The inputs
/// and the command pass through [`black_box`], so the compiler can neither precompute the
/// step nor drop it. With criterion: `c.bench_function(name, |b| b.iter(&mut steps))`.
///
/// # Panics
///
/// If `samples` is empty.
pub fn controller_steps<'a>(
    controller: &'a mut dyn ForceController,
    samples: &'a [ControlSample],
) -> impl FnMut() + 'a {
    assert!(
        !samples.is_empty(),
        "controller_steps needs at least one sample"
    );
    let mut command = ValveCommand::default();
    let mut k = 0;
    move || {
        let s = &samples[k];
        k = if k + 1 == samples.len() { 0 } else { k + 1 };
        controller.step(
            black_box(&s.measurements),
            black_box(s.force_reference),
            &mut command,
        );
        black_box(&command);
    }
}

/// The closure a whole-run benchmark times: each call builds and runs `scenario` from the
/// start ([`Scenario::simulate`]) and returns the trace. The scenario is built once here, so
/// that a bad scenario is an error before any timing.
///
/// # Panics
///
/// The closure panics if a run fails (a non-finite state), with the run's error.
pub fn scenario_runs(scenario: &Scenario) -> Result<impl FnMut() -> Trace + '_> {
    scenario.build()?;
    Ok(move || {
        black_box(scenario)
            .simulate()
            .unwrap_or_else(|e| panic!("scenario `{}` failed: {e}", scenario.name))
    })
}
