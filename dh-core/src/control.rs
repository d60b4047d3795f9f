//! Controller-side plug-in traits and the plain data they exchange.
//!
//! Each plug-in has two sides. Its *description* ([`EstimatorConfig`],
//! [`ForceControllerConfig`], [`OuterLoopConfig`], [`VelocityFilterConfig`]) is what a
//! scenario file holds: serde + typetag, cloneable, with the field names users see. Its one
//! required method `build` validates it and returns the *runtime* ([`Estimator`],
//! [`ForceController`], [`OuterLoop`], [`VelocityFilter`]): the tables, buffers and state
//! that run per sample. A runtime that exists is ready; there is no "not prepared" state.
//! An outer loop's description may also declare its linear model
//! ([`OuterLoopConfig::linear_model`], a [`LinearOuterLoop`]) for the robust analysis.
//!
//! The control step runs once per sample (Ts = 4 ms in the paper). Its methods write into
//! caller-owned values and never allocate; every table and buffer is built in `build`.
//! Errors of `build` name the description's own fields (`n_cand`); the caller adds the
//! place ([`DhError::within`], e.g. `controller.n_cand`).

use std::fmt::Debug;

use serde::{Deserialize, Serialize};

use crate::error::{check_positive, DhError, Result, Within};
use crate::faults::ValveConditions;
use crate::flow::FlowClass;
use crate::geometry::{Chamber, ChamberModel, CylinderGeometry};
use crate::pid::ModifiedPid;
use crate::trajectory::Reference;
use crate::valve::{DfcuTable, FourWayValve, ValveCommand};

/// The largest number of candidate openings one chamber side may tabulate (2^22).
///
/// Bounded by the memory and build time of the per-side tables and by the per-step work,
/// which grow with the candidates: with a side of 2^22 (an 11-bit PA and an 11-bit AT
/// DFCU) a run took 272 MB, 0.6 s of CPU to build and about 0.1 s of CPU a control step
/// (25 times Ts = 4 ms) with the exhaustive search, 174 MB, 0.3 s and about 6 ms a step
/// with the N_cand search. Raising it would only admit slower and larger layouts:
/// docs/PERFORMANCE.md, "Layout limits".
pub const MAX_SIDE_CANDIDATES: usize = 1 << 22;

/// What the controller sees at one sample. SI units.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct Measurements {
    /// Sample time (s).
    pub time: f64,
    /// Measured (quantised) piston position (m).
    pub position: f64,
    /// Estimated piston velocity from the velocity filter (m/s).
    pub velocity: f64,
    /// Chamber A pressure (Pa).
    pub pressure_a: f64,
    /// Chamber B pressure (Pa).
    pub pressure_b: f64,
    /// Supply pressure (Pa).
    pub supply_pressure: f64,
    /// Tank pressure (Pa).
    pub tank_pressure: f64,
}

/// What a controller is built against: the shared geometry and valve description.
#[derive(Debug, Clone, Copy)]
pub struct ControlContext<'a> {
    /// The cylinder (the controller's model uses the same geometry as the plant).
    pub geometry: &'a CylinderGeometry,
    /// The four-way valve description.
    pub valve: &'a FourWayValve,
    /// Controller sampling period (s). Paper: 4e-3.
    pub sample_time: f64,
}

/// The candidate openings of one chamber side: every pair (inlet opening, outlet opening)
/// of the side's two DFCUs, as flat tables.
///
/// Candidate `j` pairs inlet opening `j / n_outlet` with outlet opening `j % n_outlet`.
#[derive(Debug, Clone)]
pub struct SideCandidates {
    /// Which chamber.
    pub chamber: Chamber,
    /// Inlet (P to chamber) DFCU table.
    pub inlet: DfcuTable,
    /// Outlet (chamber to T) DFCU table.
    pub outlet: DfcuTable,
    /// Inlet coefficients per candidate and inlet class, `[candidate][class]`.
    pub inlet_coefficients: Vec<f64>,
    /// Outlet coefficients per candidate and outlet class, `[candidate][class]`.
    pub outlet_coefficients: Vec<f64>,
    /// Size `b^T (u_in + u_out)` per candidate.
    pub sizes: Vec<f64>,
    /// Counts the [`refresh`](Self::refresh)es, so that what was derived from the tables
    /// (e.g. a search's groups of candidates) can tell that they changed since.
    revision: u64,
}

