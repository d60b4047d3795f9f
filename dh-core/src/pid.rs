//! The modified PID of eq 24, the gains shared by the position loop of a simulation
//! (`dh_controllers::PositionPidConfig`, which discretises it), the linear robust analysis
//! (`dh_controllers::linear`, which evaluates its frequency response) and the linear model
//! an outer loop declares ([`crate::LinearOuterLoop`]). It lives here, beside the plug-in
//! traits, so that an outer loop of any crate can name it; `dh_controllers::ModifiedPid`
//! is the same type.
//!
//! ```
//! use dh_core::ModifiedPid;
//!
//! let pid = ModifiedPid::paper();
//! assert!(pid.validate().is_ok());
//! let e = ModifiedPid { kd: 0.4, tau_d: 0.0, ..pid }.validate().unwrap_err();
//! assert_eq!(e.field(), Some("tau_d"));
//! ```
//!
//! ## Reference
//! Linjama, Huova, Huhtala (2016), eq 24 and Example 3.

use nalgebra::Complex;
use serde::{Deserialize, Serialize};

use crate::error::{check_non_negative, check_positive, DhError, Result};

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
                field: "kp".to_owned(),
                reason: "at least one of kp, ki, kd must be > 0 (all three are 0)".into(),
            });
        }
        Ok(())
    }

    /// G_p(j omega) = Kp/(tau_p j omega + 1) + KI/(j omega) + KD j omega/(tau_D j omega + 1)
    /// (eq 24), (m/s) per m.
    pub fn response(&self, omega: f64) -> Complex<f64> {
        let s = Complex::new(0.0, omega);
        let mut g = self.kp / (s * self.tau_p + 1.0) + self.ki / s;
        if self.kd != 0.0 {
            g += s * self.kd / (s * self.tau_d + 1.0);
        }
        g
    }
}

impl Default for ModifiedPid {
    fn default() -> Self {
        Self::paper()
    }
}
