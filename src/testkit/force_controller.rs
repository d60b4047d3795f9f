//! Conformance checks of force controllers ([`ForceControllerConfig`] and the
//! [`ForceController`] it builds).
//!
//! Every check builds the controller from its description against `ctx` and steps it
//! through `inputs` (measurements and force reference per sample, e.g. from
//! [`strategy::control_inputs`](super::strategy::control_inputs)), with one command buffer
//! carried from step to step as a simulation does.

use crate::core::faults::{healthy_conditions, ValveConditions};
use crate::core::{
    build_tables, ControlContext, DfcuTable, FaultKind, ForceController, ForceControllerConfig,
    Measurements, Path, PerPath, Prediction, Result, ValveCommand, ValveFault,
};

use super::stepped::{Stepped, Steps};
use super::{Conformance, Run};

super::checks! {
    "force_controller": ForceControllerConfig, ControlContext<'_>, Input;
    /// [`commands_valid`], [`deterministic`], [`clones_independent`],
    /// [`healthy_conditions_neutral`], [`faults_respected`] and [`extreme_inputs`]: every
    /// check that needs nothing but the inputs.
    fn conforms = [
        commands_valid,
        deterministic,
        clones_independent,
        healthy_conditions_neutral,
        faults_respected,
        extreme_inputs,
    ];
    stepped: "commands and predictions" for "inputs", method "step";
    /// Every command is valid for the layout: on each path, one of the openings of the
    /// DFCU's table ([`DfcuTable::codes`](crate::core::DfcuTable::codes)).
    fn commands_valid;
    /// Being told that every valve is healthy, or that wear levelling is off, changes
    /// nothing the controller chooses (the contract of
    /// [`ForceController::set_valve_conditions`] and
    /// [`set_wear_levelling`](ForceController::set_wear_levelling)): a build whose
    /// `set_valve_conditions(&healthy_conditions())` returns `true` gives the commands and
    /// predictions of a fresh build for the inputs, bit for bit, and so does a build whose
    /// `set_wear_levelling(false)` returns `true`. A controller that returns `false` (the
    /// default: it cannot) passes.
    fn healthy_conditions_neutral;
    /// Told that valves are faulty, the controller never commands a valve it may not
    /// ([`ValveCondition::usable`](crate::core::ValveCondition::usable) false: stuck or
    /// slow) and names only valves the DFCU has, with wear levelling off and (if it can)
    /// on. The faults, on every path: valve 0 stuck closed, and with two valves or more
    /// the last one stuck open. The codes may lie outside the DFCU's openings (a
    /// replacement valve realises an opening), so [`commands_valid`] is not asked. A
    /// controller whose `set_valve_conditions` returns `false` passes.
    fn faults_respected;
    /// `step` survives any finite or non-finite input (docs/plugins.md): each of the eight
    /// numbers of an input (the seven measurements and the force reference) is replaced in
    /// turn by each of [`EXTREME_VALUES`] (NaN, +-inf, +-1e308), the other seven those of
    /// an input of `inputs` (cycling through them), and one build is stepped through the
    /// 40 inputs so made. No step may panic, and every command must still be valid for the
    /// layout (one of each DFCU's openings, as [`commands_valid`] asks).
    fn extreme_inputs;
}

/// The values [`extreme_inputs`] puts in each number of an input: NaN, plus and minus
/// infinity, and plus and minus 1e308 (finite, but overflowing almost any product).
pub const EXTREME_VALUES: [f64; 5] = [f64::NAN, f64::INFINITY, f64::NEG_INFINITY, 1e308, -1e308];

/// The names of the eight numbers of an input, in the order [`with_extreme`] numbers them.
const INPUT_NUMBERS: [&str; 8] = [
    "time",
    "position",
    "velocity",
    "pressure_a",
    "pressure_b",
    "supply_pressure",
    "tank_pressure",
    "force reference",
];

