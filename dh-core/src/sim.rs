//! The closed-loop simulator: a [`Scenario`] (plant, valve, controllers, reference, run
//! settings) and its multi-rate simulation into a [`Trace`].
//!
//! Rates: the plant integrates in its own fine steps (the cylinder's RK4 at 25 us by
//! default); the sensors are sampled every `run.sensor_period` (1 ms: encoder position, the
//! velocity filter, pressures); the controller runs every `run.sample_time` (4 ms): the outer
//! loop turns the motion reference into a force reference, the force controller picks the
//! valve command, and the plant's valves follow it through their delay and ramp.
//!
//! Without an outer loop the trajectory's value is the force reference (N); this is how the
//! force-control experiments run. The simulation is deterministic: the same scenario gives
//! bitwise-identical traces.

use serde::{Deserialize, Serialize};

use crate::control::{
    ControlContext, FilterContext, ForceController, ForceControllerConfig, Measurements, OuterLoop,
    OuterLoopConfig, Prediction, SideCandidates, VelocityFilter, VelocityFilterConfig,
};
use crate::energy::EnergyMetrics;
use crate::error::{check_positive, DhError, Number, Result, Within};
use crate::faults::{FaultHandling, FaultReport, FaultRun, ValveFault};
use crate::geometry::{Chamber, CylinderGeometry};
use crate::metrics::{Metrics, MetricsAccumulator};
use crate::plant::{Plant, PlantConfig, PlantContext, PlantState};
use crate::trace::number;
use crate::trajectory::{Reference, Trajectory};
use crate::valve::{build_tables, FourWayValve, Path, PerPath, ValveCommand};

pub use crate::trace::{Trace, TraceRow, TraceSink};

/// Run settings of a scenario. SI units.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RunSettings {
    /// Simulated time (s); `None`: the trajectory's duration.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub duration: Option<f64>,
    /// Controller sampling period Ts (s). Paper: 4e-3.
    pub sample_time: f64,
    /// Sensor sampling period (s), a whole fraction of `sample_time`. Paper: 1e-3.
    pub sensor_period: f64,
    /// Record every n-th sensor sample in the trace (1: all).
    pub trace_every: usize,
}

impl Default for RunSettings {
    fn default() -> Self {
        Self {
            duration: None,
            sample_time: 4e-3,
            sensor_period: 1e-3,
            trace_every: 1,
        }
    }
}

/// A complete, serialisable description of one closed-loop simulation.
///
/// Every plug-in is named by its `type` tag in a scenario file; see `docs/scenarios.md`.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scenario {
    /// Short name, used in reports.
    #[serde(default)]
    pub name: String,
    /// One line describing the scenario.
    #[serde(default)]
    pub description: String,
    /// The cylinder, shared by plant and controller.
    #[serde(default)]
    pub cylinder: CylinderGeometry,
    /// The four-way valve, shared by plant and controller.
    pub valve: FourWayValve,
    /// The physical plant.
    pub plant: Box<dyn PlantConfig>,
    /// The velocity estimate from sampled positions.
    pub velocity_filter: Box<dyn VelocityFilterConfig>,
    /// The force controller.
    pub controller: Box<dyn ForceControllerConfig>,
    /// The outer (position/velocity) loop; absent: the trajectory is the force reference.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub outer_loop: Option<Box<dyn OuterLoopConfig>>,
    /// The reference signal.
    pub trajectory: Box<dyn Trajectory>,
    /// Rates and duration.
    #[serde(default)]
    pub run: RunSettings,
    /// Valve faults the plant applies at their onsets (`[[faults]]`); none by default.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub faults: Vec<ValveFault>,
    /// What the controller does about faults, and the valve assignment.
    #[serde(default)]
    pub fault_handling: FaultHandling,
}

/// The most sensor samples one run may take (`run.duration / run.sensor_period`), checked
/// when the scenario is built: 6,250 times the paper's 4 s run at 1 ms.
pub const MAX_SENSOR_SAMPLES: u64 = 1_000_000_000;

