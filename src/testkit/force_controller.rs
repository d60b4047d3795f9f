//! Conformance checks of force controllers ([`ForceControllerConfig`] and the
//! [`ForceController`] it builds).
//!
//! Every check builds the controller from its description against `ctx` and steps it
//! through `inputs` (measurements and force reference per sample, e.g. from
//! [`strategy::control_inputs`](super::strategy::control_inputs)), with one command buffer
//! carried from step to step as a simulation does.

use crate::core::{
    build_tables, ControlContext, ForceController, ForceControllerConfig, Measurements, Prediction,
    ValveCommand,
};

use super::{
    allocations_during, built, need_allocator, need_inputs, Conformance, ConformanceError,
};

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

/// Every command is valid for the layout: on each path, one of the openings of the DFCU's
/// table ([`DfcuTable::codes`](crate::core::DfcuTable::codes)).
pub fn commands_valid(
    config: &dyn ForceControllerConfig,
    ctx: &ControlContext<'_>,
    inputs: &[(Measurements, f64)],
) -> Conformance {
    const CHECK: &str = "force_controller::commands_valid";
    need_inputs(CHECK, inputs.len())?;
    let tables = build_tables(ctx.valve)
        .map_err(|e| ConformanceError::new(CHECK, format!("the valve does not build: {e}")))?;
    let mut controller = built(CHECK, config.build(ctx))?;
    let mut command = ValveCommand::default();
    for (k, (m, f)) in inputs.iter().enumerate() {
        controller.step(m, *f, &mut command);
        for path in crate::core::Path::ALL {
            let code = *command.get(path);
            let table = tables.get(path);
            if table.index_of(code).is_none() {
                return Err(ConformanceError::new(
                    CHECK,
                    format!(
                        "input {k}: code {code:#b} on path {} is not one of its DFCU's openings \
                         {:?} (measurements {m:?}, force reference {f} N)",
                        path.name(),
                        table.codes
                    ),
                ));
            }
        }
    }
    Ok(())
}

/// Two builds of the description, stepped through the same inputs, choose the same
/// commands and report the same predictions, bit for bit.
pub fn deterministic(
    config: &dyn ForceControllerConfig,
    ctx: &ControlContext<'_>,
    inputs: &[(Measurements, f64)],
) -> Conformance {
    const CHECK: &str = "force_controller::deterministic";
    need_inputs(CHECK, inputs.len())?;
    let mut first = built(CHECK, config.build(ctx))?;
    let mut second = built(CHECK, config.build(ctx))?;
    compare(
        CHECK,
        "the first build",
        "the second",
        (&mut *first, ValveCommand::default()),
        (&mut *second, ValveCommand::default()),
        inputs,
        0,
    )
}

/// Steps both controllers through `inputs` and compares commands and predictions; `offset`
/// is the index of `inputs[0]` in the caller's inputs.
fn compare(
    check: &'static str,
    name_a: &str,
    name_b: &str,
    (a, mut command_a): (&mut dyn ForceController, ValveCommand),
    (b, mut command_b): (&mut dyn ForceController, ValveCommand),
    inputs: &[(Measurements, f64)],
    offset: usize,
) -> Conformance {
    for (k, (m, f)) in inputs.iter().enumerate() {
        a.step(m, *f, &mut command_a);
        b.step(m, *f, &mut command_b);
        let k = k + offset;
        if command_a != command_b {
            return Err(ConformanceError::new(
                check,
                format!(
                    "input {k}: {name_a} chose {command_a:?}, {name_b} {command_b:?} \
                     (measurements {m:?}, force reference {f} N)"
                ),
            ));
        }
        let (pa, pb) = (a.prediction(), b.prediction());
        if prediction_bits(&pa) != prediction_bits(&pb) {
            return Err(ConformanceError::new(
                check,
                format!("input {k}: {name_a} predicted {pa:?}, {name_b} {pb:?}"),
            ));
        }
    }
    Ok(())
}

/// Stepping a clone does not change the original: a controller stepped through the first
/// half of the inputs is cloned, the clone is stepped through all of them, and the original
/// then steps through the second half exactly as a second build with the same history does
/// (so this check assumes [`deterministic`]).
pub fn clones_independent(
    config: &dyn ForceControllerConfig,
    ctx: &ControlContext<'_>,
    inputs: &[(Measurements, f64)],
) -> Conformance {
    const CHECK: &str = "force_controller::clones_independent";
    need_inputs(CHECK, inputs.len())?;
    let mut original = built(CHECK, config.build(ctx))?;
    let mut reference = built(CHECK, config.build(ctx))?;
    let half = inputs.len() / 2;
    let (mut command, mut reference_command) = (ValveCommand::default(), ValveCommand::default());
    for (m, f) in &inputs[..half] {
        original.step(m, *f, &mut command);
        reference.step(m, *f, &mut reference_command);
    }
    let mut clone = original.clone();
    let mut clone_command = command;
    for (m, f) in inputs {
        clone.step(m, *f, &mut clone_command);
    }
    compare(
        CHECK,
        "the original, after its clone stepped,",
        "a build with the same history",
        (&mut *original, command),
        (&mut *reference, reference_command),
        &inputs[half..],
        half,
    )
}

/// No step allocates: the allocations of the current thread during each step, counted by
/// the [`CountingAllocator`](super::CountingAllocator), are zero. Needs the counting
/// allocator ([`counting_allocator!`](crate::testkit::counting_allocator)).
pub fn no_allocation(
    config: &dyn ForceControllerConfig,
    ctx: &ControlContext<'_>,
    inputs: &[(Measurements, f64)],
) -> Conformance {
    const CHECK: &str = "force_controller::no_allocation";
    need_inputs(CHECK, inputs.len())?;
    need_allocator(CHECK)?;
    let mut controller = built(CHECK, config.build(ctx))?;
    let mut command = ValveCommand::default();
    for (k, (m, f)) in inputs.iter().enumerate() {
        let n = allocations_during(|| controller.step(m, *f, &mut command));
        if n > 0 {
            return Err(ConformanceError::new(
                CHECK,
                format!("input {k}: the step allocated {n} times"),
            ));
        }
    }
    Ok(())
}

/// A bad description is refused with an error naming its field: `bad.build(ctx)` is an
/// `Err` whose [`field()`](crate::core::DhError::field) is a non-empty `Some`.
pub fn errors_name_field(bad: &dyn ForceControllerConfig, ctx: &ControlContext<'_>) -> Conformance {
    super::names_field("force_controller::errors_name_field", bad.build(ctx))
}

/// [`commands_valid`], [`deterministic`] and [`clones_independent`]: every check that needs
/// nothing but the inputs.
pub fn conforms(
    config: &dyn ForceControllerConfig,
    ctx: &ControlContext<'_>,
    inputs: &[(Measurements, f64)],
) -> Conformance {
    commands_valid(config, ctx, inputs)?;
    deterministic(config, ctx, inputs)?;
    clones_independent(config, ctx, inputs)
}