/// `input` with its number `slot` (of [`INPUT_NUMBERS`]) replaced by `value`.
fn with_extreme((m, f): &Input, slot: usize, value: f64) -> Input {
    let (mut m, mut f) = (*m, *f);
    match slot {
        0 => m.time = value,
        1 => m.position = value,
        2 => m.velocity = value,
        3 => m.pressure_a = value,
        4 => m.pressure_b = value,
        5 => m.supply_pressure = value,
        6 => m.tank_pressure = value,
        _ => f = value,
    }
    (m, f)
}

/// A bad description is refused with an error naming its field: `bad.build(ctx)` is an
/// `Err` whose [`field()`](crate::core::DhError::field) is a non-empty `Some`.
pub fn errors_name_field(bad: &dyn ForceControllerConfig, ctx: &ControlContext<'_>) -> Conformance {
    super::names_field("force_controller::errors_name_field", bad.build(ctx))
}

/// One input of the checks: the measurements and the force reference (N) of a sample.
type Input = (Measurements, f64);

/// A controller and the command buffer a simulation carries from step to step.
#[derive(Clone)]
pub(super) struct Driven {
    controller: Box<dyn ForceController>,
    command: ValveCommand,
}

impl Stepped for Driven {
    type Input = Input;
    type Output = (ValveCommand, Prediction);

    fn step(&mut self, (m, f): &Input) -> Self::Output {
        self.controller.step(m, *f, &mut self.command);
        (self.command, self.controller.prediction())
    }

    fn mismatch(
        (name_a, (command_a, pa)): (&str, &Self::Output),
        (name_b, (command_b, pb)): (&str, &Self::Output),
        (m, f): &Input,
    ) -> Option<String> {
        if command_a != command_b {
            Some(format!(
                "{name_a} chose {command_a:?}, {name_b} {command_b:?} (measurements {m:?}, \
                 force reference {f} N)"
            ))
        } else if prediction_bits(pa) != prediction_bits(pb) {
            Some(format!("{name_a} predicted {pa:?}, {name_b} {pb:?}"))
        } else {
            None
        }
    }
}

impl Steps<ControlContext<'_>> for dyn ForceControllerConfig + '_ {
    type Runtime = Driven;

    fn runtime(&self, ctx: &ControlContext<'_>) -> Result<Driven> {
        Ok(Driven {
            controller: self.build(ctx)?,
            command: ValveCommand::default(),
        })
    }
}

/// Which code of `command` is not one of its DFCU's openings, if any.
fn invalid_code(tables: &PerPath<DfcuTable>, command: &ValveCommand) -> Option<String> {
    Path::ALL.into_iter().find_map(|path| {
        let (code, table) = (*command.get(path), tables.get(path));
        table.index_of(code).is_none().then(|| {
            format!(
                "code {code:#b} on path {} is not one of its DFCU's openings {:?}",
                path.name(),
                table.codes
            )
        })
    })
}

/// The message of a caught panic: its `&str` or `String` payload, else a placeholder.
fn panic_message(payload: &(dyn std::any::Any + Send)) -> &str {
    payload
        .downcast_ref::<&str>()
        .copied()
        .or_else(|| payload.downcast_ref::<String>().map(String::as_str))
        .unwrap_or("(a payload that is not a string)")
}

fn prediction_bits(p: &Prediction) -> [u64; 5] {
    [
        p.pressure_a,
        p.pressure_b,
        p.pressure_a_ref,
        p.pressure_b_ref,
        p.force,
    ]
    .map(f64::to_bits)
}

/// The faults of [`faults_respected`] for the DFCUs of `valves` valves each: valve 0 stuck
/// closed, and the last one stuck open where there are two or more.
fn check_faults(valves: &PerPath<usize>) -> ValveConditions {
    let mut c = healthy_conditions();
    for path in Path::ALL {
        let n = *valves.get(path);
        let dfcu = c.get_mut(path);
        dfcu.valves[0] = ValveFault::new(path, 0, FaultKind::StuckClosed, 0.0).condition();
        if n >= 2 {
            dfcu.valves[n - 1] =
                ValveFault::new(path, n - 1, FaultKind::StuckOpen, 0.0).condition();
        }
    }
    c
}

