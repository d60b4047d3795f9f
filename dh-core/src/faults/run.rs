//! The faults of one run: applying them to the plant at their onsets, telling the
//! controller (`known`) or running the identifier (`identify`), and the record of when
//! each fault first changed the flow and when it was identified.

use serde::Serialize;

use super::{
    healthy_conditions, validate_faults, FaultIdentifier, FaultKind, FaultMode, IdentifiedFault,
    IdentifiedList, IdentifierContext, ValveConditions, ValveFault,
};
use crate::control::{Diagnostics, ForceController, Measurements};
use crate::error::{DhError, Result, Within};
use crate::metrics::SwitchCounter;
use crate::plant::Plant;
use crate::sim::Scenario;
use crate::valve::{DfcuTable, Path, PerPath, ValveCommand};

/// What became of one fault of the scenario in a run.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct FaultOutcome {
    /// The fault.
    #[serde(flatten)]
    pub fault: ValveFault,
    /// When the fault first changed the flow (s): the first command at or after the onset
    /// that asks a stuck-closed or degraded valve to be open, a stuck-open one to be
    /// closed, or a slow one to move (the onset itself if the command in force at the
    /// onset does). `None` if that never happened in the run.
    pub fault_effective_at_s: Option<f64>,
    /// When the identifier first reported this valve with this kind (s); `None` if it did
    /// not (or the mode is not `identify`).
    pub identified_at_s: Option<f64>,
    /// `identified_at_s - fault_effective_at_s` (s), when both are known.
    pub identification_delay_s: Option<f64>,
    /// When the identifier first reported this valve with this kind either alone or as a
    /// member of an unresolved detection's `consistent_with` set (s); `None` if never.
    pub suspected_at_s: Option<f64>,
}

/// The faults of a run and what the identifier found
/// ([`Simulation::fault_report`](crate::Simulation::fault_report)).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct FaultReport {
    /// Whether the scenario has faults or sets `fault_handling` (else the report is empty).
    #[serde(skip)]
    pub active: bool,
    /// How the controller learnt of faults.
    pub mode: FaultMode,
    /// Whether the circulating assignment was on.
    pub wear_levelling: bool,
    /// The scenario's faults, in the scenario's order.
    pub faults: Vec<FaultOutcome>,
    /// Every valve the identifier reported, in the order found (also those the scenario
    /// does not list: false alarms).
    pub identified: Vec<IdentifiedFault>,
    /// What the identifier reported about its work.
    pub identifier: Diagnostics,
    /// How the switches spread over the valves.
    pub wear: Wear,
}

/// How the valve switches (an opening or a closing of one valve, counted from the
/// commands) spread over the valves of each DFCU: the wear-levelling figures.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Wear {
    /// Switches of each valve, per path (valve `i` at index `i`).
    pub valve_switches: PerPath<Vec<u64>>,
    /// The most switches of any one valve, per path.
    pub max_valve_switches: PerPath<u64>,
    /// The mean switches per valve, per path.
    pub mean_valve_switches: PerPath<f64>,
    /// The most switches of any valve over the mean of its DFCU, the worst path (1: evenly
    /// spread; 0 without switches).
    pub max_over_mean: f64,
}

impl Wear {
    fn of(switches: &SwitchCounter, valves: &PerPath<usize>) -> Self {
        let valve_switches = switches.per_valve(valves);
        let max_valve_switches = valve_switches.map(|_, v| v.iter().copied().max().unwrap_or(0));
        let mean_valve_switches =
            valve_switches.map(|_, v| v.iter().sum::<u64>() as f64 / v.len().max(1) as f64);
        let max_over_mean = Path::ALL
            .iter()
            .filter(|&&p| *mean_valve_switches.get(p) > 0.0)
            .map(|&p| *max_valve_switches.get(p) as f64 / mean_valve_switches.get(p))
            .fold(0.0, f64::max);
        Self {
            valve_switches,
            max_valve_switches,
            mean_valve_switches,
            max_over_mean,
        }
    }
}