/// Equal tables (the [`revision`](SideCandidates::revision) is not compared).
impl PartialEq for SideCandidates {
    fn eq(&self, other: &Self) -> bool {
        self.chamber == other.chamber
            && self.inlet == other.inlet
            && self.outlet == other.outlet
            && self.inlet_coefficients == other.inlet_coefficients
            && self.outlet_coefficients == other.outlet_coefficients
            && self.sizes == other.sizes
    }
}

impl SideCandidates {
    /// Builds the side's candidate tables from its two DFCU tables.
    pub fn build(chamber: Chamber, inlet: DfcuTable, outlet: DfcuTable) -> Result<Self> {
        Self::check_size(chamber, &inlet, &outlet)?;
        let n = inlet.len() * outlet.len();
        let (ni, no) = (inlet.classes.len(), outlet.classes.len());
        let mut inlet_coefficients = Vec::with_capacity(n * ni);
        let mut outlet_coefficients = Vec::with_capacity(n * no);
        let mut sizes = Vec::with_capacity(n);
        for i in 0..inlet.len() {
            for o in 0..outlet.len() {
                inlet_coefficients.extend_from_slice(&inlet.coefficients[i * ni..(i + 1) * ni]);
                outlet_coefficients.extend_from_slice(&outlet.coefficients[o * no..(o + 1) * no]);
                sizes.push(inlet.sizes[i] + outlet.sizes[o]);
            }
        }
        Ok(Self {
            chamber,
            inlet,
            outlet,
            inlet_coefficients,
            outlet_coefficients,
            sizes,
            revision: 0,
        })
    }

    /// How many times [`refresh`](Self::refresh) has rewritten the tables: anything derived
    /// from them and stamped with this number is stale once it differs.
    pub fn revision(&self) -> u64 {
        self.revision
    }

    /// Recomputes the per-candidate tables (coefficients and sizes) from the inlet and
    /// outlet tables, in place, after those were rewritten (e.g. by
    /// [`DfcuRealisation::set_conditions`](crate::faults::DfcuRealisation::set_conditions)):
    /// the values [`build`](Self::build) would compute from them. Does not allocate.
    pub fn refresh(&mut self) {
        let (ni, no) = (self.inlet.classes.len(), self.outlet.classes.len());
        let n_out = self.outlet.len();
        for i in 0..self.inlet.len() {
            for o in 0..n_out {
                let j = i * n_out + o;
                self.inlet_coefficients[j * ni..(j + 1) * ni]
                    .copy_from_slice(&self.inlet.coefficients[i * ni..(i + 1) * ni]);
                self.outlet_coefficients[j * no..(j + 1) * no]
                    .copy_from_slice(&self.outlet.coefficients[o * no..(o + 1) * no]);
                self.sizes[j] = self.inlet.sizes[i] + self.outlet.sizes[o];
            }
        }
        self.revision = self.revision.wrapping_add(1);
    }

    /// Checks that the side of `chamber` with these inlet and outlet tables has at most
    /// [`MAX_SIDE_CANDIDATES`] candidates.
    pub fn check_size(chamber: Chamber, inlet: &DfcuTable, outlet: &DfcuTable) -> Result<()> {
        let n = inlet.len().saturating_mul(outlet.len());
        if n > MAX_SIDE_CANDIDATES {
            let (inlet_path, outlet_path) = match chamber {
                Chamber::A => ("pa", "at"),
                Chamber::B => ("pb", "bt"),
            };
            // The field is the key that holds both DFCUs; the reason names each.
            return Err(DhError::InvalidConfig {
                field: "valve".to_owned(),
                reason: format!(
                    "chamber {chamber:?} would have {n} candidates (the {} openings of \
                     `valve.{inlet_path}` x the {} of `valve.{outlet_path}`), more than the \
                     limit of {MAX_SIDE_CANDIDATES}",
                    inlet.len(),
                    outlet.len()
                ),
            });
        }
        Ok(())
    }

