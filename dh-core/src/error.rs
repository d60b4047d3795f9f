//! The framework's error type.

use crate::geometry::Chamber;

/// Errors of the dh crates. Each variant names what is wrong and carries the value.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum DhError {
    /// A parameter is outside its valid range.
    #[error("invalid value for `{field}`: {value} ({reason})")]
    InvalidParameter {
        /// Dotted path of the field, e.g. `plant.mass`.
        field: String,
        /// The offending value.
        value: f64,
        /// What the value must satisfy.
        reason: String,
    },
    /// A configuration is inconsistent in a way that is not one number.
    #[error("invalid configuration `{field}`: {reason}")]
    InvalidConfig {
        /// Dotted path of the field.
        field: String,
        /// What is wrong.
        reason: String,
    },
    /// A table of openings or candidates would be too large to build.
    #[error("`{field}` would need {count} entries, more than the limit of {limit}")]
    TooLarge {
        /// What would be tabulated.
        field: String,
        /// The number of entries it would need (saturating).
        count: u128,
        /// The largest number allowed.
        limit: u128,
    },
    /// A plant state became NaN or infinite during a simulation.
    #[error("non-finite {state} at t = {time} s")]
    NonFiniteState {
        /// Simulated time of the failure (s).
        time: f64,
        /// Which state (e.g. `position`, `velocity`).
        state: &'static str,
    },
    /// A chamber pressure became NaN or infinite during a simulation.
    #[error("non-finite pressure in chamber {chamber:?} at t = {time} s")]
    NonFinitePressure {
        /// Simulated time of the failure (s).
        time: f64,
        /// The chamber.
        chamber: Chamber,
    },
    /// A plug-in was used before its `prepare` step.
    #[error("`{0}` was used before it was prepared")]
    NotPrepared(&'static str),
}

/// Result with [`DhError`].
pub type Result<T, E = DhError> = std::result::Result<T, E>;

/// Checks that `value` is finite and strictly positive.
pub fn check_positive(field: &str, value: f64) -> Result<()> {
    if value.is_finite() && value > 0.0 {
        Ok(())
    } else {
        Err(DhError::InvalidParameter {
            field: field.to_owned(),
            value,
            reason: "must be finite and > 0".to_owned(),
        })
    }
}

/// Checks that `value` is finite and not negative.
pub fn check_non_negative(field: &str, value: f64) -> Result<()> {
    if value.is_finite() && value >= 0.0 {
        Ok(())
    } else {
        Err(DhError::InvalidParameter {
            field: field.to_owned(),
            value,
            reason: "must be finite and >= 0".to_owned(),
        })
    }
}

/// Checks that `value` is finite.
pub fn check_finite(field: &str, value: f64) -> Result<()> {
    if value.is_finite() {
        Ok(())
    } else {
        Err(DhError::InvalidParameter {
            field: field.to_owned(),
            value,
            reason: "must be finite".to_owned(),
        })
    }
}

/// Checks that `value` lies in the half-open range `[lo, hi)`.
pub fn check_range(field: &str, value: f64, lo: f64, hi: f64, inclusive_hi: bool) -> Result<()> {
    let ok = value.is_finite() && value >= lo && (value < hi || (inclusive_hi && value == hi));
    if ok {
        Ok(())
    } else {
        let close = if inclusive_hi { ']' } else { ')' };
        Err(DhError::InvalidParameter {
            field: field.to_owned(),
            value,
            reason: format!("must lie in [{lo}, {hi}{close}"),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn checks_name_the_field() {
        let e = check_positive("plant.mass", -1.0).unwrap_err();
        assert!(e.to_string().contains("plant.mass"));
        assert!(e.to_string().contains("-1"));
        assert!(check_positive("x", f64::NAN).is_err());
        assert!(check_non_negative("x", 0.0).is_ok());
        assert!(check_range("b", 1.0, 0.0, 1.0, false).is_err());
        assert!(check_range("x", 1.0, 0.0, 1.0, true).is_ok());
        assert!(check_finite("x", f64::INFINITY).is_err());
    }
}