impl FaultReport {
    /// Whether there is nothing to report: the scenario has no faults and leaves
    /// `fault_handling` at its defaults.
    pub fn is_empty(&self) -> bool {
        !self.active
    }
}

/// The faults of one run (inside [`Simulation`](crate::Simulation)).
#[derive(Debug, Clone)]
pub(crate) struct FaultRun {
    /// The faults by onset (stable), with their index in the scenario.
    faults: Vec<(usize, ValveFault)>,
    /// Faults applied so far (a prefix of `faults`).
    next: usize,
    mode: FaultMode,
    wear_levelling: bool,
    /// What the controller has been told.
    known: Box<ValveConditions>,
    identifier: Option<Box<dyn FaultIdentifier>>,
    /// Entries of the identifier's list taken so far.
    seen: usize,
    identified: IdentifiedList,
    /// Per fault (by onset): the command bit in force at the onset, and when it first
    /// changed the flow.
    onset_bit: Vec<bool>,
    effective: Vec<Option<f64>>,
    /// Applied faults whose effective time is not known yet.
    waiting: usize,
    /// Time tolerance for onsets at sample instants (s).
    epsilon: f64,
    /// The scenario has faults or sets `fault_handling`: commands are followed.
    active: bool,
    /// Switches of each valve so far, the valves per path.
    switches: Box<SwitchCounter>,
    valves: PerPath<usize>,
}

/// How near a sample instant an onset counts as at it (s): a millionth of the sensor period.
fn onset_tolerance(sensor_period: f64) -> f64 {
    1e-6 * sensor_period
}

impl FaultRun {
    /// Validates the scenario's faults and handling against the plant and controller it
    /// built: the plant must model faults if there are any, the controller must take
    /// valve conditions (and wear levelling) into account if asked to. Under `known` or
    /// `identify` (only) tells the controller once that every valve is healthy (so it
    /// builds its machinery now); with wear levelling on, then turns it on.
    /// A fault whose onset is not before the end of the run (`duration`, s) is refused: it
    /// would never happen.
    pub(crate) fn build(
        scenario: &Scenario,
        tables: &PerPath<DfcuTable>,
        plant: &dyn Plant,
        controller: &mut dyn ForceController,
        duration: f64,
    ) -> Result<Self> {
        validate_faults(&scenario.faults, tables)?;
        let epsilon = onset_tolerance(scenario.run.sensor_period);
        for (i, f) in scenario.faults.iter().enumerate() {
            if f.at + epsilon >= duration {
                return Err(DhError::InvalidParameter {
                    field: format!("faults[{i}].at"),
                    value: f.at,
                    reason: format!(
                        "the onset is not before the end of the run ({} s), so the fault \
                         would never happen; give an earlier onset or a longer run.duration",
                        crate::trace::number::format(duration)
                    ),
                });
            }
        }
        if !scenario.faults.is_empty() {
            let mut probe = dyn_clone::clone_box(plant);
            for (i, f) in scenario.faults.iter().enumerate() {
                probe
                    .apply_fault(f)
                    .map_err(|e| e.within(&format!("faults[{i}]")))?;
            }
        }
        let handling = &scenario.fault_handling;
        if handling.mode != FaultMode::None
            && !controller.set_valve_conditions(&healthy_conditions())
        {
            return Err(DhError::InvalidConfig {
                field: "fault_handling.mode".to_owned(),
                reason: format!(
                    "`{}` needs a force controller that takes valve conditions into account, \
                     and this one (`{}`) does not (the built-in searches do); use `none`",
                    handling.mode.name(),
                    scenario.controller.typetag_name()
                ),
            });
        }
        let wear_levelling = handling.wear_levelling();
        if wear_levelling && !controller.set_wear_levelling(true) {
            return Err(DhError::InvalidConfig {
                field: "fault_handling.wear_levelling".to_owned(),
                reason: format!(
                    "the force controller (`{}`) cannot circulate its valves (the built-in \
                     searches can)",
                    scenario.controller.typetag_name()
                ),
            });
        }
        let ctx = IdentifierContext {
            geometry: &scenario.cylinder,
            valve: &scenario.valve,
            sample_time: scenario.run.sample_time,
            sensor_period: scenario.run.sensor_period,
            wear_levelling,
        };
        let identifier = if handling.mode == FaultMode::Identify {
            let config = handling.identifier_config().within("fault_handling")?;
            Some(config.build(&ctx).within("fault_handling.identifier")?)
        } else {
            // A described identifier that this mode does not run is still checked, so a
            // bad setting is refused whatever the mode.
            if let Some(config) = &handling.identifier {
                config.build(&ctx).within("fault_handling.identifier")?;
            }
            None
        };
        let mut faults: Vec<(usize, ValveFault)> =
            scenario.faults.iter().copied().enumerate().collect();
        faults.sort_by(|a, b| a.1.at.total_cmp(&b.1.at));
        let n = faults.len();
        Ok(Self {
            faults,
            next: 0,
            mode: handling.mode,
            wear_levelling,
            known: Box::new(healthy_conditions()),
            identifier,
            seen: 0,
            identified: IdentifiedList::new(),
            onset_bit: vec![false; n],
            effective: vec![None; n],
            waiting: 0,
            epsilon: onset_tolerance(scenario.run.sensor_period),
            active: !scenario.faults.is_empty() || !handling.is_default(),
            switches: Box::default(),
            valves: tables.map(|_, t| t.elements.len()),
        })
    }