    /// Number of candidates.
    pub fn len(&self) -> usize {
        self.sizes.len()
    }

    /// Whether there are no candidates (never true for a built table).
    pub fn is_empty(&self) -> bool {
        self.sizes.is_empty()
    }

    /// The inlet and outlet opening codes of candidate `j`: its nominal openings, the
    /// table's. Once valve conditions or wear levelling are asked for, a search may
    /// command other valves for it (a replacement for a faulty valve, the circulating
    /// valves; [`DfcuRealisation`](crate::faults::DfcuRealisation)); the built-in
    /// searches' blocks say which (`dh_controllers::force::SearchCore::realised_codes`).
    pub fn codes(&self, j: usize) -> (u64, u64) {
        let no = self.outlet.len();
        (self.inlet.codes[j / no], self.outlet.codes[j % no])
    }

    /// Net inflow (m^3/s) of candidate `j` into a chamber at `pressure`: inlet flow from
    /// supply minus outlet flow to tank.
    #[inline]
    pub fn net_flow(&self, j: usize, pressure: f64, supply: f64, tank: f64) -> f64 {
        let q_in = class_flow(
            &self.inlet.classes,
            &self.inlet_coefficients,
            j,
            supply,
            pressure,
        );
        let q_out = class_flow(
            &self.outlet.classes,
            &self.outlet_coefficients,
            j,
            pressure,
            tank,
        );
        q_in - q_out
    }
}

#[inline]
fn class_flow(classes: &[FlowClass], coefficients: &[f64], j: usize, p_x: f64, p_y: f64) -> f64 {
    let nc = classes.len();
    if nc == 1 {
        return coefficients[j] * classes[0].unit_flow(p_x, p_y);
    }
    coefficients[j * nc..(j + 1) * nc]
        .iter()
        .zip(classes)
        .map(|(k, c)| k * c.unit_flow(p_x, p_y))
        .sum()
}

/// The state of one chamber at the start of a control sample, for a one-step prediction.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ChamberStep {
    /// The chamber's volume model.
    pub model: ChamberModel,
    /// Measured chamber pressure (Pa).
    pub pressure: f64,
    /// Measured supply pressure (Pa).
    pub supply_pressure: f64,
    /// Measured tank pressure (Pa).
    pub tank_pressure: f64,
    /// Measured position (m).
    pub position: f64,
    /// Estimated velocity (m/s), assumed constant over the sample.
    pub velocity: f64,
    /// Prediction horizon, normally the sampling period (s).
    pub sample_time: f64,
    /// The controller's bulk modulus estimate `B_hat` (Pa).
    pub bulk_modulus: f64,
}

impl ChamberStep {
    /// The one-step inputs of `chamber` (whose volume model is `model`) at the
    /// measurements `m`, over `sample_time` with the controller's `bulk_modulus` (Pa).
    #[inline]
    pub fn from_measurements(
        model: ChamberModel,
        chamber: Chamber,
        m: &Measurements,
        sample_time: f64,
        bulk_modulus: f64,
    ) -> Self {
        Self {
            model,
            pressure: match chamber {
                Chamber::A => m.pressure_a,
                Chamber::B => m.pressure_b,
            },
            supply_pressure: m.supply_pressure,
            tank_pressure: m.tank_pressure,
            position: m.position,
            velocity: m.velocity,
            sample_time,
            bulk_modulus,
        }
    }

    /// Pressure rate (Pa/s) of candidate `j` at pressure `p` and position `x` (eq 1a/1b with
    /// the controller's bulk modulus).
    #[inline]
    pub fn rate(&self, candidates: &SideCandidates, j: usize, p: f64, x: f64) -> f64 {
        let q = candidates.net_flow(j, p, self.supply_pressure, self.tank_pressure);
        self.model
            .pressure_rate(self.bulk_modulus, q, x, self.velocity)
    }

