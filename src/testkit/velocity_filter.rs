//! Conformance checks of velocity filters ([`VelocityFilterConfig`] and the
//! [`VelocityFilter`] it builds).
//!
//! Every check builds the filter from its description against `ctx` and calls
//! [`VelocityFilter::update`] once per position sample (e.g. from
//! [`strategy::positions`](super::strategy::positions)).

use crate::core::{FilterContext, Result, VelocityFilter, VelocityFilterConfig};

use super::stepped::{scalar_mismatch, Scalar, Stepped, Steps};

super::checks! {
    "velocity_filter": VelocityFilterConfig, FilterContext, f64;
    /// [`deterministic`], [`clones_independent`] and [`finite_output`]: every check that
    /// needs nothing but the positions.
    fn conforms = [deterministic, clones_independent, finite_output];
    stepped: "estimates" for "positions", method "update";
    /// Every estimate is finite for finite positions.
    fn finite_output;
}

impl Steps<FilterContext> for dyn VelocityFilterConfig + '_ {
    type Runtime = Box<dyn VelocityFilter>;

    fn runtime(&self, ctx: &FilterContext) -> Result<Box<dyn VelocityFilter>> {
        self.build(ctx)
    }
}

impl Stepped for Box<dyn VelocityFilter> {
    type Input = f64;
    type Output = f64;

    fn step(&mut self, position: &f64) -> f64 {
        self.update(*position)
    }

    fn mismatch(a: (&str, &f64), b: (&str, &f64), position: &f64) -> Option<String> {
        scalar_mismatch(a, b, position)
    }
}

impl Scalar for Box<dyn VelocityFilter> {
    fn input_finite(position: &f64) -> bool {
        position.is_finite()
    }
}