/// The most plant integration steps one run may take (sensor samples times the plant's
/// [`Plant::integration_steps`] per sample, valve break points aside), checked when the
/// scenario is built: 6,250 times the paper's run of 160,000 steps, about 7 minutes on one
/// core of a 2-core machine.
pub const MAX_INTEGRATION_STEPS: u64 = 1_000_000_000;

/// The most rows one run's trace may have (`sensor samples / run.trace_every + 1`),
/// checked when the scenario is built: 2,500 times the paper's 4,001, about 3.7 GB of
/// `trace.csv` (about 370 bytes a row) or 2.3 GB held in memory as a [`Trace`] (232
/// bytes a row); `dh simulate` streams the rows to its file instead of holding them.
pub const MAX_TRACE_ROWS: u64 = 10_000_000;

/// A scenario made ready to run: every plug-in built, so every parameter validated.
#[derive(Debug, Clone)]
pub struct Simulation {
    plant: Box<dyn Plant>,
    velocity_filter: Box<dyn VelocityFilter>,
    controller: Box<dyn ForceController>,
    outer_loop: Option<Box<dyn OuterLoop>>,
    trajectory: Box<dyn Trajectory>,
    duration: f64,
    sensor_period: f64,
    trace_every: usize,
    sensor_steps: usize,
    control_every: usize,
    integration_steps: u64,
    /// The metrics of the last run, at the full sensor rate.
    metrics: MetricsAccumulator,
    /// Whether it has run: the plug-ins are then in their final state, so it may not run
    /// again.
    ran: bool,
    /// The number of valves of each DFCU (for the per-valve switch counts).
    valve_counts: PerPath<usize>,
    /// The scenario's faults, their handling and what became of them.
    faults: FaultRun,
}