    /// Pressure rate (Pa/s) of every candidate at the same pressure `p` and position `x`,
    /// written into `out` (`out.len() == candidates.len()`). Bitwise equal to calling
    /// [`rate`](Self::rate) for each candidate, but when each DFCU has a single flow class
    /// the flow law is evaluated once for the whole batch instead of once per candidate
    /// (the first stage of every one-step estimator). Does not allocate.
    ///
    /// With one class `inlet`, `outlet` a DFCU, candidate `j`'s rate is, operation for
    /// operation (a fast path that must equal it bit for bit can rely on this):
    ///
    /// ```text
    /// u_in  = inlet.unit_flow(supply_pressure, p)
    /// u_out = outlet.unit_flow(p, tank_pressure)
    /// q     = inlet_coefficients[j] * u_in - outlet_coefficients[j] * u_out
    /// rate  = model.pressure_rate(bulk_modulus, q, x, velocity)
    /// ```
    pub fn rates(&self, candidates: &SideCandidates, p: f64, x: f64, out: &mut [f64]) {
        debug_assert_eq!(out.len(), candidates.len());
        if let ([inlet], [outlet]) = (
            candidates.inlet.classes.as_slice(),
            candidates.outlet.classes.as_slice(),
        ) {
            let u_in = inlet.unit_flow(self.supply_pressure, p);
            let u_out = outlet.unit_flow(p, self.tank_pressure);
            for ((r, k_in), k_out) in out
                .iter_mut()
                .zip(&candidates.inlet_coefficients)
                .zip(&candidates.outlet_coefficients)
            {
                let q = k_in * u_in - k_out * u_out;
                *r = self
                    .model
                    .pressure_rate(self.bulk_modulus, q, x, self.velocity);
            }
        } else {
            for (j, r) in out.iter_mut().enumerate() {
                *r = self.rate(candidates, j, p, x);
            }
        }
    }
}

/// The description of a one-step pressure estimator, as a scenario file holds it
/// (`[controller.estimator] type = "heun"`).
#[typetag::serde(tag = "type")]
pub trait EstimatorConfig: dyn_clone::DynClone + Send + Sync + Debug {
    /// Validates the description and builds the estimator for the controller of `ctx`.
    fn build(&self, ctx: &ControlContext<'_>) -> Result<Box<dyn Estimator>>;
}

dyn_clone::clone_trait_object!(EstimatorConfig);

/// One-step-ahead prediction of a chamber pressure for a batch of candidate openings (the
/// runtime built by an [`EstimatorConfig`]).
pub trait Estimator: dyn_clone::DynClone + Send + Sync + Debug {
    /// Writes the predicted pressure p(k+1) of every candidate into `out`
    /// (`out.len() == candidates.len()`). Must not allocate.
    fn predict(&self, step: &ChamberStep, candidates: &SideCandidates, out: &mut [f64]);

    /// The order of accuracy in the step (1 for Euler, 2 for Heun, 4 for RK4).
    fn order(&self) -> u32;

    /// Cheap guaranteed bounds on the predictions, for searches that need only a few of
    /// them exactly: writes `lower[j] <= p(k+1) <= upper[j]` for every candidate `j`, where
    /// `p(k+1)` is what [`predict`](Self::predict) writes into `out[j]`, and returns `true`.
    /// An estimator that does so also implements [`predict_subset`](Self::predict_subset),
    /// for the few candidates the bounds cannot settle. Returns `false` (the default) when
    /// it has no bounds cheaper than the predictions themselves, or when the inputs are not
    /// finite. `lower.len() == upper.len() == candidates.len()`. Must not allocate.
    fn predict_bounds(
        &self,
        step: &ChamberStep,
        candidates: &SideCandidates,
        lower: &mut [f64],
        upper: &mut [f64],
    ) -> bool {
        let _ = (step, candidates, lower, upper);
        false
    }

