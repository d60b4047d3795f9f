//! External loads on the piston rod: [`ConstantLoad`] and [`SpringLoad`], each a
//! [`LoadModel`] plug-in.
//!
//! A positive load force opposes extension (it pushes the piston toward x = 0) and enters
//! eq 1c as `- F_load`. The paper's load is zero.

use serde::{Deserialize, Serialize};

use dh_core::error::{check_finite, check_non_negative, Result};
use dh_core::LoadModel;

/// A constant force (N). The default, zero, is the paper's load.
///
/// ```toml
/// type = "constant"
/// force = 0.0
/// ```
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ConstantLoad {
    /// Load force (N), positive opposing extension. Paper: 0.
    pub force: f64,
}

#[typetag::serde(name = "constant")]
impl LoadModel for ConstantLoad {
    fn validate(&self) -> Result<()> {
        check_finite("force", self.force)
    }

    #[inline]
    fn force(&self, _t: f64, _x: f64, _v: f64) -> f64 {
        self.force
    }

    fn constant_force(&self) -> Option<f64> {
        Some(self.force)
    }
}

/// A linear spring on the rod: `F_load = stiffness (x - rest_position)`, so it pushes the
/// piston back toward `rest_position`.
///
/// ```toml
/// type = "spring"
/// stiffness = 1.0e5
/// rest_position = 0.2
/// ```
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SpringLoad {
    /// Spring rate (N/m), >= 0. Typical: 1e4 ... 1e6. Default 0.
    pub stiffness: f64,
    /// Position at which the spring force is zero (m), finite. Default 0.
    pub rest_position: f64,
}

#[typetag::serde(name = "spring")]
impl LoadModel for SpringLoad {
    fn validate(&self) -> Result<()> {
        check_non_negative("stiffness", self.stiffness)?;
        check_finite("rest_position", self.rest_position)
    }

    #[inline]
    fn force(&self, _t: f64, x: f64, _v: f64) -> f64 {
        self.stiffness * (x - self.rest_position)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use dh_core::Within;

    #[test]
    fn forces_and_validation() {
        assert_eq!(ConstantLoad::default().force(1.0, 0.2, 0.1), 0.0);
        assert_eq!(ConstantLoad { force: 5.0 }.force(0.0, 0.0, 0.0), 5.0);
        let s = SpringLoad {
            stiffness: 1e5,
            rest_position: 0.2,
        };
        assert!((s.force(0.0, 0.3, 0.0) - 1e4).abs() < 1e-9);
        let e = ConstantLoad { force: f64::NAN }
            .validate()
            .within("plant.load")
            .unwrap_err()
            .to_string();
        assert!(e.contains("plant.load.force"), "{e}");
        let e = SpringLoad {
            stiffness: -1.0,
            rest_position: 0.0,
        }
        .validate()
        .within("plant.load")
        .unwrap_err()
        .to_string();
        assert!(e.contains("plant.load.stiffness"), "{e}");
    }
}