impl Scenario {
    /// Validates the scenario and builds every plug-in. Errors name the full dotted key of
    /// the field (`plant.mass`, `controller.n_cand`, `valve.pa.count`).
    pub fn build(&self) -> Result<Simulation> {
        self.cylinder.validate().within("cylinder")?;
        // The valve is shared by plant and controller: validated once here, so that its
        // errors name `valve.*` rather than the plug-in that met them first.
        let tables = build_tables(&self.valve).within("valve")?;
        SideCandidates::check_size(Chamber::A, &tables.pa, &tables.at)?;
        SideCandidates::check_size(Chamber::B, &tables.pb, &tables.bt)?;
        let run = &self.run;
        check_positive("sample_time", run.sample_time).within("run")?;
        check_positive("sensor_period", run.sensor_period).within("run")?;
        if run.trace_every == 0 {
            return Err(DhError::InvalidParameter {
                field: "run.trace_every".to_owned(),
                value: 0.0,
                reason: "must be at least 1".to_owned(),
            });
        }
        let ratio = run.sample_time / run.sensor_period;
        let control_every = ratio.round() as usize;
        // An infinite ratio (1e308 / 1e-3) would pass the tolerance below (inf > inf is false).
        if !ratio.is_finite()
            || control_every == 0
            || (ratio - control_every as f64).abs() > 1e-9 * ratio
        {
            // The controller runs every whole number of sensor samples: a sample time
            // shorter than the sensor period is the sample time's fault.
            return Err(if ratio.is_finite() && control_every == 0 {
                DhError::InvalidParameter {
                    field: "run.sample_time".to_owned(),
                    value: run.sample_time,
                    reason: format!(
                        "is shorter than run.sensor_period = {} s: the controller runs every \
                         whole number of sensor samples, at least one",
                        Number(run.sensor_period)
                    ),
                }
            } else {
                DhError::InvalidParameter {
                    field: "run.sensor_period".to_owned(),
                    value: run.sensor_period,
                    reason: format!(
                        "must divide run.sample_time = {} s into a whole number of samples: \
                         the controller runs every whole number of sensor samples",
                        Number(run.sample_time)
                    ),
                }
            });
        }
        self.trajectory.validate().within("trajectory")?;
        let duration = run.duration.unwrap_or_else(|| self.trajectory.duration());
        check_positive("duration", duration).within("run")?;
        let steps = (duration / run.sensor_period).round();
        // The key to blame: a sensor period far below the paper's, else the duration (the
        // trajectory's when `run.duration` is not set).
        let (duration_key, what) = if run.duration.is_some() {
            ("run.duration", "a run.duration")
        } else {
            ("trajectory", "the trajectory's duration")
        };
        let samples_key = if run.sensor_period < 1e-4 {
            "run.sensor_period"
        } else {
            duration_key
        };
        if steps > MAX_SENSOR_SAMPLES as f64 {
            return Err(DhError::InvalidConfig {
                field: samples_key.to_owned(),
                reason: format!(
                    "the run would take {} sensor samples ({what} of {} s at \
                     run.sensor_period = {} s), more than the limit of {MAX_SENSOR_SAMPLES} per \
                     run",
                    // `inf` where the count overflows (number::format gives "").
                    Number(steps),
                    number::format(duration),
                    number::format(run.sensor_period)
                ),
            });
        }
        let sensor_steps = steps as usize;
        if sensor_steps == 0 {
            return Err(DhError::InvalidParameter {
                field: "run.duration".to_owned(),
                value: duration,
                reason: format!(
                    "must be at least one sensor period, run.sensor_period = {} s (nothing \
                     would be simulated)",
                    Number(run.sensor_period)
                ),
            });
        }
        // The run covers whole sensor periods: report the time it simulates, which differs
        // from the duration asked for when that is no whole number of periods.
        let simulated = sensor_steps as f64 * run.sensor_period;
        let duration = if (simulated - duration).abs() <= 1e-9 * duration {
            duration
        } else {
            simulated
        };
        let plant_ctx = PlantContext {
            geometry: &self.cylinder,
            valve: &self.valve,
        };
        let plant = self.plant.build(&plant_ctx).within("plant")?;
        let per_sample = plant.integration_steps(run.sensor_period);
        let total = (sensor_steps as u128).saturating_mul(u128::from(per_sample.steps));
        if total > u128::from(MAX_INTEGRATION_STEPS) {
            // A plant step finer than a thousandth of the sensor period is the culprit
            // (the paper's takes 40 per sample), else the run's length.
            let field = if per_sample.steps >= 1000 && !per_sample.field.is_empty() {
                format!("plant.{}", per_sample.field)
            } else {
                samples_key.to_owned()
            };
            // The plant's count saturates (a step of 1e-308 s is 1e305 per sample): then
            // it and the total are lower bounds.
            let at_least = if per_sample.steps == u64::MAX {
                "at least "
            } else {
                ""
            };
            return Err(DhError::InvalidConfig {
                field,
                reason: format!(
                    "the run would take {at_least}{} integration steps ({what} of {} s: \
                     {sensor_steps} sensor samples of {} s, {at_least}{} plant steps each), \
                     more than the limit of {MAX_INTEGRATION_STEPS} per run",
                    count_text(total),
                    number::format(duration),
                    number::format(run.sensor_period),
                    count_text(u128::from(per_sample.steps))
                ),
            });
        }
        let rows = sensor_steps / run.trace_every + 1;
        if rows as u64 > MAX_TRACE_ROWS {
            return Err(DhError::InvalidConfig {
                field: "run.trace_every".to_owned(),
                reason: format!(
                    "the trace would have {rows} rows ({} sensor samples, one in every {} \
                     recorded), more than the limit of {MAX_TRACE_ROWS} per run; set \
                     run.trace_every to at least {}",
                    sensor_steps + 1,
                    run.trace_every,
                    sensor_steps as u64 / MAX_TRACE_ROWS + 1
                ),
            });
        }
        let ctx = ControlContext {
            geometry: &self.cylinder,
            valve: &self.valve,
            sample_time: run.sample_time,
        };
        let controller = self.controller.build(&ctx).within("controller")?;
        let outer_loop = match &self.outer_loop {
            Some(o) => Some(o.build(&ctx).within("outer_loop")?),
            None => None,
        };
        let filter_ctx = FilterContext {
            sample_time: run.sensor_period,
            initial_position: plant.sense().position,
        };
        let velocity_filter = self
            .velocity_filter
            .build(&filter_ctx)
            .within("velocity_filter")?;
        let reach = if outer_loop.is_some() {
            ReferenceReach::stroke(&self.cylinder)
        } else {
            ReferenceReach::force(&self.cylinder, &plant.sense())
        };
        reach.check(self.trajectory.as_ref(), run.sensor_period, sensor_steps)?;
        let mut controller = controller;
        let faults = FaultRun::build(self, &tables, plant.as_ref(), controller.as_mut(), duration)?;
        Ok(Simulation {
            plant,
            velocity_filter,
            controller,
            outer_loop,
            trajectory: self.trajectory.clone(),
            duration,
            sensor_period: run.sensor_period,
            trace_every: run.trace_every,
            sensor_steps,
            control_every,
            integration_steps: total as u64,
            metrics: MetricsAccumulator::new(tables.map(|_, t| t.elements.len())),
            valve_counts: tables.map(|_, t| t.elements.len()),
            faults,
            ran: false,
        })
    }

