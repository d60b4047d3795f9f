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
//!
//! let mut f = LeastSquares6::default();
//! f.prepare(1e-3, 0.2).unwrap();
//! let mut v = 0.0;
//! for k in 1..=6 {
//!     v = f.update(0.2 + 0.1 * k as f64 * 1e-3); // 0.1 m/s
//! }
//! assert!((v - 0.1).abs() < 1e-9);
//! ```
//!
//! ## Reference
//! Linjama, Huova, Huhtala (2016), eq 27.

use serde::{Deserialize, Serialize};

use dh_core::error::{check_finite, check_positive};
use dh_core::{Result, VelocityFilter};

/// The six-point least-squares slope (eq 27), the paper's velocity filter.
///
/// The sampling period `T` is the one given to
/// [`prepare`](VelocityFilter::prepare) (the sensor sampling period, 1 ms in the paper).
/// Before `prepare` every estimate is zero.
///
/// ```toml
/// type = "least_squares"
/// ```
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LeastSquares6 {
    #[serde(skip)]
    state: LeastSquaresState,
}

#[derive(Debug, Clone, Copy, Default)]
struct LeastSquaresState {
    /// The last six samples, `history[newest]` the most recent.
    history: [f64; 6],
    newest: usize,
    /// `1 / (35 T)`; zero before `prepare`.
    scale: f64,
}

/// Weights of eq 27, newest sample first.
const LS6_WEIGHTS: [f64; 6] = [5.0, 3.0, 1.0, -1.0, -3.0, -5.0];

#[typetag::serde(name = "least_squares")]
impl VelocityFilter for LeastSquares6 {
    fn prepare(&mut self, sample_time: f64, initial_position: f64) -> Result<()> {
        check_positive("velocity_filter.sample_time", sample_time)?;
        check_finite("velocity_filter.initial_position", initial_position)?;
        self.state = LeastSquaresState {
            history: [initial_position; 6],
            newest: 0,
            scale: 1.0 / (35.0 * sample_time),
        };
        Ok(())
    }

    fn update(&mut self, position: f64) -> f64 {
        let s = &mut self.state;
        s.newest = (s.newest + 1) % 6;
        s.history[s.newest] = position;
        let mut sum = 0.0;
        for (age, w) in LS6_WEIGHTS.iter().enumerate() {
            sum += w * s.history[(s.newest + 6 - age) % 6];
        }
        sum * s.scale
    }
}

/// The backward difference `(x(k) - x(k-1)) / T`. Before `prepare` every estimate is zero.
///
/// ```toml
/// type = "backward_difference"
/// ```
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BackwardDifference {
    #[serde(skip)]
    state: BackwardState,
}

#[derive(Debug, Clone, Copy, Default)]
struct BackwardState {
    previous: f64,
    /// `1 / T`; zero before `prepare`.
    scale: f64,
}

#[typetag::serde(name = "backward_difference")]
impl VelocityFilter for BackwardDifference {
    fn prepare(&mut self, sample_time: f64, initial_position: f64) -> Result<()> {
        check_positive("velocity_filter.sample_time", sample_time)?;
        check_finite("velocity_filter.initial_position", initial_position)?;
        self.state = BackwardState {
            previous: initial_position,
            scale: 1.0 / sample_time,
        };
        Ok(())
    }

    fn update(&mut self, position: f64) -> f64 {
        let v = (position - self.state.previous) * self.state.scale;
        self.state.previous = position;
        v
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn least_squares_is_exact_for_a_ramp_after_six_samples() {
        let (a, b, t) = (0.123, -0.37, 1e-3);
        let mut f = LeastSquares6::default();
        f.prepare(t, 0.0).unwrap();
        for k in 0..40 {
            let v = f.update(a + b * k as f64 * t);
            if k >= 5 {
                assert!((v - b).abs() < 1e-9, "k = {k}: {v}");
            }
        }
    }

    #[test]
    fn least_squares_starts_at_rest_and_averages_a_step() {
        let mut f = LeastSquares6::default();
        f.prepare(1e-3, 0.2).unwrap();
        assert_eq!(f.update(0.2), 0.0);
        // A one-count step of 10 um is spread over six samples: the estimate follows the
        // partial sums of the weights (5, 8, 9, 8, 5, 0) times step / (35 T).
        let mut f = LeastSquares6::default();
        f.prepare(1e-3, 0.0).unwrap();
        let vs: Vec<f64> = (0..8).map(|_| f.update(1e-5)).collect();
        let expected = [5.0, 8.0, 9.0, 8.0, 5.0, 0.0, 0.0, 0.0].map(|w| w * 1e-5 / 35e-3);
        for (v, e) in vs.iter().zip(expected) {
            assert!((v - e).abs() < 1e-12, "{vs:?}");
        }
    }

    #[test]
    fn backward_difference() {
        let mut f = BackwardDifference::default();
        assert_eq!(f.update(1.0), 0.0);
        f.prepare(2e-3, 0.1).unwrap();
        assert!((f.update(0.1002) - 0.1).abs() < 1e-9);
        assert!((f.update(0.1002)).abs() < 1e-12);
    }

    #[test]
    fn rejects_bad_sample_time() {
        let e = LeastSquares6::default().prepare(0.0, 0.0).unwrap_err();
        assert!(e.to_string().contains("velocity_filter.sample_time"));
        assert!(BackwardDifference::default()
            .prepare(f64::NAN, 0.0)
            .is_err());
        assert!(LeastSquares6::default()
            .prepare(1e-3, f64::INFINITY)
            .is_err());
    }

    #[test]
    fn before_prepare_estimates_zero() {
        let mut f = LeastSquares6::default();
        assert_eq!(f.update(3.0), 0.0);
    }
}