impl Run<'_, dyn ForceControllerConfig + '_, ControlContext<'_>, Input> {
    fn healthy_conditions_neutral(&self) -> Conformance {
        let mut told = self.runtime()?;
        if told.controller.set_valve_conditions(&healthy_conditions()) {
            self.same_outputs(
                ("a fresh build", &mut self.runtime()?),
                ("a build told every valve is healthy", &mut told),
                self.inputs,
                0,
            )?;
        }
        let mut told = self.runtime()?;
        if told.controller.set_wear_levelling(false) {
            self.same_outputs(
                ("a fresh build", &mut self.runtime()?),
                ("a build told wear levelling is off", &mut told),
                self.inputs,
                0,
            )?;
        }
        Ok(())
    }

    fn faults_respected(&self) -> Conformance {
        let tables = build_tables(self.ctx.valve)
            .map_err(|e| self.fail(format!("the valve does not build: {e}")))?;
        let valves = tables.map(|_, t| t.elements.len());
        let conditions = check_faults(&valves);
        for wear_levelling in [false, true] {
            let mut driven = self.runtime()?;
            if !driven.controller.set_valve_conditions(&conditions)
                || (wear_levelling && !driven.controller.set_wear_levelling(true))
            {
                continue;
            }
            for (k, input @ (m, f)) in self.inputs.iter().enumerate() {
                let (command, _) = driven.step(input);
                for path in Path::ALL {
                    let code = *command.get(path);
                    let n = *valves.get(path);
                    let dfcu = conditions.get(path);
                    let bad =
                        (0..64).find(|&i| code >> i & 1 == 1 && (i >= n || !dfcu.valves[i].usable));
                    if let Some(i) = bad {
                        let why = if i >= n {
                            format!("the DFCU has {n} valves")
                        } else {
                            "it is faulty and may not be commanded".to_owned()
                        };
                        return Err(self.fail(format!(
                            "input {k}: told valve 0 of every path is stuck closed and the \
                             last stuck open (wear levelling {}), the controller commanded \
                             {code:#b} on path {}, opening valve {i}, and {why} \
                             (measurements {m:?}, force reference {f} N)",
                            if wear_levelling { "on" } else { "off" },
                            path.name(),
                        )));
                    }
                }
            }
        }
        Ok(())
    }

    fn extreme_inputs(&self) -> Conformance {
        let tables = build_tables(self.ctx.valve)
            .map_err(|e| self.fail(format!("the valve does not build: {e}")))?;
        let mut driven = self.runtime()?;
        let cases = (0..INPUT_NUMBERS.len())
            .flat_map(|slot| EXTREME_VALUES.into_iter().map(move |v| (slot, v)));
        for (k, (slot, value)) in cases.enumerate() {
            let input @ (m, f) = with_extreme(&self.inputs[k % self.inputs.len()], slot, value);
            let what = format!(
                "{} = {value:e} (measurements {m:?}, force reference {f} N)",
                INPUT_NUMBERS[slot]
            );
            let stepped =
                std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| driven.step(&input).0));
            let command = stepped.map_err(|panic| {
                self.fail(format!(
                    "step panicked with {what}: {}",
                    panic_message(panic.as_ref())
                ))
            })?;
            if let Some(why) = invalid_code(&tables, &command) {
                return Err(self.fail(format!("with {what}: {why}")));
            }
        }
        Ok(())
    }

    fn commands_valid(&self) -> Conformance {
        let tables = build_tables(self.ctx.valve)
            .map_err(|e| self.fail(format!("the valve does not build: {e}")))?;
        let mut driven = self.runtime()?;
        for (k, input @ (m, f)) in self.inputs.iter().enumerate() {
            let (command, _) = driven.step(input);
            if let Some(why) = invalid_code(&tables, &command) {
                return Err(self.fail(format!(
                    "input {k}: {why} (measurements {m:?}, force reference {f} N)"
                )));
            }
        }
        Ok(())
    }
}