    /// Builds and runs the scenario.
    pub fn simulate(&self) -> Result<Trace> {
        self.build()?.run()
    }
}

/// What a reference may reach: the stroke for a motion reference, the force the cylinder
/// can exert between the supply and tank pressures for a force reference. A reference
/// outside it can never be tracked (`trajectory.start = 1e20` reported an error of 1e20 m).
struct ReferenceReach {
    lo: f64,
    hi: f64,
    what: &'static str,
}

/// The most samples of a reference [`ReferenceReach::check`] evaluates: every sensor sample
/// of a run up to this long, evenly spread ones beyond.
const MAX_REFERENCE_SAMPLES: usize = 1 << 17;

impl ReferenceReach {
    /// A position reference within `[0, stroke]`.
    fn stroke(cylinder: &CylinderGeometry) -> Self {
        Self {
            lo: 0.0,
            hi: cylinder.stroke,
            what: "position (m) outside the stroke [0, cylinder.stroke]",
        }
    }

    /// A force reference within what the pressures of `m` (supply and tank) can exert.
    fn force(cylinder: &CylinderGeometry, m: &Measurements) -> Self {
        let (aa, ab) = (cylinder.area_a(), cylinder.area_b());
        let (ps, pt) = (m.supply_pressure, m.tank_pressure);
        Self {
            lo: pt * aa - ps * ab,
            hi: ps * aa - pt * ab,
            what: "force (N) outside what the cylinder can exert between the supply and tank \
                   pressures",
        }
    }

    /// Checks the reference at the sensor samples of a run of `steps` samples of `dt`
    /// (every one, or [`MAX_REFERENCE_SAMPLES`] evenly spread, and the last).
    fn check(&self, trajectory: &dyn Trajectory, dt: f64, steps: usize) -> Result<()> {
        let stride = steps.div_ceil(MAX_REFERENCE_SAMPLES).max(1);
        let samples = (0..=steps).step_by(stride).chain(std::iter::once(steps));
        for i in samples {
            let t = i as f64 * dt;
            let value = trajectory.sample(t).value;
            if !(self.lo..=self.hi).contains(&value) {
                return Err(DhError::InvalidParameter {
                    field: "trajectory".to_owned(),
                    value,
                    reason: format!(
                        "the reference reaches this {} = [{}, {}] at t = {} s",
                        self.what,
                        Number(self.lo),
                        Number(self.hi),
                        Number(t)
                    ),
                });
            }
        }
        Ok(())
    }
}

/// Watches a run from outside, at each control sample: what the force controller saw and
/// what it chose. For timing the controller ([`dh compare`]), recording control samples
/// (the bench kit) or logging. Both methods default to doing nothing; they are called
/// outside the plug-ins, so what they do is not part of a plug-in's step.
///
/// [`dh compare`]: https://docs.rs/dh-cli
pub trait RunObserver {
    /// Just before the force controller's step, with its inputs.
    fn before_step(&mut self, measurements: &Measurements, force_reference: f64) {
        let _ = (measurements, force_reference);
    }

