//! The chamber pressure dynamics that the model-based force controller leaves when its bulk
//! modulus estimate is wrong (eq 11-12 of Linjama, Huova, Huhtala 2016, section 2.4).
//!
//! If the controller reached its pressure reference exactly in its own model (bulk modulus
//! estimate `B_hat`), the true chamber (bulk modulus `B`) moves only the fraction
//! `B / B_hat` of the way, so the pressure error shrinks by the factor `1 - B / B_hat` per
//! controller sample (eq 11):
//!
//! ```text
//! p(k+1) = (1 - B/B_hat) p(k) + (B/B_hat) p_ref
//! ```
//!
//! This is stable for `B_hat > B/2`, and for `B_hat >= B` first order with the time
//! constant of eq 12, `tau = -Ts / ln(1 - B/B_hat)`. The derivation assumes that the
//! command acts over the whole sample; with the paper's valves (2.5 ms delay and a 1 ms
//! ramp inside a 4 ms sample) our simulations respond faster (see `docs/model.md`).

/// The factor `1 - B / B_hat` by which the pressure error is multiplied per controller
/// sample (eq 11), for the true bulk modulus `bulk_modulus` and the controller's estimate
/// `bulk_modulus_estimate` (both in Pa).
///
/// In (0, 1) for an estimate above the true value (a first-order decay), 0 for an exact
/// estimate (the reference is reached in one sample), in (-1, 0) for `B/2 < B_hat < B` (a
/// decaying alternation) and at most -1 for `B_hat <= B/2` (unstable).
///
/// ```
/// use dh_core::pressure_error_factor;
///
/// // The paper's lowest bulk modulus (700 MPa) under its estimate (1500 MPa).
/// assert!((pressure_error_factor(700e6, 1500e6) - 8.0 / 15.0).abs() < 1e-15);
/// // An estimate below half the true value: the error grows, alternating in sign.
/// assert!(pressure_error_factor(1200e6, 400e6) < -1.0);
/// ```
#[inline]
pub fn pressure_error_factor(bulk_modulus: f64, bulk_modulus_estimate: f64) -> f64 {
    1.0 - bulk_modulus / bulk_modulus_estimate
}

/// The time constant (s) of a chamber pressure following its reference under the
/// model-based force controller, eq 12: `tau = -Ts / ln(1 - B / B_hat)`, for the controller
/// sampling period `sample_time` (s), the true bulk modulus `bulk_modulus` and the
/// controller's estimate `bulk_modulus_estimate` (Pa).
///
/// `None` when the response is not first order (an estimate below the true value: the
/// error alternates in sign, see [`pressure_error_factor`]) or an argument is not finite
/// and positive. An exact estimate gives `Some(0.0)`.
///
/// The paper's examples: `Ts` = 4 ms, `B` = 700 MPa, `B_hat` = 1500 MPa gives 6.4 ms (the
/// largest `tau_A`, `tau_B` of its robust analysis, section 3.4); `Ts` = 10 ms and a true
/// bulk modulus half the estimate give 14.4 ms (section 2.5).
///
/// ```
/// use dh_core::pressure_time_constant;
///
/// let tau = pressure_time_constant(4e-3, 700e6, 1500e6).unwrap();
/// assert!((tau - 6.4e-3).abs() < 0.05e-3); // 6.36 ms; the paper rounds to 6.4 ms
/// let tau = pressure_time_constant(10e-3, 750e6, 1500e6).unwrap();
/// assert!((tau - 14.4e-3).abs() < 0.05e-3); // 14.43 ms
/// assert_eq!(pressure_time_constant(4e-3, 1500e6, 1500e6), Some(0.0));
/// assert_eq!(pressure_time_constant(4e-3, 1200e6, 1000e6), None);
/// ```
pub fn pressure_time_constant(
    sample_time: f64,
    bulk_modulus: f64,
    bulk_modulus_estimate: f64,
) -> Option<f64> {
    let valid = |v: f64| v.is_finite() && v > 0.0;
    if !(valid(sample_time) && valid(bulk_modulus) && valid(bulk_modulus_estimate)) {
        return None;
    }
    let factor = pressure_error_factor(bulk_modulus, bulk_modulus_estimate);
    if factor < 0.0 {
        return None;
    }
    if factor == 0.0 {
        return Some(0.0);
    }
    Some(-sample_time / factor.ln())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn time_constant_is_eq_12_and_decays_the_error_by_eq_11() {
        let (ts, b, b_hat) = (4e-3, 700e6, 1500e6);
        let tau = pressure_time_constant(ts, b, b_hat).unwrap();
        assert_eq!(tau, -ts / (1.0f64 - b / b_hat).ln());
        // After n samples of eq 11 the error is factor^n = exp(-n Ts / tau).
        let factor = pressure_error_factor(b, b_hat);
        let n = 7;
        let decayed = factor.powi(n);
        assert!((decayed - (-(n as f64) * ts / tau).exp()).abs() < 1e-12);
        // A larger estimate is slower.
        assert!(pressure_time_constant(ts, b, 2.0 * b_hat).unwrap() > tau);
    }

    #[test]
    fn rejects_what_is_not_first_order_or_not_physical() {
        assert_eq!(pressure_time_constant(4e-3, 1200e6, 1000e6), None);
        assert_eq!(pressure_time_constant(0.0, 700e6, 1500e6), None);
        assert_eq!(pressure_time_constant(4e-3, f64::NAN, 1500e6), None);
        assert_eq!(pressure_time_constant(4e-3, 700e6, -1.0), None);
        assert_eq!(pressure_time_constant(4e-3, 700e6, f64::INFINITY), None);
    }
}