    /// Forgets the record of a previous run.
    pub(crate) fn restart(&mut self) {
        self.effective.fill(None);
        self.waiting = self.next;
        self.identified.clear();
        self.seen = 0;
        *self.switches = SwitchCounter::default();
    }

    /// Whether a fault not applied yet has its onset at or before `t`.
    #[inline]
    pub(crate) fn due(&self, t: f64) -> bool {
        self.faults
            .get(self.next)
            .is_some_and(|(_, f)| f.at <= t + self.epsilon)
    }

    /// The onset of the next fault if it lies strictly inside `(t0, t1)`.
    #[inline]
    pub(crate) fn onset_within(&self, t0: f64, t1: f64) -> Option<f64> {
        let (_, f) = self.faults.get(self.next)?;
        (f.at > t0 + self.epsilon && f.at < t1 - self.epsilon).then_some(f.at)
    }

    /// Applies every fault due by `t` to the plant (and, under `known`, tells the
    /// controller), given the command in force.
    pub(crate) fn apply_due(
        &mut self,
        t: f64,
        plant: &mut dyn Plant,
        controller: &mut dyn ForceController,
        command: &ValveCommand,
    ) -> Result<()> {
        let mut told = false;
        while self.due(t) {
            let k = self.next;
            let (_, f) = self.faults[k];
            plant.apply_fault(&f)?;
            let bit = command.get(f.path) >> f.valve & 1 == 1;
            self.onset_bit[k] = bit;
            self.effective[k] = None;
            self.waiting += 1;
            if changes_flow(f.kind, bit, bit, true) {
                self.effective[k] = Some(f.at);
                self.waiting -= 1;
            }
            if self.mode == FaultMode::Known {
                self.known.get_mut(f.path).valves[f.valve] = f.condition();
                told = true;
            }
            self.next += 1;
        }
        if told {
            controller.set_valve_conditions(&self.known);
        }
        Ok(())
    }

    /// Advances the plant over `dt` from `t`, stopping at each onset inside to apply it.
    pub(crate) fn advance_across_onsets(
        &mut self,
        t: f64,
        dt: f64,
        plant: &mut dyn Plant,
        controller: &mut dyn ForceController,
        command: &ValveCommand,
    ) -> Result<()> {
        let end = t + dt;
        let mut now = t;
        while let Some(at) = self.onset_within(now, end) {
            plant.advance(at - now)?;
            now = at;
            self.apply_due(at, plant, controller, command)?;
        }
        plant.advance(end - now)
    }

    /// Whether the commands are followed (faults, or `fault_handling` set).
    #[inline]
    pub(crate) fn active(&self) -> bool {
        self.active
    }

