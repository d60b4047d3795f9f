//! Friction models of the piston and its seals: [`PaperFriction`] (eq 25 of the reference),
//! [`ViscousFriction`] and [`NoFriction`], each a [`FrictionModel`] plug-in.
//!
//! The friction force opposes the motion and enters eq 1c as `- F_mu(v)`.
//!
//! ## Reference
//! Linjama, Huova, Huhtala (2016), eq 25.

use serde::{Deserialize, Serialize};

use dh_core::error::{check_non_negative, check_positive, Result};
use dh_core::FrictionModel;

/// The reference's friction model (eq 25), a smoothed Coulomb + Stribeck + viscous law:
///
/// ```text
/// F_mu(v) = tanh(smoothing_gain v) (coulomb_force + stribeck_force exp(-stribeck_decay v^2))
///           + viscous_coefficient v
/// ```
///
/// With the paper's numbers its slope at v = 0 is 20000 (280 + 70) + 100 = 7.0e6 N s/m,
/// which is what limits the integration step of an explicit integrator.
///
/// ```toml
/// type = "paper"
/// coulomb_force = 280.0
/// stribeck_force = 70.0
/// smoothing_gain = 20000.0
/// stribeck_decay = 10000.0
/// viscous_coefficient = 100.0
/// ```
///
/// Every field defaults to the paper's value, so `type = "paper"` alone is eq 25.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PaperFriction {
    /// Coulomb friction force (N), >= 0. Paper: 280.
    pub coulomb_force: f64,
    /// Additional static (Stribeck) friction force at v = 0 (N), >= 0. Paper: 70.
    pub stribeck_force: f64,
    /// Gain of the tanh that smooths the sign of v (s/m), > 0. Paper: 20000.
    pub smoothing_gain: f64,
    /// Decay of the Stribeck term, `exp(-stribeck_decay v^2)` (s^2/m^2), >= 0. Paper: 10000.
    pub stribeck_decay: f64,
    /// Viscous friction coefficient (N s/m), >= 0. Paper: 100.
    pub viscous_coefficient: f64,
}

impl PaperFriction {
    /// Eq 25 with the paper's numbers.
    pub fn paper() -> Self {
        Self {
            coulomb_force: 280.0,
            stribeck_force: 70.0,
            smoothing_gain: 20000.0,
            stribeck_decay: 10000.0,
            viscous_coefficient: 100.0,
        }
    }

    /// Slope dF/dv at v = 0 (N s/m): the stiffness an explicit integrator must resolve.
    pub fn slope_at_rest(&self) -> f64 {
        self.smoothing_gain * (self.coulomb_force + self.stribeck_force) + self.viscous_coefficient
    }
}

impl Default for PaperFriction {
    fn default() -> Self {
        Self::paper()
    }
}

#[typetag::serde(name = "paper")]
impl FrictionModel for PaperFriction {
    fn validate(&self) -> Result<()> {
        check_non_negative("coulomb_force", self.coulomb_force)?;
        check_non_negative("stribeck_force", self.stribeck_force)?;
        check_positive("smoothing_gain", self.smoothing_gain)?;
        check_non_negative("stribeck_decay", self.stribeck_decay)?;
        check_non_negative("viscous_coefficient", self.viscous_coefficient)
    }

    #[inline]
    fn force(&self, v: f64) -> f64 {
        (self.smoothing_gain * v).tanh()
            * (self.coulomb_force + self.stribeck_force * (-self.stribeck_decay * v * v).exp())
            + self.viscous_coefficient * v
    }
}

/// Linear viscous friction `F_mu = coefficient v`.
///
/// ```toml
/// type = "viscous"
/// coefficient = 100.0
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ViscousFriction {
    /// Viscous coefficient (N s/m), >= 0. Default 100, the viscous term of the paper's eq 25.
    pub coefficient: f64,
}

impl Default for ViscousFriction {
    fn default() -> Self {
        Self { coefficient: 100.0 }
    }
}

#[typetag::serde(name = "viscous")]
impl FrictionModel for ViscousFriction {
    fn validate(&self) -> Result<()> {
        check_non_negative("coefficient", self.coefficient)
    }

    #[inline]
    fn force(&self, v: f64) -> f64 {
        self.coefficient * v
    }
}

/// No friction at all (an idealised test plant).
///
/// ```toml
/// type = "none"
/// ```
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct NoFriction {}

#[typetag::serde(name = "none")]
impl FrictionModel for NoFriction {
    fn validate(&self) -> Result<()> {
        Ok(())
    }

    #[inline]
    fn force(&self, _v: f64) -> f64 {
        0.0
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use dh_core::Within;

    #[test]
    fn paper_values_and_shape() {
        let f = PaperFriction::default();
        assert_eq!(f.force(0.0), 0.0);
        // Odd in v, about 350 N just off rest, 280 + 100 v at speed.
        assert!((f.force(1e-3) + f.force(-1e-3)).abs() < 1e-12);
        let v: f64 = 0.2;
        let expected = (20000.0 * v).tanh() * (280.0 + 70.0 * (-10000.0 * v * v).exp()) + 100.0 * v;
        assert!((f.force(v) - expected).abs() < 1e-12);
        assert!((f.force(0.2) - 300.0).abs() < 1e-6);
        assert!((f.slope_at_rest() - 7.0001e6).abs() < 1.0);
        let h = 1e-9;
        let numeric = (f.force(h) - f.force(-h)) / (2.0 * h);
        assert!((numeric - f.slope_at_rest()).abs() / f.slope_at_rest() < 1e-6);
    }

    #[test]
    fn validation_names_the_field() {
        let error = |r: Result<()>| r.within("plant.friction").unwrap_err().to_string();
        let mut f = PaperFriction::paper();
        f.smoothing_gain = 0.0;
        let e = error(f.validate());
        assert!(e.contains("plant.friction.smoothing_gain"), "{e}");
        f = PaperFriction::paper();
        f.coulomb_force = f64::NAN;
        assert!(f.validate().within("p").is_err());
        let e = error(ViscousFriction { coefficient: -1.0 }.validate());
        assert!(e.contains("plant.friction.coefficient"), "{e}");
        assert!(NoFriction {}.validate().within("p").is_ok());
        assert_eq!(NoFriction {}.force(3.0), 0.0);
        assert_eq!(ViscousFriction::default().force(2.0), 200.0);
    }
}
