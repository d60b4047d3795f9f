//! The framework's error type.

use crate::geometry::Chamber;

/// Errors of the dh crates. Each variant names what is wrong and carries the value.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum DhError {
    /// A parameter is outside its valid range.
    #[error("invalid value for `{field}`: {} ({reason})", Number(*.value))]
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
    #[error("`{field}` would need {count} {what}, more than the limit of {limit}{advice}")]
    TooLarge {
        /// What would be tabulated.
        field: String,
        /// What is counted, in words (plural): "openings", "integration steps", ...
        what: String,
        /// What to do instead, starting with "; " (empty if nothing better can be said).
        advice: String,
        /// The number of entries it would need (saturating).
        count: u128,
        /// The largest number allowed.
        limit: u128,
    },
    /// A plant state became NaN or infinite during a simulation.
    #[error("non-finite {state} at t = {} s", Time(*.time))]
    NonFiniteState {
        /// Simulated time of the failure (s).
        time: f64,
        /// Which state (e.g. `position`, `velocity`).
        state: &'static str,
    },
    /// A state left the bounds of the model during a simulation (a pressure far above the
    /// supply, a position far beyond the stroke): the integration is unstable, or the
    /// inputs drive the model beyond its validity.
    #[error(
        "the {quantity} left its bounds at t = {} s: {} beyond the limit {} (an unstable \
         integration, or inputs beyond the model's validity, e.g. a load or friction force \
         far beyond what the cylinder can exert)",
        Time(*.time),
        Number(*.value),
        Number(*.limit)
    )]
    StateOutOfBounds {
        /// Simulated time of the failure (s).
        time: f64,
        /// Which state and its unit, e.g. `pressure in chamber A (Pa)`.
        quantity: &'static str,
        /// Its value.
        value: f64,
        /// The bound it crossed.
        limit: f64,
    },
    /// A chamber pressure became NaN or infinite during a simulation.
    #[error("non-finite pressure in chamber {chamber:?} at t = {} s", Time(*.time))]
    NonFinitePressure {
        /// Simulated time of the failure (s).
        time: f64,
        /// The chamber.
        chamber: Chamber,
    },
    /// A run was stopped from outside its plug-ins, e.g. because its trace could not be
    /// written ([`crate::TraceSink`]: a full disk).
    #[error("the run stopped at t = {} s: {reason}", Time(*.time))]
    Stopped {
        /// Simulated time at which it stopped (s).
        time: f64,
        /// Why.
        reason: String,
    },
}

impl DhError {
    /// Adds the place of the failing field: `prefix` becomes the first component of its
    /// dotted path, so each layer names only its own part (`n_cand` inside a controller
    /// becomes `controller.n_cand` once the scenario adds its prefix). An empty field
    /// becomes `prefix` itself. Errors that are not about a field are returned unchanged.
    ///
    /// ```
    /// use dh_core::error::{check_positive, DhError};
    /// let e = check_positive("mass", -1.0).unwrap_err().within("plant");
    /// assert!(e.to_string().contains("`plant.mass`"));
    /// ```
    #[must_use]
    pub fn within(mut self, prefix: &str) -> Self {
        if let Some(field) = self.field_mut() {
            *field = if field.is_empty() {
                prefix.to_owned()
            } else if field.starts_with('[') {
                format!("{prefix}{field}")
            } else {
                format!("{prefix}.{field}")
            };
        }
        self
    }

    /// The dotted path of the field the error is about, if it is about one.
    pub fn field(&self) -> Option<&str> {
        match self {
            DhError::InvalidParameter { field, .. }
            | DhError::InvalidConfig { field, .. }
            | DhError::TooLarge { field, .. } => Some(field),
            _ => None,
        }
    }

    fn field_mut(&mut self) -> Option<&mut String> {
        match self {
            DhError::InvalidParameter { field, .. }
            | DhError::InvalidConfig { field, .. }
            | DhError::TooLarge { field, .. } => Some(field),
            _ => None,
        }
    }

    /// Whether the error is about the input (a bad or too large parameter, fixable by the
    /// user) rather than about what happened while running (a state that became
    /// non-finite).
    pub fn is_input(&self) -> bool {
        self.field().is_some()
    }
}

/// Adds [`DhError::within`] to results, for `?` chains:
/// `self.friction.validate().within("friction")?`.
pub trait Within {
    /// Adds `prefix` to the field of the error, if any.
    #[must_use]
    fn within(self, prefix: &str) -> Self;
}

impl<T> Within for Result<T> {
    #[inline]
    fn within(self, prefix: &str) -> Self {
        self.map_err(|e| e.within(prefix))
    }
}

