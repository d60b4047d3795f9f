//! Cylinder geometry and the chamber pressure equation shared by plants and controllers.
//!
//! The asymmetric cylinder of the reference paper (eq 1): chamber A on the piston side,
//! chamber B on the rod side, position `x` measured from the A-side end (x = 0: chamber A
//! smallest). Chamber volumes are `A_A x + V0A` and `A_B (x_max - x) + V0B`.
//!
//! ## Reference
//! M. Linjama, M. Huova, K. Huhtala (2016), Model-based force and position tracking control
//! of an asymmetric cylinder with a digital hydraulic valve, Int. J. Fluid Power 17(3).

use serde::{Deserialize, Serialize};

use crate::error::{check_positive, DhError, Number, Result};

/// One of the two cylinder chambers.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum Chamber {
    /// Piston-side chamber (area `A_A`), fed by path PA, drained by AT.
    A,
    /// Rod-side chamber (area `A_B`), fed by path PB, drained by BT.
    B,
}

/// Geometry of an asymmetric (single-rod) cylinder. SI units (m, m^3).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct CylinderGeometry {
    /// Piston diameter (m). Paper: 0.040.
    pub piston_diameter: f64,
    /// Rod diameter (m). Paper: 0.020.
    pub rod_diameter: f64,
    /// Stroke `x_max` (m). Paper: 0.5.
    pub stroke: f64,
    /// Dead volume of chamber A at x = 0, `V0A` (m^3). Paper: 0.001.
    pub dead_volume_a: f64,
    /// Dead volume of chamber B at x = x_max, `V0B` (m^3). Paper: 0.001.
    pub dead_volume_b: f64,
}

impl CylinderGeometry {
    /// The paper's cylinder: 40/20 mm, 0.5 m stroke, 1 l dead volumes.
    pub fn paper() -> Self {
        Self {
            piston_diameter: 0.040,
            rod_diameter: 0.020,
            stroke: 0.5,
            dead_volume_a: 0.001,
            dead_volume_b: 0.001,
        }
    }

    /// Checks every dimension; errors name the fields (`piston_diameter`).
    pub fn validate(&self) -> Result<()> {
        check_positive("piston_diameter", self.piston_diameter)?;
        check_positive("rod_diameter", self.rod_diameter)?;
        check_positive("stroke", self.stroke)?;
        check_positive("dead_volume_a", self.dead_volume_a)?;
        check_positive("dead_volume_b", self.dead_volume_b)?;
        if self.rod_diameter >= self.piston_diameter {
            return Err(DhError::InvalidParameter {
                field: "rod_diameter".to_owned(),
                value: self.rod_diameter,
                reason: format!(
                    "must be smaller than the piston diameter {}",
                    Number(self.piston_diameter)
                ),
            });
        }
        // Diameters whose squares overflow (1e300 m) or underflow make no area.
        for (field, value, what, area) in [
            (
                "piston_diameter",
                self.piston_diameter,
                "piston",
                self.area_a(),
            ),
            ("rod_diameter", self.rod_diameter, "annulus", self.area_b()),
        ] {
            if !(area.is_finite() && area > 0.0) {
                return Err(DhError::InvalidParameter {
                    field: field.to_owned(),
                    value,
                    reason: format!(
                        "the {what} area it gives, {} m^2, must be finite and > 0",
                        Number(area)
                    ),
                });
            }
        }
        if !(self.volume(Chamber::A, self.stroke).is_finite()
            && self.volume(Chamber::B, 0.0).is_finite())
        {
            return Err(DhError::InvalidParameter {
                field: "stroke".to_owned(),
                value: self.stroke,
                reason: "the chamber volumes it gives must be finite".to_owned(),
            });
        }
        Ok(())
    }

    /// Piston area `A_A` (m^2).
    pub fn area_a(&self) -> f64 {
        std::f64::consts::PI * 0.25 * self.piston_diameter * self.piston_diameter
    }

    /// Annulus area `A_B` (m^2).
    pub fn area_b(&self) -> f64 {
        std::f64::consts::PI
            * 0.25
            * (self.piston_diameter * self.piston_diameter - self.rod_diameter * self.rod_diameter)
    }

    /// Area of `chamber` (m^2).
    pub fn area(&self, chamber: Chamber) -> f64 {
        match chamber {
            Chamber::A => self.area_a(),
            Chamber::B => self.area_b(),
        }
    }

    /// Volume of `chamber` at position `x` (m^3).
    pub fn volume(&self, chamber: Chamber, x: f64) -> f64 {
        match chamber {
            Chamber::A => self.area_a() * x + self.dead_volume_a,
            Chamber::B => self.area_b() * (self.stroke - x) + self.dead_volume_b,
        }
    }

    /// Rate of change of the volume of `chamber` at velocity `v` (m^3/s): `A_A v` or `-A_B v`.
    pub fn volume_rate(&self, chamber: Chamber, v: f64) -> f64 {
        match chamber {
            Chamber::A => self.area_a() * v,
            Chamber::B => -self.area_b() * v,
        }
    }