    /// Just after the force controller's step, with its inputs and the command it chose.
    fn after_step(
        &mut self,
        measurements: &Measurements,
        force_reference: f64,
        command: &ValveCommand,
    ) {
        let _ = (measurements, force_reference, command);
    }
}

/// The observer that watches nothing.
pub(crate) struct Unobserved;

impl RunObserver for Unobserved {}

/// What each plug-in of a run reported (its [`Diagnostics`](crate::Diagnostics)), by slot.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct RunDiagnostics {
    /// The plant's.
    pub plant: Vec<(String, f64)>,
    /// The velocity filter's.
    pub velocity_filter: Vec<(String, f64)>,
    /// The force controller's.
    pub controller: Vec<(String, f64)>,
    /// The outer loop's (empty without one).
    pub outer_loop: Vec<(String, f64)>,
}

impl Simulation {
    /// Simulated duration (s): the duration asked for (`run.duration`, else the
    /// trajectory's), rounded to whole sensor periods (`0.0015` s with 1 ms sensors
    /// simulates, and reports, 0.002 s).
    pub fn duration(&self) -> f64 {
        self.duration
    }

    /// The plant, in its present state.
    pub fn plant(&self) -> &dyn Plant {
        self.plant.as_ref()
    }

    /// The force controller, in its present state (after [`Scenario::build`]: built and
    /// told what the run tells it first, `ForceController::set_valve_conditions` and
    /// `set_wear_levelling`; clone it with `dyn_clone::clone_box`).
    pub fn controller(&self) -> &(dyn ForceController + 'static) {
        self.controller.as_ref()
    }

    /// The outer loop, in its present state, if the scenario has one.
    pub fn outer_loop(&self) -> Option<&dyn OuterLoop> {
        self.outer_loop.as_deref()
    }

    /// The velocity filter, in its present state.
    pub fn velocity_filter(&self) -> &dyn VelocityFilter {
        self.velocity_filter.as_ref()
    }

    /// The metrics of the run so far, computed at every sensor sample (not from the thinned
    /// trace): the same as [`Metrics::of_valves`] the trace when `run.trace_every` is 1,
    /// with the plant's energy account ([`Plant::energy`], integrated at the plant's rate).
    pub fn metrics(&self) -> Metrics {
        let mut m = self.metrics.finish(self.outer_loop.is_some());
        m.energy = self.plant.energy().map(|e| EnergyMetrics::of(&e));
        m
    }

    /// The scenario's faults and what became of them in the last run: when each first
    /// changed the flow, what the identifier found and when (see [`FaultReport`]).
    pub fn fault_report(&self) -> FaultReport {
        self.faults.report()
    }

    /// What every plug-in reports about its work so far.
    pub fn diagnostics(&self) -> RunDiagnostics {
        RunDiagnostics {
            plant: self.plant.diagnostics(),
            velocity_filter: self.velocity_filter.diagnostics(),
            controller: self.controller.diagnostics(),
            outer_loop: self
                .outer_loop
                .as_ref()
                .map(|o| o.diagnostics())
                .unwrap_or_default(),
        }
    }

    /// Runs the simulation to the end and returns the trace. The plug-ins are left in their
    /// final state, readable through the accessors ([`controller`](Self::controller),
    /// [`diagnostics`](Self::diagnostics), ...); build the scenario again (or clone the
    /// simulation first) to run it again from the start: a second run of the same
    /// simulation is refused ([`DhError::Stopped`]).
    pub fn run(&mut self) -> Result<Trace> {
        self.run_observed(&mut Unobserved)
    }

    /// [`run`](Self::run), calling `observer` around every force-controller step.
    pub fn run_observed(&mut self, observer: &mut dyn RunObserver) -> Result<Trace> {
        let mut trace = Trace::default();
        self.run_into(observer, &mut trace)?;
        Ok(trace)
    }

    /// The rows the trace of a run will have: every `run.trace_every`-th sensor sample,
    /// t = 0 included.
    pub fn trace_rows(&self) -> usize {
        self.sensor_steps / self.trace_every + 1
    }