    /// [`predict_bounds`](Self::predict_bounds) of the candidates `indices` only (ascending,
    /// each below `candidates.len()`): writes `lower[j] <= p(k+1) <= upper[j]` for every `j`
    /// of `indices`, leaving the other entries alone, and returns `true`; `false` (the
    /// default) as `predict_bounds` would, leaving the outputs unspecified. Returning
    /// `true` also promises that [`predict`](Self::predict) writes a finite value for
    /// every candidate of the side, in `indices` or not. For searches that can rule out
    /// most candidates without any bound (by their sizes). Must not allocate.
    fn predict_bounds_subset(
        &self,
        step: &ChamberStep,
        candidates: &SideCandidates,
        indices: &[usize],
        lower: &mut [f64],
        upper: &mut [f64],
    ) -> bool {
        let _ = (step, candidates, indices, lower, upper);
        false
    }

    /// Bounds on whole groups of candidates, for searches that rule most of them out
    /// without bounding them one by one. Only for sides whose two DFCUs each have one flow
    /// class (a candidate's inlet and outlet coefficients are then scalars): for each
    /// `boxes[g] = [inlet_lo, inlet_hi, outlet_lo, outlet_hi]` (non-negative, `lo <= hi`),
    /// writes `lower[g] <= p(k+1) <= upper[g]` for every candidate `j` of the side whose
    /// `inlet_coefficients[j]` lies in `[inlet_lo, inlet_hi]` and
    /// `outlet_coefficients[j]` in `[outlet_lo, outlet_hi]`, where `p(k+1)` is what
    /// [`predict`](Self::predict) writes into `out[j]`, and returns `true`. Returns
    /// `false` (the default), leaving the outputs unspecified, when it has no such bounds,
    /// the side has several flow classes, or the inputs are not finite.
    /// `lower.len() >= boxes.len()` and `upper.len() >= boxes.len()`. Must not allocate.
    fn predict_bounds_boxes(
        &self,
        step: &ChamberStep,
        candidates: &SideCandidates,
        boxes: &[[f64; 4]],
        lower: &mut [f64],
        upper: &mut [f64],
    ) -> bool {
        let _ = (step, candidates, boxes, lower, upper);
        false
    }

    /// The predictions of the candidates `indices` only (ascending, each below
    /// `candidates.len()`), each written into `out[j]` bitwise equal to what
    /// [`predict`](Self::predict) writes there; the other entries of `out` are left alone.
    /// Returns `false` (the default), leaving `out` unspecified, if the estimator cannot
    /// predict a subset on its own. `out.len() == candidates.len()`. Must not allocate.
    fn predict_subset(
        &self,
        step: &ChamberStep,
        candidates: &SideCandidates,
        indices: &[usize],
        out: &mut [f64],
    ) -> bool {
        let _ = (step, candidates, indices, out);
        false
    }
}

dyn_clone::clone_trait_object!(Estimator);

/// The predicted state after the applied command, for traces.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct Prediction {
    /// Predicted pressure of A at the next sample (Pa).
    pub pressure_a: f64,
    /// Predicted pressure of B at the next sample (Pa).
    pub pressure_b: f64,
    /// Pressure reference of A (Pa).
    pub pressure_a_ref: f64,
    /// Pressure reference of B (Pa).
    pub pressure_b_ref: f64,
    /// Predicted force at the next sample (N).
    pub force: f64,
}

/// The description of a force controller, as a scenario file holds it
/// (`[controller] type = "n_cand_search"`).
#[typetag::serde(tag = "type")]
pub trait ForceControllerConfig: dyn_clone::DynClone + Send + Sync + Debug {
    /// Validates the description and builds every table and buffer of the controller.
    fn build(&self, ctx: &ControlContext<'_>) -> Result<Box<dyn ForceController>>;
}

dyn_clone::clone_trait_object!(ForceControllerConfig);

/// Chooses the four opening codes that best realise a force reference (the runtime built
/// by a [`ForceControllerConfig`]).
pub trait ForceController: dyn_clone::DynClone + Send + Sync + Debug {
    /// Chooses the command for one sample and writes it into `command`. Must not allocate.
    fn step(
        &mut self,
        measurements: &Measurements,
        force_reference: f64,
        command: &mut ValveCommand,
    );

