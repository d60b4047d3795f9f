//! The checks shared by the runtimes that turn one input into one number per call (outer
//! loops, velocity filters), written once over a build function and a step function.

use std::fmt::Debug;

use super::{allocations_during, need_allocator, need_inputs, Conformance, ConformanceError};

/// Two builds give the same outputs, bit for bit.
pub(super) fn deterministic<R, I: Debug>(
    check: &'static str,
    build: impl Fn() -> Result<R, ConformanceError>,
    mut step: impl FnMut(&mut R, &I) -> f64,
    inputs: &[I],
) -> Conformance {
    need_inputs(check, inputs.len())?;
    let (mut a, mut b) = (build()?, build()?);
    for (k, input) in inputs.iter().enumerate() {
        let (ya, yb) = (step(&mut a, input), step(&mut b, input));
        if ya.to_bits() != yb.to_bits() {
            return Err(ConformanceError::new(
                check,
                format!(
                    "input {k}: the first build gave {ya:e}, the second {yb:e} (input {input:?})"
                ),
            ));
        }
    }
    Ok(())
}

/// Stepping a clone (made after the first half of the inputs) through every input does not
/// change what the original gives on the second half, compared with a second build with
/// the same history.
pub(super) fn clones_independent<R: Clone, I: Debug>(
    check: &'static str,
    build: impl Fn() -> Result<R, ConformanceError>,
    mut step: impl FnMut(&mut R, &I) -> f64,
    inputs: &[I],
) -> Conformance {
    need_inputs(check, inputs.len())?;
    let (mut original, mut reference) = (build()?, build()?);
    let half = inputs.len() / 2;
    for input in &inputs[..half] {
        step(&mut original, input);
        step(&mut reference, input);
    }
    let mut clone = original.clone();
    for input in inputs {
        step(&mut clone, input);
    }
    for (k, input) in inputs.iter().enumerate().skip(half) {
        let (y, want) = (step(&mut original, input), step(&mut reference, input));
        if y.to_bits() != want.to_bits() {
            return Err(ConformanceError::new(
                check,
                format!(
                    "input {k}: after its clone stepped, the original gave {y:e}, a build with \
                     the same history {want:e} (input {input:?})"
                ),
            ));
        }
    }
    Ok(())
}

/// No call allocates.
pub(super) fn no_allocation<R, I>(
    check: &'static str,
    build: impl Fn() -> Result<R, ConformanceError>,
    mut step: impl FnMut(&mut R, &I) -> f64,
    inputs: &[I],
) -> Conformance {
    need_inputs(check, inputs.len())?;
    need_allocator(check)?;
    let mut runtime = build()?;
    for (k, input) in inputs.iter().enumerate() {
        let n = allocations_during(|| step(&mut runtime, input));
        if n > 0 {
            return Err(ConformanceError::new(
                check,
                format!("input {k}: the call allocated {n} times"),
            ));
        }
    }
    Ok(())
}

/// Every output is finite while the inputs are; a non-finite input is refused as a misuse
/// of the check.
pub(super) fn finite_output<R, I: Debug>(
    check: &'static str,
    build: impl Fn() -> Result<R, ConformanceError>,
    mut step: impl FnMut(&mut R, &I) -> f64,
    input_finite: impl Fn(&I) -> bool,
    inputs: &[I],
) -> Conformance {
    need_inputs(check, inputs.len())?;
    let mut runtime = build()?;
    for (k, input) in inputs.iter().enumerate() {
        if !input_finite(input) {
            return Err(ConformanceError::new(
                check,
                format!("input {k} is not finite: {input:?}"),
            ));
        }
        let y = step(&mut runtime, input);
        if !y.is_finite() {
            return Err(ConformanceError::new(
                check,
                format!("input {k}: the output is {y} for the finite input {input:?}"),
            ));
        }
    }
    Ok(())
}

/// Writes the public checks of a module of such runtimes over these shared ones:
/// `deterministic`, `clones_independent`, `no_allocation`, `finite_output` and `conforms`,
/// each taking the description (`&dyn $config`), what it is built against (`&$ctx`) and
/// the inputs (`&[$input]`). `$step` calls the runtime once with an input, `$finite` tells
/// whether an input is finite; the doc strings name what the module's inputs, outputs and
/// per-input method are.
macro_rules! scalar_checks {
    (
        module: $module:literal,
        config: $config:ident,
        context: $ctx:ty,
        input: $input:ty,
        step: $step:path,
        finite: $finite:path,
        doc_inputs: $inputs:literal,
        doc_outputs: $outputs:literal,
        doc_method: $method:literal,
        doc_finite: $finite_doc:literal $(,)?
    ) => {
        #[doc = concat!(
            "Two builds of the description give the same ", $outputs, " for the same ",
            $inputs, ", bit for bit."
        )]
        pub fn deterministic(
            config: &dyn $config,
            ctx: &$ctx,
            inputs: &[$input],
        ) -> $crate::testkit::Conformance {
            const CHECK: &str = concat!($module, "::deterministic");
            let build = || $crate::testkit::built(CHECK, config.build(ctx));
            $crate::testkit::scalar::deterministic(CHECK, build, $step, inputs)
        }

        #[doc = concat!(
            "Stepping a clone does not change the original (made after the first half of the ",
            $inputs, ", the clone steps through all of them; the original then gives on the \
             second half what a second build with the same history gives, so this assumes \
             [`deterministic`])."
        )]
        pub fn clones_independent(
            config: &dyn $config,
            ctx: &$ctx,
            inputs: &[$input],
        ) -> $crate::testkit::Conformance {
            const CHECK: &str = concat!($module, "::clones_independent");
            let build = || $crate::testkit::built(CHECK, config.build(ctx));
            $crate::testkit::scalar::clones_independent(CHECK, build, $step, inputs)
        }

        #[doc = concat!(
            "No call of `", $method, "` allocates. Needs the counting allocator \
             ([`counting_allocator!`](crate::testkit::counting_allocator))."
        )]
        pub fn no_allocation(
            config: &dyn $config,
            ctx: &$ctx,
            inputs: &[$input],
        ) -> $crate::testkit::Conformance {
            const CHECK: &str = concat!($module, "::no_allocation");
            let build = || $crate::testkit::built(CHECK, config.build(ctx));
            $crate::testkit::scalar::no_allocation(CHECK, build, $step, inputs)
        }

        #[doc = $finite_doc]
        pub fn finite_output(
            config: &dyn $config,
            ctx: &$ctx,
            inputs: &[$input],
        ) -> $crate::testkit::Conformance {
            const CHECK: &str = concat!($module, "::finite_output");
            let build = || $crate::testkit::built(CHECK, config.build(ctx));
            $crate::testkit::scalar::finite_output(CHECK, build, $step, $finite, inputs)
        }

        #[doc = concat!(
            "[`deterministic`], [`clones_independent`] and [`finite_output`]: every check \
             that needs nothing but the ", $inputs, "."
        )]
        pub fn conforms(
            config: &dyn $config,
            ctx: &$ctx,
            inputs: &[$input],
        ) -> $crate::testkit::Conformance {
            deterministic(config, ctx, inputs)?;
            clones_independent(config, ctx, inputs)?;
            finite_output(config, ctx, inputs)
        }
    };
}

pub(super) use scalar_checks;
