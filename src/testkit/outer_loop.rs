//! Conformance checks of outer loops ([`OuterLoopConfig`] and the [`OuterLoop`] it builds).
//!
//! Every check builds the loop from its description against `ctx`; all but
//! [`linear_model_valid`] then call [`OuterLoop::force_reference`] once per input
//! (measurements and motion reference, e.g. from
//! [`strategy::outer_loop_inputs`](super::strategy::outer_loop_inputs)).

use crate::core::{ControlContext, Measurements, OuterLoop, OuterLoopConfig, Reference, Result};

use super::stepped::{scalar_mismatch, Scalar, Stepped, Steps};
use super::{Conformance, Run};

super::checks! {
    "outer_loop": OuterLoopConfig, ControlContext<'_>, Input;
    /// [`deterministic`], [`clones_independent`], [`finite_output`] and
    /// [`linear_model_valid`]: every check that needs nothing but the inputs.
    fn conforms = [deterministic, clones_independent, finite_output, linear_model_valid];
    stepped: "force references" for "inputs", method "force_reference";
    /// Every force reference is finite for finite measurements and motion references.
    fn finite_output;
    /// The description builds, and its linear model
    /// ([`OuterLoopConfig::linear_model`], what `dh robust SCENARIO` analyses) is `None`
    /// or passes [`LinearOuterLoop::validate`](crate::core::LinearOuterLoop::validate).
    /// The inputs are not stepped (there must be one, as for every check).
    fn linear_model_valid;
}

impl Run<'_, dyn OuterLoopConfig + '_, ControlContext<'_>, Input> {
    /// See [`linear_model_valid`].
    fn linear_model_valid(&self) -> Conformance {
        self.built(self.config.build(self.ctx))?;
        match self.config.linear_model() {
            Some(model) => model.validate().map_err(|e| {
                self.fail(format!(
                    "the description builds, but its linear model {model:?} is invalid: {e}"
                ))
            }),
            None => Ok(()),
        }
    }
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
