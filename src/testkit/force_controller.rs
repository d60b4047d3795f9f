//! Conformance checks of force controllers ([`ForceControllerConfig`] and the
//! [`ForceController`] it builds).
//!
//! Every check builds the controller from its description against `ctx` and steps it
//! through `inputs` (measurements and force reference per sample, e.g. from
//! [`strategy::control_inputs`](super::strategy::control_inputs)), with one command buffer
//! carried from step to step as a simulation does.

use crate::core::{
    build_tables, ControlContext, ForceController, ForceControllerConfig, Measurements, Prediction,
    Result, ValveCommand,
};

use super::stepped::{Stepped, Steps};
use super::{Conformance, Run};

super::checks! {
    "force_controller": ForceControllerConfig, ControlContext<'_>, Input;
    /// [`commands_valid`], [`deterministic`] and [`clones_independent`]: every check that
    /// needs nothing but the inputs.
    fn conforms = [commands_valid, deterministic, clones_independent];
    stepped: "commands and predictions" for "inputs", method "step";
    /// Every command is valid for the layout: on each path, one of the openings of the
    /// DFCU's table ([`DfcuTable::codes`](crate::core::DfcuTable::codes)).
    fn commands_valid;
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

impl Run<'_, dyn ForceControllerConfig + '_, ControlContext<'_>, Input> {
    fn commands_valid(&self) -> Conformance {
        let tables = build_tables(self.ctx.valve)
            .map_err(|e| self.fail(format!("the valve does not build: {e}")))?;
        let mut driven = self.runtime()?;
        for (k, input @ (m, f)) in self.inputs.iter().enumerate() {
            let (command, _) = driven.step(input);
            for path in crate::core::Path::ALL {
                let code = *command.get(path);
                let table = tables.get(path);
                if table.index_of(code).is_none() {
                    return Err(self.fail(format!(
                        "input {k}: code {code:#b} on path {} is not one of its DFCU's \
                         openings {:?} (measurements {m:?}, force reference {f} N)",
                        path.name(),
                        table.codes
                    )));
                }
            }
        }
        Ok(())
    }
}
