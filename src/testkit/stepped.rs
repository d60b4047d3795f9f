//! The checks shared by the runtimes that are called once per input and keep state from
//! one input to the next (force controllers, outer loops, velocity filters): methods of a
//! [`Run`] of any description that [`Steps`], written once.

use std::fmt::Debug;

use super::{allocations_during, need_allocator, Conformance, ConformanceError, Run};

/// A runtime as the shared checks call it: once per input, giving what two runtimes with
/// the same history must agree on bit for bit.
pub(super) trait Stepped: Clone {
    /// One input.
    type Input: Debug;
    /// What one call gives.
    type Output;

    /// Calls the runtime once with `input`.
    fn step(&mut self, input: &Self::Input) -> Self::Output;

    /// `None` when what two runtimes gave for `input` is the same bit for bit, else what
    /// differs; `a` and `b` are each a runtime's name (e.g. "the first build") and output.
    fn mismatch(
        a: (&str, &Self::Output),
        b: (&str, &Self::Output),
        input: &Self::Input,
    ) -> Option<String>;
}

/// A runtime that turns each input into one number.
pub(super) trait Scalar: Stepped<Output = f64> {
    /// Whether every number of `input` is finite.
    fn input_finite(input: &Self::Input) -> bool;
}

/// [`Stepped::mismatch`] of a [`Scalar`].
pub(super) fn scalar_mismatch(
    (name_a, a): (&str, &f64),
    (name_b, b): (&str, &f64),
    input: &impl Debug,
) -> Option<String> {
    (a.to_bits() != b.to_bits())
        .then(|| format!("{name_a} gave {a:?}, {name_b} {b:?} (input {input:?})"))
}

/// A description whose runtime the shared checks step, built against an `X`.
pub(super) trait Steps<X> {
    /// What it builds.
    type Runtime: Stepped;

    /// Builds the runtime.
    fn runtime(&self, ctx: &X) -> crate::core::Result<Self::Runtime>;
}

type Input<C, X> = <<C as Steps<X>>::Runtime as Stepped>::Input;

impl<C: ?Sized + Steps<X>, X> Run<'_, C, X, Input<C, X>> {
    /// A build of the description, or the check's failure.
    pub(super) fn runtime(&self) -> Result<C::Runtime, ConformanceError> {
        self.built(self.config.runtime(self.ctx))
    }

    /// Steps `a` and `b` through `inputs` and fails at the first input where they differ;
    /// `offset` is the index of `inputs[0]` in the check's inputs.
    pub(super) fn same_outputs(
        &self,
        (name_a, a): (&str, &mut C::Runtime),
        (name_b, b): (&str, &mut C::Runtime),
        inputs: &[Input<C, X>],
        offset: usize,
    ) -> Conformance {
        for (k, input) in inputs.iter().enumerate() {
            let (ya, yb) = (a.step(input), b.step(input));
            if let Some(what) = C::Runtime::mismatch((name_a, &ya), (name_b, &yb), input) {
                return Err(self.fail(format!("input {}: {what}", k + offset)));
            }
        }
        Ok(())
    }

    /// Two builds give the same outputs, bit for bit.
    pub(super) fn deterministic(&self) -> Conformance {
        let (mut a, mut b) = (self.runtime()?, self.runtime()?);
        let (first, second) = (("the first build", &mut a), ("the second", &mut b));
        self.same_outputs(first, second, self.inputs, 0)
    }

    /// Stepping a clone (made after the first half of the inputs) through every input does
    /// not change what the original gives on the second half, compared with a second build
    /// with the same history.
    pub(super) fn clones_independent(&self) -> Conformance {
        let (mut original, mut reference) = (self.runtime()?, self.runtime()?);
        let half = self.inputs.len() / 2;
        for input in &self.inputs[..half] {
            original.step(input);
            reference.step(input);
        }
        let mut clone = original.clone();
        for input in self.inputs {
            clone.step(input);
        }
        self.same_outputs(
            ("the original, after its clone stepped,", &mut original),
            ("a build with the same history", &mut reference),
            &self.inputs[half..],
            half,
        )
    }

    /// No call allocates.
    pub(super) fn no_allocation(&self) -> Conformance {
        need_allocator(self.check)?;
        let mut runtime = self.runtime()?;
        for (k, input) in self.inputs.iter().enumerate() {
            let n = allocations_during(|| runtime.step(input));
            if n > 0 {
                return Err(self.fail(format!(
                    "input {k}: the call allocated ({})",
                    super::allocations(n)
                )));
            }
        }
        Ok(())
    }
}

impl<C: ?Sized + Steps<X>, X> Run<'_, C, X, Input<C, X>>
where
    C::Runtime: Scalar,
{
    /// Every output is finite while the inputs are; a non-finite input is refused as a
    /// misuse of the check.
    pub(super) fn finite_output(&self) -> Conformance {
        let mut runtime = self.runtime()?;
        for (k, input) in self.inputs.iter().enumerate() {
            if !C::Runtime::input_finite(input) {
                return Err(self.fail(format!("input {k} is not finite: {input:?}")));
            }
            let y = runtime.step(input);
            if !y.is_finite() {
                return Err(self.fail(format!(
                    "input {k}: the output is {y} for the finite input {input:?}"
                )));
            }
        }
        Ok(())
    }
}
