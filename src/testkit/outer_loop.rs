//! Conformance checks of outer loops ([`OuterLoopConfig`] and the [`OuterLoop`] it builds).
//!
//! Every check builds the loop from its description against `ctx` and calls
//! [`OuterLoop::force_reference`] once per input (measurements and motion reference, e.g.
//! from [`strategy::outer_loop_inputs`](super::strategy::outer_loop_inputs)).

use crate::core::{ControlContext, Measurements, OuterLoop, OuterLoopConfig, Reference, Result};

use super::stepped::{scalar_mismatch, Scalar, Stepped, Steps};

super::checks! {
    "outer_loop": OuterLoopConfig, ControlContext<'_>, Input;
    /// [`deterministic`], [`clones_independent`] and [`finite_output`]: every check that
    /// needs nothing but the inputs.
    fn conforms = [deterministic, clones_independent, finite_output];
    stepped: "force references" for "inputs", method "force_reference";
    /// Every force reference is finite for finite measurements and motion references.
    fn finite_output;
}

/// One input of the checks: the measurements and the motion reference of a sample.
type Input = (Measurements, Reference);

impl Steps<ControlContext<'_>> for dyn OuterLoopConfig + '_ {
    type Runtime = Box<dyn OuterLoop>;

    fn runtime(&self, ctx: &ControlContext<'_>) -> Result<Box<dyn OuterLoop>> {
        self.build(ctx)
    }
}

impl Stepped for Box<dyn OuterLoop> {
    type Input = Input;
    type Output = f64;

    fn step(&mut self, (m, r): &Input) -> f64 {
        self.force_reference(m, r)
    }

    fn mismatch(a: (&str, &f64), b: (&str, &f64), input: &Input) -> Option<String> {
        scalar_mismatch(a, b, input)
    }
}

impl Scalar for Box<dyn OuterLoop> {
    fn input_finite((m, r): &Input) -> bool {
        super::measurement_bits(m)
            .iter()
            .chain(&[r.value, r.rate, r.acceleration].map(f64::to_bits))
            .all(|&b| f64::from_bits(b).is_finite())
    }
}