    /// Notes the command issued at `t`: the valves it switches, and the applied faults
    /// whose flow it changes first.
    pub(crate) fn after_command(&mut self, t: f64, command: &ValveCommand) {
        self.switches.record(command, |_, _| {});
        if self.waiting == 0 {
            return;
        }
        for k in 0..self.next {
            if self.effective[k].is_some() {
                continue;
            }
            let (_, f) = self.faults[k];
            let bit = command.get(f.path) >> f.valve & 1 == 1;
            if changes_flow(f.kind, bit, self.onset_bit[k], false) {
                self.effective[k] = Some(t);
                self.waiting -= 1;
            }
        }
    }

    /// Whether an identifier runs.
    #[inline]
    pub(crate) fn identifying(&self) -> bool {
        self.identifier.is_some()
    }

    /// Gives the identifier one sensor sample, and tells the controller what it found.
    pub(crate) fn observe(
        &mut self,
        m: &Measurements,
        command: &ValveCommand,
        controller: &mut dyn ForceController,
    ) {
        let Some(identifier) = self.identifier.as_mut() else {
            return;
        };
        identifier.observe(m, command);
        let found = identifier.identified();
        if found.len() > self.seen {
            for f in &found[self.seen..] {
                for m in f.consistent_with.as_slice() {
                    self.known.get_mut(m.path).valves[m.valve] =
                        IdentifiedFault::member_condition();
                }
                self.known.get_mut(f.path).valves[f.valve] = f.condition();
                self.identified.push(*f);
            }
            self.seen = found.len();
            controller.set_valve_conditions(&self.known);
        }
    }

    /// The report of the run so far.
    pub(crate) fn report(&self) -> FaultReport {
        let mut faults: Vec<(usize, FaultOutcome)> = self
            .faults
            .iter()
            .enumerate()
            .map(|(k, &(index, fault))| {
                let effective = self.effective[k];
                let identified_at = self
                    .identified
                    .as_slice()
                    .iter()
                    .find(|i| {
                        i.path == fault.path && i.valve == fault.valve && i.kind == fault.kind
                    })
                    .map(|i| i.time_s);
                let delay = match (effective, identified_at) {
                    (Some(e), Some(i)) => Some(i - e),
                    _ => None,
                };
                let suspected_at = self
                    .identified
                    .as_slice()
                    .iter()
                    .find(|i| {
                        (i.path == fault.path && i.valve == fault.valve && i.kind == fault.kind)
                            || i.consistent_with.as_slice().iter().any(|m| {
                                m.path == fault.path
                                    && m.valve == fault.valve
                                    && m.kind == fault.kind
                            })
                    })
                    .map(|i| i.time_s);
                (
                    index,
                    FaultOutcome {
                        fault,
                        fault_effective_at_s: effective,
                        identified_at_s: identified_at,
                        identification_delay_s: delay,
                        suspected_at_s: suspected_at,
                    },
                )
            })
            .collect();
        faults.sort_by_key(|(i, _)| *i);
        FaultReport {
            active: self.active,
            mode: self.mode,
            wear_levelling: self.wear_levelling,
            faults: faults.into_iter().map(|(_, o)| o).collect(),
            identified: self.identified.as_slice().to_vec(),
            identifier: self
                .identifier
                .as_ref()
                .map(|i| i.diagnostics())
                .unwrap_or_default(),
            wear: Wear::of(&self.switches, &self.valves),
        }
    }
}

/// Whether a valve of fault `kind`, commanded `bit` (open) now and `onset_bit` at the
/// onset, has its flow changed by the fault: a stuck-closed or degraded valve commanded
/// open, a stuck-open one commanded closed, a slow one commanded to move (at the onset, a
/// slow valve has not been asked to move yet).
fn changes_flow(kind: FaultKind, bit: bool, onset_bit: bool, at_onset: bool) -> bool {
    match kind {
        FaultKind::StuckClosed | FaultKind::Degraded => bit,
        FaultKind::StuckOpen => !bit,
        FaultKind::Slow => !at_onset && bit != onset_bit,
    }
}
