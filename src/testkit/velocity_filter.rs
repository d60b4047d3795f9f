//! Conformance checks of velocity filters ([`VelocityFilterConfig`] and the
//! [`VelocityFilter`] it builds).
//!
//! Every check builds the filter from its description against `ctx` and calls
//! [`VelocityFilter::update`] once per position sample (e.g. from
//! [`strategy::positions`](super::strategy::positions)).

use crate::core::{FilterContext, Result, VelocityFilter, VelocityFilterConfig};

use super::stepped::{scalar_mismatch, Scalar, Stepped, Steps};
use super::{Conformance, Run};

super::checks! {
    "velocity_filter": VelocityFilterConfig, FilterContext, f64;
    /// [`deterministic`], [`clones_independent`], [`finite_output`] and
    /// [`starts_at_rest`]: every check that needs nothing but the positions.
    fn conforms = [deterministic, clones_independent, finite_output, starts_at_rest];
    stepped: "estimates" for "positions", method "update";
    /// Every estimate is finite for finite positions.
    fn finite_output;
    /// The filter starts at rest at `ctx.initial_position`, as
    /// [`VelocityFilterConfig::build`] promises: a fresh build fed that position
    /// [`REST_SAMPLES`] times estimates at most [`REST_SPEED`] each time, for
    /// `ctx.initial_position` and for the first of the check's positions (the inputs are
    /// used for nothing else).
    fn starts_at_rest;
}

/// Samples of an unmoving piston [`starts_at_rest`] feeds a filter: more than the window
/// of any filter that settles within a tenth of a second at 1 kHz.
pub const REST_SAMPLES: usize = 100;

/// The largest speed (m/s) [`starts_at_rest`] takes for rest: a micrometre a second,
/// a thousandth of what one micrometre of quantisation makes at 1 kHz, and far above the
/// rounding of any filter's arithmetic on equal positions.
pub const REST_SPEED: f64 = 1e-6;

impl Run<'_, dyn VelocityFilterConfig + '_, FilterContext, f64> {
    fn starts_at_rest(&self) -> Conformance {
        for x0 in [self.ctx.initial_position, self.inputs[0]] {
            let ctx = FilterContext {
                initial_position: x0,
                ..*self.ctx
            };
            let mut filter = self.built(self.config.build(&ctx))?;
            for k in 0..REST_SAMPLES {
                let v = filter.update(x0);
                // Also true for NaN, which is no rest.
                if v.is_nan() || v.abs() > REST_SPEED {
                    return Err(self.fail(format!(
                        "built at rest at {x0:?} m and fed that position, sample {k} \
                         estimates {v:?} m/s (at most {REST_SPEED:e} m/s is rest)"
                    )));
                }
            }
        }
        Ok(())
    }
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
