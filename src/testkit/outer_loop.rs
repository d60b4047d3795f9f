//! Conformance checks of outer loops ([`OuterLoopConfig`] and the [`OuterLoop`] it builds).
//!
//! Every check builds the loop from its description against `ctx` and calls
//! [`OuterLoop::force_reference`] once per input (measurements and motion reference, e.g.
//! from [`strategy::outer_loop_inputs`](super::strategy::outer_loop_inputs)).

use crate::core::{ControlContext, Measurements, OuterLoop, OuterLoopConfig, Reference};

type Input = (Measurements, Reference);

fn step(outer: &mut Box<dyn OuterLoop>, (m, r): &Input) -> f64 {
    outer.force_reference(m, r)
}

fn finite((m, r): &Input) -> bool {
    super::measurement_bits(m)
        .iter()
        .chain(&[r.value, r.rate, r.acceleration].map(f64::to_bits))
        .all(|&b| f64::from_bits(b).is_finite())
}

super::scalar::scalar_checks! {
    module: "outer_loop",
    config: OuterLoopConfig,
    context: ControlContext<'_>,
    input: Input,
    step: step,
    finite: finite,
    doc_inputs: "inputs",
    doc_outputs: "force references",
    doc_method: "force_reference",
    doc_finite: "Every force reference is finite for finite measurements and motion references.",
}