    /// The plant integration steps a run takes, as estimated when it was built (sensor
    /// samples times the plant's [`Plant::integration_steps`] per sample; valve break
    /// points add a few): at most [`MAX_INTEGRATION_STEPS`].
    pub fn integration_steps(&self) -> u64 {
        self.integration_steps
    }

    /// The sensor samples of a run, t = 0 included.
    pub fn sensor_samples(&self) -> usize {
        self.sensor_steps + 1
    }

    /// [`run_observed`](Self::run_observed), handing each recorded row to `sink` as it is
    /// made instead of keeping the trace: a long run's memory does not grow with its
    /// length. The run and its metrics are the same whatever the sink.
    pub fn run_into(
        &mut self,
        observer: &mut dyn RunObserver,
        sink: &mut dyn TraceSink,
    ) -> Result<()> {
        if self.ran {
            // The plant, the filter, the loops and the fault record are in their final
            // state: a second run would go on from there with the clock at 0, and its
            // faults would not happen again.
            return Err(DhError::Stopped {
                time: 0.0,
                reason: "this simulation has run already; build the scenario again (or run \
                         a clone made before the first run) to run it from the start"
                    .to_owned(),
            });
        }
        self.ran = true;
        let trace_every = self.trace_every;
        let dt = self.sensor_period;
        let motion = self.outer_loop.is_some();
        sink.begin(motion, self.trace_rows())?;
        self.metrics = MetricsAccumulator::new(self.valve_counts);
        self.faults.restart();
        let mut command = ValveCommand::default();
        let mut force_reference = 0.0;
        let mut prediction = Prediction::default();
        for i in 0..=self.sensor_steps {
            let t = i as f64 * dt;
            if self.faults.due(t) {
                self.faults.apply_due(
                    t,
                    self.plant.as_mut(),
                    self.controller.as_mut(),
                    &command,
                )?;
            }
            let mut meas: Measurements = self.plant.sense();
            meas.time = t;
            meas.velocity = self.velocity_filter.update(meas.position);
            check_measurements(&meas)?;
            let reference = self.trajectory.sample(t);
            check_reference(&reference, t)?;
            if i % self.control_every == 0 {
                let (value, state) = match self.outer_loop.as_mut() {
                    Some(o) => (
                        o.force_reference(&meas, &reference),
                        "force reference from the outer loop (outer_loop: do its gains times \
                         the tracking error overflow?)",
                    ),
                    None => (reference.value, "force reference from the trajectory"),
                };
                force_reference = value;
                if !force_reference.is_finite() {
                    return Err(DhError::NonFiniteState { time: t, state });
                }
                observer.before_step(&meas, force_reference);
                self.controller.step(&meas, force_reference, &mut command);
                observer.after_step(&meas, force_reference, &command);
                check_command(&command, &self.valve_counts, t)?;
                self.plant.command(&command);
                prediction = self.controller.prediction();
                check_prediction(&prediction, t)?;
                if self.faults.active() {
                    self.faults.after_command(t, &command);
                }
            }
            if self.faults.identifying() {
                self.faults
                    .observe(&meas, &command, self.controller.as_mut());
            }
            {
                let mut state = self.plant.state();
                state.time = t;
                check_state(&state)?;
                let row = TraceRow {
                    time: t,
                    reference: reference.value,
                    reference_rate: reference.rate,
                    state,
                    measured_position: meas.position,
                    estimated_velocity: meas.velocity,
                    measured_pressure_a: meas.pressure_a,
                    measured_pressure_b: meas.pressure_b,
                    supply_pressure: meas.supply_pressure,
                    tank_pressure: meas.tank_pressure,
                    force_reference,
                    prediction,
                    command,
                };
                self.metrics.push(&row);
                if i % trace_every == 0 {
                    sink.record(&row)?;
                }
            }
            if i < self.sensor_steps {
                match self.faults.onset_within(t, t + dt) {
                    None => self.plant.advance(dt)?,
                    Some(_) => self.faults.advance_across_onsets(
                        t,
                        dt,
                        self.plant.as_mut(),
                        self.controller.as_mut(),
                        &command,
                    )?,
                }
            }
        }
        Ok(())
    }
}

