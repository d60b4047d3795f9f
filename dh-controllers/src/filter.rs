//! Velocity filters: the velocity estimate from sampled, quantised positions.
//!
//! * [`LeastSquares6`] (eq 27, the paper's): the slope of the least-squares line through the
//!   last six samples,
//!
//!   ```text
//!   v(k) = (5 x(k) + 3 x(k-1) + x(k-2) - x(k-3) - 3 x(k-4) - 5 x(k-5)) / (35 T)
//!   ```
//!
//!   with `T` the sampling period of the position (1 ms in the paper). It is exact for a
//!   ramp and averages the encoder's quantisation noise over six samples, at the price of a
//!   delay of 2.5 samples.
//! * [`BackwardDifference`]: `v(k) = (x(k) - x(k-1)) / T`, no averaging, half a sample of
//!   delay.
//!
//! Both keep their history in fixed arrays: `update` does not allocate.
//!
//! ```
//! use dh_controllers::{LeastSquares6, VelocityFilter};
//! use dh_core::FilterContext;
//!
//! let ctx = FilterContext { sample_time: 1e-3, initial_position: 0.2 };
//! let mut f = LeastSquares6::new(&ctx).unwrap();
//! let mut v = 0.0;
//! for k in 1..=6 {
//!     v = f.update(0.2 + 0.1 * k as f64 * 1e-3); // 0.1 m/s
//! }
//! assert!((v - 0.1).abs() < 1e-9);
//! ```
//!
//! ## Reference
//! Linjama, Huova, Huhtala (2016), eq 27.

use dh_core::error::{check_finite, check_positive};
use dh_core::{FilterContext, Result, VelocityFilter, VelocityFilterConfig};

/// Checks the filter context; errors name `sample_time` / `initial_position`.
fn check_context(ctx: &FilterContext) -> Result<()> {
    check_positive("sample_time", ctx.sample_time)?;
    check_finite("initial_position", ctx.initial_position)
}

/// The description of a parameterless filter: the scenario file's
/// `[velocity_filter] type = "..."`, building the filter `$runtime::new(ctx)`.
macro_rules! filter_config {
    ($(#[$meta:meta])* $config:ident, $tag:literal, $runtime:ident) => {
        parameterless_config!(
            $(#[$meta])* $config: VelocityFilterConfig = $tag,
            |ctx: &FilterContext| -> Box<dyn VelocityFilter> { Ok(Box::new($runtime::new(ctx)?)) }
        );
    };
}

filter_config!(
    /// The six-point least-squares slope (eq 27), the paper's velocity filter. Builds a
    /// [`LeastSquares6`] for the sensor sampling period of the [`FilterContext`] (1 ms in the
    /// paper).
    ///
    /// ```toml
    /// type = "least_squares"
    /// ```
    LeastSquares6Config,
    "least_squares",
    LeastSquares6
);

/// The running six-point least-squares filter, built by [`LeastSquares6Config`].
#[derive(Debug, Clone, Copy)]
pub struct LeastSquares6 {
    /// The last six samples, `history[newest]` the most recent.
    history: [f64; 6],
    newest: usize,
    /// `1 / (35 T)`.
    scale: f64,
}

/// Weights of eq 27, newest sample first.
const LS6_WEIGHTS: [f64; 6] = [5.0, 3.0, 1.0, -1.0, -3.0, -5.0];

impl LeastSquares6 {
    /// The filter at rest at `ctx.initial_position`, validated.
    pub fn new(ctx: &FilterContext) -> Result<Self> {
        check_context(ctx)?;
        Ok(Self {
            history: [ctx.initial_position; 6],
            newest: 0,
            scale: 1.0 / (35.0 * ctx.sample_time),
        })
    }
}

impl VelocityFilter for LeastSquares6 {
    fn update(&mut self, position: f64) -> f64 {
        self.newest = (self.newest + 1) % 6;
        self.history[self.newest] = position;
        let mut sum = 0.0;
        for (age, w) in LS6_WEIGHTS.iter().enumerate() {
            sum += w * self.history[(self.newest + 6 - age) % 6];
        }
        sum * self.scale
    }
}

filter_config!(
    /// The backward difference `(x(k) - x(k-1)) / T`. Builds a [`BackwardDifference`].
    ///
    /// ```toml
    /// type = "backward_difference"
    /// ```
    BackwardDifferenceConfig,
    "backward_difference",
    BackwardDifference
);

/// The running backward difference, built by [`BackwardDifferenceConfig`].
#[derive(Debug, Clone, Copy)]
pub struct BackwardDifference {
    previous: f64,
    /// `1 / T`.
    scale: f64,
}

impl BackwardDifference {
    /// The filter at rest at `ctx.initial_position`, validated.
    pub fn new(ctx: &FilterContext) -> Result<Self> {
        check_context(ctx)?;
        Ok(Self {
            previous: ctx.initial_position,
            scale: 1.0 / ctx.sample_time,
        })
    }
}

impl VelocityFilter for BackwardDifference {
    fn update(&mut self, position: f64) -> f64 {
        let v = (position - self.previous) * self.scale;
        self.previous = position;
        v
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ctx(sample_time: f64, initial_position: f64) -> FilterContext {
        FilterContext {
            sample_time,
            initial_position,
        }
    }

    #[test]
    fn least_squares_is_exact_for_a_ramp_after_six_samples() {
        let (a, b, t) = (0.123, -0.37, 1e-3);
        let mut f = LeastSquares6::new(&ctx(t, 0.0)).unwrap();
        for k in 0..40 {
            let v = f.update(a + b * k as f64 * t);
            if k >= 5 {
                assert!((v - b).abs() < 1e-9, "k = {k}: {v}");
            }
        }
    }

    #[test]
    fn least_squares_starts_at_rest_and_averages_a_step() {
        let mut f = LeastSquares6::new(&ctx(1e-3, 0.2)).unwrap();
        assert_eq!(f.update(0.2), 0.0);
        // A one-count step of 10 um is spread over six samples: the estimate follows the
        // partial sums of the weights (5, 8, 9, 8, 5, 0) times step / (35 T).
        let mut f = LeastSquares6::new(&ctx(1e-3, 0.0)).unwrap();
        let vs: Vec<f64> = (0..8).map(|_| f.update(1e-5)).collect();
        let expected = [5.0, 8.0, 9.0, 8.0, 5.0, 0.0, 0.0, 0.0].map(|w| w * 1e-5 / 35e-3);
        for (v, e) in vs.iter().zip(expected) {
            assert!((v - e).abs() < 1e-12, "{vs:?}");
        }
    }

    #[test]
    fn backward_difference() {
        let mut f = BackwardDifferenceConfig {}.build(&ctx(2e-3, 0.1)).unwrap();
        assert!((f.update(0.1002) - 0.1).abs() < 1e-9);
        assert!((f.update(0.1002)).abs() < 1e-12);
    }

    #[test]
    fn rejects_bad_sample_time() {
        let e = LeastSquares6Config {}.build(&ctx(0.0, 0.0)).unwrap_err();
        assert_eq!(e.field(), Some("sample_time"));
        assert!(BackwardDifference::new(&ctx(f64::NAN, 0.0)).is_err());
        let e = LeastSquares6::new(&ctx(1e-3, f64::INFINITY)).unwrap_err();
        assert_eq!(e.field(), Some("initial_position"));
    }
}
