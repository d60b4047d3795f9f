//! Conformance checks of velocity filters ([`VelocityFilterConfig`] and the
//! [`VelocityFilter`] it builds).
//!
//! Every check builds the filter from its description against `ctx` and calls
//! [`VelocityFilter::update`] once per position sample (e.g. from
//! [`strategy::positions`](super::strategy::positions)).

use crate::core::{FilterContext, VelocityFilter, VelocityFilterConfig};

use super::{scalar, Conformance, ConformanceError};

fn builder<'a>(
    check: &'static str,
    config: &'a dyn VelocityFilterConfig,
    ctx: &'a FilterContext,
) -> impl Fn() -> Result<Box<dyn VelocityFilter>, ConformanceError> + 'a {
    move || {
        config.build(ctx).map_err(|e| {
            ConformanceError::new(check, format!("the description does not build: {e}"))
        })
    }
}

fn step(filter: &mut Box<dyn VelocityFilter>, position: &f64) -> f64 {
    filter.update(*position)
}

/// Two builds of the description give the same estimates for the same positions, bit for
/// bit.
pub fn deterministic(
    config: &dyn VelocityFilterConfig,
    ctx: &FilterContext,
    positions: &[f64],
) -> Conformance {
    const CHECK: &str = "velocity_filter::deterministic";
    scalar::deterministic(CHECK, builder(CHECK, config, ctx), step, positions)
}

/// Stepping a clone does not change the original (made after the first half of the
/// positions, the clone steps through all of them; the original then gives on the second
/// half what a second build with the same history gives, so this assumes
/// [`deterministic`]).
pub fn clones_independent(
    config: &dyn VelocityFilterConfig,
    ctx: &FilterContext,
    positions: &[f64],
) -> Conformance {
    const CHECK: &str = "velocity_filter::clones_independent";
    scalar::clones_independent(CHECK, builder(CHECK, config, ctx), step, positions)
}

/// No call of `update` allocates. Needs the counting allocator
/// ([`counting_allocator!`](crate::testkit::counting_allocator)).
pub fn no_allocation(
    config: &dyn VelocityFilterConfig,
    ctx: &FilterContext,
    positions: &[f64],
) -> Conformance {
    const CHECK: &str = "velocity_filter::no_allocation";
    scalar::no_allocation(CHECK, builder(CHECK, config, ctx), step, positions)
}

/// Every estimate is finite for finite positions.
pub fn finite_output(
    config: &dyn VelocityFilterConfig,
    ctx: &FilterContext,
    positions: &[f64],
) -> Conformance {
    const CHECK: &str = "velocity_filter::finite_output";
    let finite = |x: &f64| x.is_finite();
    scalar::finite_output(CHECK, builder(CHECK, config, ctx), step, finite, positions)
}

/// [`deterministic`], [`clones_independent`] and [`finite_output`]: every check that needs
/// nothing but the positions.
pub fn conforms(
    config: &dyn VelocityFilterConfig,
    ctx: &FilterContext,
    positions: &[f64],
) -> Conformance {
    deterministic(config, ctx, positions)?;
    clones_independent(config, ctx, positions)?;
    finite_output(config, ctx, positions)
}
