//! Conformance checks of velocity filters ([`VelocityFilterConfig`] and the
//! [`VelocityFilter`] it builds).
//!
//! Every check builds the filter from its description against `ctx` and calls
//! [`VelocityFilter::update`] once per position sample (e.g. from
//! [`strategy::positions`](super::strategy::positions)).

use crate::core::{FilterContext, VelocityFilter, VelocityFilterConfig};

fn step(filter: &mut Box<dyn VelocityFilter>, position: &f64) -> f64 {
    filter.update(*position)
}

fn finite(position: &f64) -> bool {
    position.is_finite()
}

super::scalar::scalar_checks! {
    module: "velocity_filter",
    config: VelocityFilterConfig,
    context: FilterContext,
    input: f64,
    step: step,
    finite: finite,
    doc_inputs: "positions",
    doc_outputs: "estimates",
    doc_method: "update",
    doc_finite: "Every estimate is finite for finite positions.",
}