    /// The prediction behind the last command.
    fn prediction(&self) -> Prediction {
        Prediction::default()
    }

    /// Named numbers about the controller's work so far (e.g. `steps`,
    /// `exact_predictions`), reported after a run under `diagnostics.controller`. Called
    /// outside the per-sample loop; the default reports nothing.
    fn diagnostics(&self) -> Diagnostics {
        Diagnostics::new()
    }

    /// Takes the condition of every valve into account from now on (the known or
    /// identified faults, [`crate::faults`]): re-selects among the openings still possible
    /// and realises them by the valves that work. Returns whether the controller can (the
    /// default cannot, and ignores the call). With every valve healthy the controller must
    /// choose as if never called (the conformance kit's
    /// `force_controller::healthy_conditions_neutral`), and it must never command a valve
    /// whose condition is not [`usable`](crate::faults::ValveCondition::usable)
    /// (`force_controller::faults_respected`).
    ///
    /// The simulator calls it only under `fault_handling.mode` `known` or `identify`
    /// (never under `none`, whatever the faults or the wear levelling):
    ///
    /// * once when the run is built, with every valve healthy, before any step (and before
    ///   [`set_wear_levelling`](Self::set_wear_levelling)); a controller may allocate its
    ///   machinery then, and a `false` refuses the scenario naming `fault_handling.mode`;
    /// * under `known`, at each fault onset, with every fault applied so far (one call per
    ///   instant at which faults begin: between two samples the plant stops there; at a
    ///   sample, before that sample's step);
    /// * under `identify`, after a sensor sample at which the identifier reported new
    ///   faults (after that sample's step, if it is a control sample), with everything it
    ///   has reported so far.
    ///
    /// After the first call it must not allocate.
    fn set_valve_conditions(&mut self, conditions: &ValveConditions) -> bool {
        let _ = conditions;
        false
    }

    /// Turns the circulating assignment of identical valves (wear levelling,
    /// [`crate::faults::DfcuRealisation`]) on or off. Returns whether the controller can
    /// (the default cannot). A controller starts with it off: `set_wear_levelling(false)`
    /// on a fresh build must change nothing it chooses (the conformance kit's
    /// `force_controller::healthy_conditions_neutral`). The simulator calls it only with
    /// `true`, once when the run is built (after `set_valve_conditions`, if that is
    /// called), when `fault_handling.wear_levelling` is on (explicitly, or by default under
    /// `identify`); a `false` then refuses the scenario naming
    /// `fault_handling.wear_levelling`. It never calls it with `false`.
    fn set_wear_levelling(&mut self, on: bool) -> bool {
        let _ = on;
        false
    }
}

dyn_clone::clone_trait_object!(ForceController);

/// Named numbers a plug-in reports about its work (counters, sizes), in report order.
pub type Diagnostics = Vec<(String, f64)>;

/// The description of an outer loop, as a scenario file holds it
/// (`[outer_loop] type = "position_pid"`).
#[typetag::serde(tag = "type")]
pub trait OuterLoopConfig: dyn_clone::DynClone + Send + Sync + Debug {
    /// Validates the description and builds the loop, at rest.
    fn build(&self, ctx: &ControlContext<'_>) -> Result<Box<dyn OuterLoop>>;

    /// The linear part of the loop, in the structure of the paper's robust analysis
    /// (section 2.5-2.6): what `dh robust SCENARIO` analyses. A loop whose linear part is a
    /// P velocity loop (eq 20), with or without the modified PID position loop of eq 24
    /// around it, returns its gains; whatever else it does (friction compensation,
    /// anti-windup, dead zones, feed-forward, the discretisation) is not part of the
    /// model. For a description that `build` accepts, the model must pass
    /// [`LinearOuterLoop::validate`].
    ///
    /// The default, `None`, says the loop has no such model: `dh robust` then refuses the
    /// scenario naming `outer_loop` and its type.
    fn linear_model(&self) -> Option<LinearOuterLoop> {
        None
    }
}

/// The linear model of an outer loop ([`OuterLoopConfig::linear_model`]): the gains the
/// robust analysis takes in place of its configuration's `velocity_gain` and
/// `position_pid`.
///
/// ```
/// use dh_core::{LinearOuterLoop, ModifiedPid};
///
/// let model = LinearOuterLoop::velocity(19000.0).with_position(ModifiedPid::paper());
/// assert!(model.validate().is_ok());
/// let e = LinearOuterLoop::velocity(0.0).validate().unwrap_err();
/// assert_eq!(e.field(), Some("velocity_gain"));
/// ```
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LinearOuterLoop {
    /// Gain `K_Pvel` of the P velocity loop (eq 20), N s/m, > 0.
    pub velocity_gain: f64,
    /// The modified PID of the position loop around the velocity loop (eq 24); `None` for
    /// a velocity loop alone, whose position loop is then the analysis configuration's.
    pub position_pid: Option<ModifiedPid>,
}

impl LinearOuterLoop {
    /// A P velocity loop of gain `velocity_gain` (N s/m) alone.
    pub fn velocity(velocity_gain: f64) -> Self {
        Self {
            velocity_gain,
            position_pid: None,
        }
    }

