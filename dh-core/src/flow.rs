//! The orifice flow law of the on/off valves (eq 2): a generalised turbulent orifice with
//! cavitation choking.
//!
//! For a valve of coefficient `K`, exponent `x` and choking ratio `b` between ports X and Y:
//!
//! ```text
//! pX >= pY:  Q =  K (pX - pY)^x        if pY >  b pX,   else  K ((1 - b) pX)^x   (choked)
//! pY >  pX:  Q = -K (pY - pX)^x        if pX >  b pY,   else -K ((1 - b) pY)^x   (choked)
//! ```
//!
//! The law is zero at equal pressures, antisymmetric in (pX, pY), non-decreasing in pX and
//! continuous at the choking boundary. Pressures below zero are treated as zero (a chamber
//! cannot pull oil below cavitation), so the law never takes a fractional power of a
//! negative number.
//!
//! ## Reference
//! Linjama, Huova, Huhtala (2016), eq 2.

use serde::{Deserialize, Serialize};

use crate::error::{check_range, Result};

/// The exponent and choking ratio shared by a class of valves. Flows of valves of one class
/// differ only by their coefficient `K`, so a search evaluates the law once per class.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FlowClass {
    /// Flow exponent `x` in (0, 1]. Paper: 0.53.
    pub exponent: f64,
    /// Choking ratio `b` in [0, 1). Paper: 0.3.
    pub choke_ratio: f64,
}

impl FlowClass {
    /// The paper's miniature valves: x = 0.53, b = 0.3.
    pub const PAPER: FlowClass = FlowClass {
        exponent: 0.53,
        choke_ratio: 0.3,
    };

    /// Checks `exponent` in (0, 1] and `choke_ratio` in [0, 1).
    pub fn validate(&self) -> Result<()> {
        if self.exponent.is_nan() || self.exponent <= 0.0 || self.exponent > 1.0 {
            return Err(crate::DhError::InvalidParameter {
                field: "exponent".to_owned(),
                value: self.exponent,
                reason: "must lie in (0, 1]".to_owned(),
            });
        }
        check_range("choke_ratio", self.choke_ratio, 0.0, 1.0, false)
    }

    /// Flow of a unit-coefficient valve (K = 1) from port X at `p_x` to port Y at `p_y`
    /// (positive from X to Y). Multiply by `K` for the valve's flow in m^3/s.
    #[inline]
    pub fn unit_flow(&self, p_x: f64, p_y: f64) -> f64 {
        let px = p_x.max(0.0);
        let py = p_y.max(0.0);
        if px >= py {
            let dp = if py > self.choke_ratio * px {
                px - py
            } else {
                (1.0 - self.choke_ratio) * px
            };
            pow(dp, self.exponent)
        } else {
            let dp = if px > self.choke_ratio * py {
                py - px
            } else {
                (1.0 - self.choke_ratio) * py
            };
            -pow(dp, self.exponent)
        }
    }

    /// Coefficient `K` of a valve of this class that passes `flow` (m^3/s) at the unchoked
    /// pressure difference `pressure_drop` (Pa): `K = Q / dp^x`.
    pub fn coefficient_for(&self, flow: f64, pressure_drop: f64) -> f64 {
        flow / pressure_drop.powf(self.exponent)
    }
}

#[inline]
fn pow(base: f64, exponent: f64) -> f64 {
    if base <= 0.0 {
        0.0
    } else if exponent == 0.5 {
        base.sqrt()
    } else if exponent == 1.0 {
        base
    } else {
        base.powf(exponent)
    }
}

/// Flow (m^3/s) of one valve of coefficient `k` and class `class` from X to Y.
#[inline]
pub fn orifice_flow(k: f64, class: &FlowClass, p_x: f64, p_y: f64) -> f64 {
    k * class.unit_flow(p_x, p_y)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::error::Within;
    use crate::units::{lpm, mpa};

    #[test]
    fn paper_valve_passes_nominal_flow() {
        let c = FlowClass::PAPER;
        let k = c.coefficient_for(lpm(1.3), mpa(3.5));
        // Unchoked at 10 -> 6.5 MPa (6.5 > 0.3 * 10).
        let q = orifice_flow(k, &c, mpa(10.0), mpa(6.5));
        assert!((q - lpm(1.3)).abs() < 1e-12, "{q}");
    }

    #[test]
    fn choking_is_continuous_and_tank_flow_is_choked() {
        let c = FlowClass::PAPER;
        let px = mpa(5.0);
        let at = c.choke_ratio * px;
        let below = c.unit_flow(px, at * (1.0 - 1e-12));
        let above = c.unit_flow(px, at * (1.0 + 1e-12));
        assert!((below - above).abs() / below < 1e-9);
        let to_tank = c.unit_flow(px, 0.0);
        assert!((to_tank - (0.7 * px).powf(0.53)).abs() < 1e-9);
    }

    #[test]
    fn negative_pressures_are_safe() {
        let c = FlowClass::PAPER;
        assert!(c.unit_flow(-1e5, -2e5).is_finite());
        assert_eq!(c.unit_flow(-1e5, -2e5), 0.0);
        assert!(c.unit_flow(mpa(10.0), -1e6) > 0.0);
    }

    #[test]
    fn validates_class() {
        assert!(FlowClass {
            exponent: 0.0,
            choke_ratio: 0.3
        }
        .validate()
        .within("v")
        .is_err());
        assert!(FlowClass {
            exponent: 1.2,
            choke_ratio: 0.3
        }
        .validate()
        .within("v")
        .is_err());
        assert!(FlowClass {
            exponent: 0.5,
            choke_ratio: 1.0
        }
        .validate()
        .within("v")
        .is_err());
        assert!(FlowClass {
            exponent: 1.0,
            choke_ratio: 0.0
        }
        .validate()
        .within("v")
        .is_ok());
    }
}
