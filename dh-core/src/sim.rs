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
use crate::error::{check_positive, DhError, Result, Within};
use crate::faults::{FaultHandling, FaultReport, FaultRun, ValveFault};
use crate::geometry::{Chamber, CylinderGeometry};
use crate::metrics::{Metrics, MetricsAccumulator};
use crate::plant::{Plant, PlantConfig, PlantContext};
use crate::trajectory::Trajectory;
use crate::valve::{build_tables, FourWayValve, PerPath, ValveCommand};

pub use crate::trace::{Trace, TraceRow};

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
    /// The metrics of the last run, at the full sensor rate.
    metrics: MetricsAccumulator,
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
        if control_every == 0 || (ratio - control_every as f64).abs() > 1e-9 * ratio {
            return Err(DhError::InvalidParameter {
                field: "run.sensor_period".to_owned(),
                value: run.sensor_period,
                reason: format!(
                    "must divide run.sample_time = {} s into a whole number of samples",
                    run.sample_time
                ),
            });
        }
        self.trajectory.validate().within("trajectory")?;
        let duration = run.duration.unwrap_or_else(|| self.trajectory.duration());
        check_positive("duration", duration).within("run")?;
        let steps = (duration / run.sensor_period).round();
        if steps > 1e9 {
            return Err(DhError::TooLarge {
                field: "run.duration".to_owned(),
                count: steps as u128,
                limit: 1_000_000_000,
            });
        }
        let sensor_steps = steps as usize;
        let plant_ctx = PlantContext {
            geometry: &self.cylinder,
            valve: &self.valve,
        };
        let plant = self.plant.build(&plant_ctx).within("plant")?;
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
        let mut controller = controller;
        let faults = FaultRun::build(self, &tables, plant.as_ref(), controller.as_mut())?;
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
            metrics: MetricsAccumulator::default(),
            faults,
        })
    }

    /// Builds and runs the scenario.
    pub fn simulate(&self) -> Result<Trace> {
        self.build()?.run()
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
struct Unobserved;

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
    /// Simulated duration (s).
    pub fn duration(&self) -> f64 {
        self.duration
    }

    /// The plant, in its present state.
    pub fn plant(&self) -> &dyn Plant {
        self.plant.as_ref()
    }

    /// The force controller, in its present state.
    pub fn controller(&self) -> &dyn ForceController {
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
    /// trace): the same as [`Metrics::of`] the trace when `run.trace_every` is 1.
    pub fn metrics(&self) -> Metrics {
        self.metrics.finish(self.outer_loop.is_some())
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
    /// simulation first) to run it again from the start.
    pub fn run(&mut self) -> Result<Trace> {
        self.run_observed(&mut Unobserved)
    }

    /// [`run`](Self::run), calling `observer` around every force-controller step.
    pub fn run_observed(&mut self, observer: &mut dyn RunObserver) -> Result<Trace> {
        let trace_every = self.trace_every;
        let dt = self.sensor_period;
        let motion = self.outer_loop.is_some();
        let mut trace = Trace {
            motion_reference: motion,
            rows: Vec::with_capacity(self.sensor_steps / trace_every + 1),
        };
        self.metrics = MetricsAccumulator::default();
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
            if i % self.control_every == 0 {
                force_reference = match self.outer_loop.as_mut() {
                    Some(o) => o.force_reference(&meas, &reference),
                    None => reference.value,
                };
                if !force_reference.is_finite() {
                    return Err(DhError::NonFiniteState {
                        time: t,
                        state: "force reference",
                    });
                }
                observer.before_step(&meas, force_reference);
                self.controller.step(&meas, force_reference, &mut command);
                observer.after_step(&meas, force_reference, &command);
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
                    trace.rows.push(row);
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
        Ok(trace)
    }
}

/// Stops a run whose measurements are not finite (a plant or filter plug-in that produced
/// NaN or infinity), naming the quantity and the time.
fn check_measurements(m: &Measurements) -> Result<()> {
    for (value, state) in [
        (m.position, "measured position"),
        (m.velocity, "estimated velocity"),
        (m.pressure_a, "measured pressure A"),
        (m.pressure_b, "measured pressure B"),
        (m.supply_pressure, "measured supply pressure"),
        (m.tank_pressure, "measured tank pressure"),
    ] {
        if !value.is_finite() {
            return Err(DhError::NonFiniteState {
                time: m.time,
                state,
            });
        }
    }
    Ok(())
}

/// Stops a run whose force controller chose on a non-finite prediction (e.g. a bulk
/// modulus estimate so large that every predicted pressure overflows).
fn check_prediction(p: &Prediction, time: f64) -> Result<()> {
    for (value, state) in [
        (p.pressure_a, "predicted pressure A"),
        (p.pressure_b, "predicted pressure B"),
        (p.pressure_a_ref, "pressure reference A"),
        (p.pressure_b_ref, "pressure reference B"),
        (p.force, "predicted force"),
    ] {
        if !value.is_finite() {
            return Err(DhError::NonFiniteState { time, state });
        }
    }
    Ok(())
}

/// Counts individual valve switchings (a valve opening or closing) per path over the rows
/// of a trace ([`Metrics::valve_switches`] of [`Metrics::of`]).
pub fn valve_switches(trace: &Trace) -> PerPath<u64> {
    Metrics::of(trace).valve_switches
}
