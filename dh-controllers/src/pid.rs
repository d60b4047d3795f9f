//! The modified PID of eq 24, the gains shared by the position loop of a simulation
//! ([`crate::PositionPidConfig`], which discretises it) and the linear robust analysis
//! ([`crate::linear`], which evaluates its frequency response).
//!
//! ```
//! use dh_controllers::ModifiedPid;
//!
//! let pid = ModifiedPid::paper();
//! assert!(pid.validate().is_ok());
//! let e = ModifiedPid { kd: 0.4, tau_d: 0.0, ..pid }.validate().unwrap_err();
//! assert_eq!(e.field(), Some("tau_d"));
//! ```
//!
//! ## Reference
//! Linjama, Huova, Huhtala (2016), eq 24 and Example 3.

use serde::{Deserialize, Serialize};

use dh_core::error::{check_non_negative, check_positive};
use dh_core::{DhError, Result};

/// The modified PID of the position loop (eq 24):
/// G_p(s) = Kp/(tau_p s + 1) + KI/s + KD s/(tau_D s + 1), acting on the position error
/// (m) and giving the velocity reference (m/s).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ModifiedPid {
    /// Proportional gain `Kp` (1/s). Paper (Example 3): 32 1/s.
    pub kp: f64,
    /// Lag of the proportional term `tau_p` (s), 0 for a pure P term. Paper: 15 ms.
    pub tau_p: f64,
    /// Integral gain `KI` (1/s^2). Paper: 120 1/s^2.
    pub ki: f64,
    /// Derivative gain `KD` (dimensionless). Paper: 0.4.
    pub kd: f64,
    /// Derivative filter time constant `tau_D` (s), > 0 when `kd != 0`. Paper: 2 ms.
    pub tau_d: f64,
}

impl ModifiedPid {
    /// Kp = 32 1/s, tau_p = 15 ms, KI = 120 1/s^2, KD = 0.4, tau_D = 2 ms (Example 3).
    pub fn paper() -> Self {
        Self {
            kp: 32.0,
            tau_p: 15e-3,
            ki: 120.0,
            kd: 0.4,
            tau_d: 2e-3,
        }
    }

    /// The same controller with `kp`, `ki` and `kd` multiplied by `factor` (time constants
    /// unchanged): the family the position loop's gain search scans.
    pub fn scaled(&self, factor: f64) -> Self {
        Self {
            kp: self.kp * factor,
            ki: self.ki * factor,
            kd: self.kd * factor,
            ..*self
        }
    }

    /// Checks the gains (finite, at least 0, not all zero) and the time constants (finite,
    /// at least 0; `tau_d` above 0 when `kd` is). The one rule for the position loop of a
    /// simulation and for the linear analysis.
    pub fn validate(&self) -> Result<()> {
        check_non_negative("kp", self.kp)?;
        check_non_negative("tau_p", self.tau_p)?;
        check_non_negative("ki", self.ki)?;
        check_non_negative("kd", self.kd)?;
        if self.kd > 0.0 {
            check_positive("tau_d", self.tau_d)?;
        } else {
            check_non_negative("tau_d", self.tau_d)?;
        }
        if self.kp == 0.0 && self.ki == 0.0 && self.kd == 0.0 {
            return Err(DhError::InvalidConfig {
                field: String::new(),
                reason: "at least one of kp, ki, kd must be > 0".into(),
            });
        }
        Ok(())
    }
}

impl Default for ModifiedPid {
    fn default() -> Self {
        Self::paper()
    }
}