/// A number for messages: its plain text (`0.004`, `1200`), or its scientific text
/// (`1e308`, `2.5e-300`, `1e7`) where that is shorter by more than two characters; both
/// read back to the same `f64`, and a huge or tiny value never prints as hundreds of
/// digits (Rust's `{}` prints 1e308 as 309 of them). Non-finite numbers print as Rust does
/// (`NaN`, `inf`).
///
/// ```
/// use dh_core::error::Number;
/// assert_eq!(Number(1e308).to_string(), "1e308");
/// assert_eq!(Number(-2.5e-300).to_string(), "-2.5e-300");
/// assert_eq!(Number(0.004).to_string(), "0.004");
/// assert_eq!(Number(250.0).to_string(), "250");
/// assert_eq!(Number(1e7).to_string(), "1e7");
/// ```
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Number(pub f64);

impl std::fmt::Display for Number {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let x = self.0;
        if !x.is_finite() {
            return write!(f, "{x}");
        }
        let plain = format!("{x}");
        let sci = format!("{x:e}");
        f.write_str(if sci.len() + 2 < plain.len() {
            &sci
        } else {
            &plain
        })
    }
}

/// A simulated time in a message: [`Number`] of the time rounded to 12 significant digits,
/// so that the sums of integration steps read as the instants they stand for.
///
/// ```
/// use dh_core::error::Time;
/// assert_eq!(Time(0.6395000000000004).to_string(), "0.6395");
/// assert_eq!(Time(1.3).to_string(), "1.3");
/// assert_eq!(Time(2.5e-5).to_string(), "0.000025");
/// assert_eq!(Time(f64::NAN).to_string(), "NaN");
/// ```
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Time(pub f64);

impl std::fmt::Display for Time {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        Number(round_significant(self.0, 12)).fmt(f)
    }
}

/// `x` rounded to `digits` (at least 1) significant digits through its decimal text, so
/// that it prints as such: scaling by a power of ten and back can leave
/// `2.0000000000000009e304`. Non-finite values are returned as they are.
///
/// ```
/// use dh_core::error::{round_significant, Number};
/// assert_eq!(Number(round_significant(2.000_000_000_000_000_9e304, 3)).to_string(), "2e304");
/// assert_eq!(round_significant(0.001_234_56, 3), 0.001_23);
/// assert!(round_significant(f64::NAN, 3).is_nan());
/// ```
pub fn round_significant(x: f64, digits: usize) -> f64 {
    if !x.is_finite() {
        return x;
    }
    format!("{x:.*e}", digits.max(1) - 1).parse().unwrap_or(x)
}

/// Result with [`DhError`].
pub type Result<T, E = DhError> = std::result::Result<T, E>;

/// Checks that the count `value` of `field` is at least 1.
pub fn check_at_least_one(field: &str, value: usize) -> Result<()> {
    if value == 0 {
        return Err(DhError::InvalidParameter {
            field: field.to_owned(),
            value: 0.0,
            reason: "must be at least 1".to_owned(),
        });
    }
    Ok(())
}

/// Checks that `count` entries of `field` are at most `limit`: [`DhError::TooLarge`] if
/// not (the message calls them "entries").
pub fn check_at_most(field: &str, count: usize, limit: usize) -> Result<()> {
    check_at_most_of(field, "entries", count, limit)
}

/// [`check_at_most`] naming what is counted (`what`: "valves", "samples", ...).
pub fn check_at_most_of(field: &str, what: &str, count: usize, limit: usize) -> Result<()> {
    if count > limit {
        return Err(DhError::TooLarge {
            field: field.to_owned(),
            what: what.to_owned(),
            advice: String::new(),
            count: count as u128,
            limit: limit as u128,
        });
    }
    Ok(())
}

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
            reason: format!("must lie in [{}, {}{close}", Number(lo), Number(hi)),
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

    #[test]
    fn within_adds_the_place_layer_by_layer() {
        let e = check_positive("n_cand", 0.0)
            .within("controller")
            .unwrap_err();
        assert_eq!(e.field(), Some("controller.n_cand"));
        assert!(e.is_input());
        let e = check_positive("[3].size", 0.0)
            .within("pa")
            .within("valve")
            .unwrap_err();
        assert_eq!(e.field(), Some("valve.pa[3].size"));
        let e = DhError::InvalidConfig {
            field: String::new(),
            reason: "x".to_owned(),
        }
        .within("valve");
        assert_eq!(e.field(), Some("valve"));
        let run = DhError::NonFiniteState {
            time: 1.0,
            state: "position",
        };
        assert!(!run.is_input());
        assert_eq!(run.clone().within("plant"), run);
    }
}
