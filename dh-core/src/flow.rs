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

    /// [`unit_flow`](Self::unit_flow) (bit for bit) and its partial derivatives
    /// `(u, du/dp_x, du/dp_y)`, each port's derivative that of the smooth piece of the law
    /// holding the point: `d/dp dp^x = x dp^x / dp`, zero for a port whose pressure does
    /// not enter (choked, or below zero). The law is smooth, with one sign of curvature,
    /// between its [`kinks`](Self::kinks); at a kink the derivative given is that of one
    /// of the two pieces meeting there (infinite for `x < 1` at equal pressures).
    #[inline]
    pub fn unit_flow_with_slopes(&self, p_x: f64, p_y: f64) -> (f64, f64, f64) {
        let px = p_x.max(0.0);
        let py = p_y.max(0.0);
        let b = self.choke_ratio;
        // d/d(base) of base^x, from the value.
        let slope = |base: f64, value: f64| {
            if base > 0.0 {
                self.exponent * value / base
            } else if self.exponent == 1.0 {
                1.0
            } else {
                f64::INFINITY
            }
        };
        let (u, d_x, d_y) = if px >= py {
            if py > b * px {
                let base = px - py;
                let u = pow(base, self.exponent);
                let d = slope(base, u);
                (u, d, -d)
            } else {
                let base = (1.0 - b) * px;
                let u = pow(base, self.exponent);
                (u, (1.0 - b) * slope(base, u), 0.0)
            }
        } else if px > b * py {
            let base = py - px;
            let u = pow(base, self.exponent);
            let d = slope(base, u);
            (-u, d, -d)
        } else {
            let base = (1.0 - b) * py;
            let u = pow(base, self.exponent);
            (-u, 0.0, -(1.0 - b) * slope(base, u))
        };
        let d_x = if p_x < 0.0 { 0.0 } else { d_x };
        let d_y = if p_y < 0.0 { 0.0 } else { d_y };
        (u, d_x, d_y)
    }

    /// The pressures of one port at which the law, with the other port held at `fixed`,
    /// is not smooth: `[0, b q, q, q / b]` with `q = max(fixed, 0)` (the floor at zero,
    /// the choking boundary of reverse flow, equal pressures, the choking boundary of
    /// forward flow; the same for either port, the law being antisymmetric). `q / b` is
    /// infinite for `b = 0`. Between consecutive kinks the law is smooth in the varying
    /// port's pressure with one sign of curvature, whichever port varies: concave where the
    /// flow is positive (X to Y), convex where it is negative; constant where the varying
    /// port is below zero, or downstream of a choked flow.
    pub fn kinks(&self, fixed: f64) -> [f64; 4] {
        let q = fixed.max(0.0);
        let b = self.choke_ratio;
        let forward_choke = if b > 0.0 { q / b } else { f64::INFINITY };
        [0.0, b * q, q, forward_choke]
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
    fn slopes_are_those_of_the_law_between_its_kinks() {
        let classes = [
            FlowClass::PAPER,
            FlowClass {
                exponent: 0.5,
                choke_ratio: 0.0,
            },
            FlowClass {
                exponent: 1.0,
                choke_ratio: 0.5,
            },
        ];
        let mut p = 1.234e5;
        for c in classes {
            for fixed in [0.0, mpa(3.0), mpa(10.0)] {
                let kinks = c.kinks(fixed);
                for _ in 0..200 {
                    // A pseudo-random pressure in (-2, 40) MPa, away from the kinks.
                    p = (p * 7.77 + 3.3e6) % mpa(42.0);
                    let at = p - mpa(2.0);
                    if kinks.iter().any(|&z| (at - z).abs() < 1e3) {
                        continue;
                    }
                    let h = 1.0;
                    for varying_x in [true, false] {
                        let f = |q: f64| {
                            if varying_x {
                                c.unit_flow(q, fixed)
                            } else {
                                c.unit_flow(fixed, q)
                            }
                        };
                        let (u, d_x, d_y) = if varying_x {
                            c.unit_flow_with_slopes(at, fixed)
                        } else {
                            c.unit_flow_with_slopes(fixed, at)
                        };
                        assert_eq!(u.to_bits(), f(at).to_bits());
                        let d = if varying_x { d_x } else { d_y };
                        let fd = (f(at + h) - f(at - h)) / (2.0 * h);
                        assert!(
                            (fd - d).abs() <= 1e-6 * d.abs().max(1e-6),
                            "{c:?} fixed {fixed} at {at}: {d} vs {fd}"
                        );
                        // Concave where the flow is positive, convex where negative.
                        let second = f(at + 1e2) + f(at - 1e2) - 2.0 * u;
                        let tol = 1e-9 * u.abs().max(1.0);
                        assert!(
                            if u > 0.0 {
                                second <= tol
                            } else {
                                second >= -tol
                            },
                            "{c:?} fixed {fixed} at {at}: u {u}, second difference {second}"
                        );
                    }
                }
            }
        }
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