    /// The same velocity loop inside the position loop `pid`.
    pub fn with_position(self, pid: ModifiedPid) -> Self {
        Self {
            position_pid: Some(pid),
            ..self
        }
    }

    /// Checks the gains by the rules of the analysis: `velocity_gain` finite and above 0,
    /// the PID by [`ModifiedPid::validate`] (errors under `position_pid`).
    pub fn validate(&self) -> Result<()> {
        check_positive("velocity_gain", self.velocity_gain)?;
        match &self.position_pid {
            Some(pid) => pid.validate().within("position_pid"),
            None => Ok(()),
        }
    }
}

dyn_clone::clone_trait_object!(OuterLoopConfig);

/// Computes the force reference from measurements and a motion reference (the runtime
/// built by an [`OuterLoopConfig`]).
pub trait OuterLoop: dyn_clone::DynClone + Send + Sync + Debug {
    /// The force reference (N) for this sample. `reference` is the motion reference
    /// (position, velocity, acceleration). Must not allocate.
    fn force_reference(&mut self, measurements: &Measurements, reference: &Reference) -> f64;

    /// Named numbers about the loop's work so far, reported under
    /// `diagnostics.outer_loop`. The default reports nothing.
    fn diagnostics(&self) -> Diagnostics {
        Diagnostics::new()
    }
}

dyn_clone::clone_trait_object!(OuterLoop);

/// What a velocity filter is built against.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FilterContext {
    /// Period of the position samples (s). Paper: 1e-3.
    pub sample_time: f64,
    /// The first position reading (m): the filter starts as if every past sample equalled
    /// it (at rest).
    pub initial_position: f64,
}

/// The description of a velocity filter, as a scenario file holds it
/// (`[velocity_filter] type = "least_squares"`).
#[typetag::serde(tag = "type")]
pub trait VelocityFilterConfig: dyn_clone::DynClone + Send + Sync + Debug {
    /// Validates the description and builds the filter, at rest at the initial position.
    fn build(&self, ctx: &FilterContext) -> Result<Box<dyn VelocityFilter>>;
}

dyn_clone::clone_trait_object!(VelocityFilterConfig);

/// Estimates the piston velocity from sampled (quantised) positions (the runtime built by
/// a [`VelocityFilterConfig`]).
pub trait VelocityFilter: dyn_clone::DynClone + Send + Sync + Debug {
    /// Takes the next position sample (m) and returns the velocity estimate (m/s).
    fn update(&mut self, position: f64) -> f64;

    /// Named numbers about the filter's work so far, reported under
    /// `diagnostics.velocity_filter`. The default reports nothing.
    fn diagnostics(&self) -> Diagnostics {
        Diagnostics::new()
    }
}

dyn_clone::clone_trait_object!(VelocityFilter);