    /// Hydraulic force `pA A_A - pB A_B` (N).
    pub fn force(&self, pressure_a: f64, pressure_b: f64) -> f64 {
        pressure_a * self.area_a() - pressure_b * self.area_b()
    }

    /// The chamber model of `chamber`, with areas computed once.
    pub fn chamber(&self, chamber: Chamber) -> ChamberModel {
        let area = self.area(chamber);
        match chamber {
            Chamber::A => ChamberModel {
                chamber,
                volume_at_zero: self.dead_volume_a,
                volume_slope: area,
            },
            Chamber::B => ChamberModel {
                chamber,
                volume_at_zero: self.dead_volume_b + area * self.stroke,
                volume_slope: -area,
            },
        }
    }
}

impl Default for CylinderGeometry {
    fn default() -> Self {
        Self::paper()
    }
}

/// One chamber as a linear volume `V(x) = V_0 + s x`, precomputed for hot loops.
///
/// The chamber pressure obeys eq 1: `dp/dt = B / V(x) * (Q_in - Q_out - s v)`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ChamberModel {
    /// Which chamber.
    pub chamber: Chamber,
    /// Volume at x = 0 (m^3).
    pub volume_at_zero: f64,
    /// dV/dx (m^2): `A_A` for A, `-A_B` for B.
    pub volume_slope: f64,
}

impl ChamberModel {
    /// Volume at position `x` (m^3).
    #[inline]
    pub fn volume(&self, x: f64) -> f64 {
        self.volume_at_zero + self.volume_slope * x
    }

    /// Pressure rate (Pa/s) for bulk modulus `bulk_modulus`, net inflow `net_flow` (m^3/s),
    /// position `x` and velocity `v`: eq 1a/1b.
    #[inline]
    pub fn pressure_rate(&self, bulk_modulus: f64, net_flow: f64, x: f64, v: f64) -> f64 {
        bulk_modulus / self.volume(x) * (net_flow - self.volume_slope * v)
    }
}

/// Pressure references (Pa) of chambers A and B for the force reference `force` (N), eq 6:
/// the force `pA_ref A_A - pB_ref A_B = F_ref` with equal pressure drops over the two
/// metering DFCUs, `pP - pA_ref = pB_ref - pT`:
///
/// ```text
/// pA_ref = ( F_ref + (pP + pT) A_B) / (A_A + A_B)
/// pB_ref = (-F_ref + (pP + pT) A_A) / (A_A + A_B)
/// ```
///
/// ```
/// let (a_a, a_b) = (1.2566e-3, 9.4248e-4);
/// let (pa, pb) = dh_core::pressure_references(1000.0, 10e6, 0.0, a_a, a_b);
/// assert!((pa * a_a - pb * a_b - 1000.0).abs() < 1e-6);
/// assert!(((10e6 - pa) - (pb - 0.0)).abs() < 1e-6);
/// ```
#[inline]
pub fn pressure_references(
    force: f64,
    supply_pressure: f64,
    tank_pressure: f64,
    area_a: f64,
    area_b: f64,
) -> (f64, f64) {
    let sum = supply_pressure + tank_pressure;
    let total = area_a + area_b;
    (
        (force + sum * area_b) / total,
        (-force + sum * area_a) / total,
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::error::Within;

    #[test]
    fn a_partial_table_takes_the_paper_values_for_the_rest() {
        let g: CylinderGeometry = toml::from_str("stroke = 0.6").unwrap();
        assert_eq!(
            g,
            CylinderGeometry {
                stroke: 0.6,
                ..CylinderGeometry::paper()
            }
        );
        let e = toml::from_str::<CylinderGeometry>("strok = 0.6").unwrap_err();
        assert!(e.to_string().contains("unknown field `strok`"), "{e}");
    }

    #[test]
    fn paper_areas() {
        let g = CylinderGeometry::paper();
        assert!((g.area_a() - 1.2566e-3).abs() < 1e-7);
        assert!((g.area_b() - 9.4248e-4).abs() < 1e-7);
        assert!((g.volume(Chamber::A, 0.2) - (1.2566e-3 * 0.2 + 1e-3)).abs() < 1e-7);
        assert!((g.volume(Chamber::B, 0.2) - (9.4248e-4 * 0.3 + 1e-3)).abs() < 1e-7);
        for ch in [Chamber::A, Chamber::B] {
            let m = g.chamber(ch);
            assert!((m.volume(0.3) - g.volume(ch, 0.3)).abs() < 1e-15);
            assert!((m.volume_slope * 0.7 - g.volume_rate(ch, 0.7)).abs() < 1e-15);
        }
    }

    #[test]
    fn rejects_bad_geometry() {
        let mut g = CylinderGeometry::paper();
        g.rod_diameter = 0.05;
        assert!(g
            .validate()
            .within("cylinder")
            .unwrap_err()
            .to_string()
            .contains("cylinder.rod_diameter"));
        g = CylinderGeometry::paper();
        g.stroke = 0.0;
        assert!(g.validate().within("cylinder").is_err());
    }
}
