//! Conformance checks of outer loops ([`OuterLoopConfig`] and the [`OuterLoop`] it builds).
//!
//! Every check builds the loop from its description against `ctx` and calls
//! [`OuterLoop::force_reference`] once per input (measurements and motion reference, e.g.
//! from [`strategy::outer_loop_inputs`](super::strategy::outer_loop_inputs)).

use crate::core::{ControlContext, Measurements, OuterLoop, OuterLoopConfig, Reference};

use super::{scalar, Conformance, ConformanceError};

type Input = (Measurements, Reference);

fn builder<'a>(
    check: &'static str,
    config: &'a dyn OuterLoopConfig,
    ctx: &'a ControlContext<'a>,
) -> impl Fn() -> Result<Box<dyn OuterLoop>, ConformanceError> + 'a {
    move || {
        config.build(ctx).map_err(|e| {
            ConformanceError::new(check, format!("the description does not build: {e}"))
        })
    }
}

fn step(outer: &mut Box<dyn OuterLoop>, (m, r): &Input) -> f64 {
    outer.force_reference(m, r)
}

/// Two builds of the description give the same force references for the same inputs, bit
/// for bit.
pub fn deterministic(
    config: &dyn OuterLoopConfig,
    ctx: &ControlContext<'_>,
    inputs: &[Input],
) -> Conformance {
    const CHECK: &str = "outer_loop::deterministic";
    scalar::deterministic(CHECK, builder(CHECK, config, ctx), step, inputs)
}

/// Stepping a clone does not change the original (made after the first half of the
/// inputs, the clone steps through all of them; the original then gives on the second half
/// what a second build with the same history gives, so this assumes [`deterministic`]).
pub fn clones_independent(
    config: &dyn OuterLoopConfig,
    ctx: &ControlContext<'_>,
    inputs: &[Input],
) -> Conformance {
    const CHECK: &str = "outer_loop::clones_independent";
    scalar::clones_independent(CHECK, builder(CHECK, config, ctx), step, inputs)
}

/// No call of `force_reference` allocates. Needs the counting allocator
/// ([`counting_allocator!`](crate::testkit::counting_allocator)).
pub fn no_allocation(
    config: &dyn OuterLoopConfig,
    ctx: &ControlContext<'_>,
    inputs: &[Input],
) -> Conformance {
    const CHECK: &str = "outer_loop::no_allocation";
    scalar::no_allocation(CHECK, builder(CHECK, config, ctx), step, inputs)
}

/// Every force reference is finite for finite measurements and motion references.
pub fn finite_output(
    config: &dyn OuterLoopConfig,
    ctx: &ControlContext<'_>,
    inputs: &[Input],
) -> Conformance {
    const CHECK: &str = "outer_loop::finite_output";
    let finite = |(m, r): &Input| {
        super::measurement_bits(m)
            .iter()
            .chain(&[r.value, r.rate, r.acceleration].map(f64::to_bits))
            .all(|&b| f64::from_bits(b).is_finite())
    };
    scalar::finite_output(CHECK, builder(CHECK, config, ctx), step, finite, inputs)
}

/// [`deterministic`], [`clones_independent`] and [`finite_output`]: every check that needs
/// nothing but the inputs.
pub fn conforms(
    config: &dyn OuterLoopConfig,
    ctx: &ControlContext<'_>,
    inputs: &[Input],
) -> Conformance {
    deterministic(config, ctx, inputs)?;
    clones_independent(config, ctx, inputs)?;
    finite_output(config, ctx, inputs)
}