/// Stops a run whose measurements are not finite (a plant or filter plug-in that produced
/// NaN or infinity), naming the quantity and the time.
fn check_measurements(m: &Measurements) -> Result<()> {
    all_finite(
        m.time,
        [
            (m.position, "measured position"),
            (
                m.velocity,
                "estimated velocity (the velocity_filter's output)",
            ),
            (m.pressure_a, "measured pressure A"),
            (m.pressure_b, "measured pressure B"),
            (m.supply_pressure, "measured supply pressure"),
            (m.tank_pressure, "measured tank pressure"),
        ],
    )
}

/// Stops a run whose reference is not finite (a trajectory plug-in that produced NaN or
/// infinity for a moment: the value and rate are recorded in the trace).
fn check_reference(r: &Reference, time: f64) -> Result<()> {
    all_finite(
        time,
        [
            (r.value, "reference (the trajectory's value)"),
            (r.rate, "reference rate (the trajectory's rate)"),
        ],
    )
}

/// Stops a run whose plant reports a non-finite true state while its sensors read finite
/// values (a plant plug-in whose `advance` did not stop at a non-finite state, as
/// [`Plant::advance`] must): the state is recorded in the trace.
fn check_state(s: &PlantState) -> Result<()> {
    all_finite(
        s.time,
        [
            (s.position, "plant position"),
            (s.velocity, "plant velocity"),
            (s.pressure_a, "plant pressure A"),
            (s.pressure_b, "plant pressure B"),
            (s.force, "plant force"),
            (s.opening.pa, "opening PA"),
            (s.opening.at, "opening AT"),
            (s.opening.pb, "opening PB"),
            (s.opening.bt, "opening BT"),
        ],
    )
}

/// Stops a run whose force controller commanded a valve its DFCU does not have (a bit at or
/// above the DFCU's valve count): the plant would ignore it, but the trace and the switch
/// counts would record it.
fn check_command(command: &ValveCommand, counts: &PerPath<usize>, time: f64) -> Result<()> {
    for p in Path::ALL {
        let (code, count) = (*command.get(p), *counts.get(p));
        if count < 64 && code >> count != 0 {
            return Err(DhError::Stopped {
                time,
                reason: format!(
                    "the force controller commanded code {code} on valve.{}, which opens valve \
                     {} of a DFCU of {count} valves (0 to {})",
                    p.name(),
                    63 - code.leading_zeros(),
                    count - 1
                ),
            });
        }
    }
    Ok(())
}

/// Stops a run whose force controller chose on a non-finite prediction (e.g. a bulk
/// modulus estimate so large that every predicted pressure overflows).
fn check_prediction(p: &Prediction, time: f64) -> Result<()> {
    all_finite(
        time,
        [
            (p.pressure_a, "predicted pressure A"),
            (p.pressure_b, "predicted pressure B"),
            (p.pressure_a_ref, "pressure reference A"),
            (p.pressure_b_ref, "pressure reference B"),
            (p.force, "predicted force"),
        ],
    )
}

/// The error naming the first of `values` (a value and its name) that is not finite, at
/// `time`.
fn all_finite<const N: usize>(time: f64, values: [(f64, &'static str); N]) -> Result<()> {
    match values.into_iter().find(|(value, _)| !value.is_finite()) {
        Some((_, state)) => Err(DhError::NonFiniteState { time, state }),
        None => Ok(()),
    }
}

/// Counts individual valve switchings (a valve opening or closing) per path over the rows
/// of a trace ([`Metrics::valve_switches`] of [`Metrics::of`]).
pub fn valve_switches(trace: &Trace) -> PerPath<u64> {
    Metrics::of(trace).valve_switches
}

/// A step count in digits, or above 2^53 (where a float no longer holds every whole
/// number, and a saturated count's digits would be made up) in 4 significant digits.
fn count_text(n: u128) -> String {
    if n < 1 << 53 {
        n.to_string()
    } else {
        format!("{:.3e}", n as f64)
    }
}
