//! Frequency responses with exact delays (eq 13-16, 20-24).
//!
//! Every function evaluates a transfer function at `s = j omega` (omega in rad/s); delays
//! are the exact `e^{-j omega d}`, never a Pade approximation. The PID's of eq 24 is
//! [`ModifiedPid::response`](crate::ModifiedPid::response), defined with the type in
//! dh-core.

use nalgebra::Complex;
use serde::{Deserialize, Serialize};

use super::config::NominalModel;

/// `e^{-j omega d}`: the exact frequency response of a delay `d` (s) at `omega` (rad/s).
/// Its magnitude is 1 for every real `omega` and `d`.
pub fn delay_response(omega: f64, delay: f64) -> Complex<f64> {
    Complex::from_polar(1.0, -omega * delay)
}

/// The force dynamics G_F of the model-based force controller (eq 13), with its areas.
///
/// G_F(s) = (c s + 1) / ((tau_A s + 1)(tau_B s + 1)), c = (tau_B A_A + tau_A A_B)/(A_A + A_B),
/// which equals `alpha / (tau_A s + 1) + beta / (tau_B s + 1)` with
/// `alpha = A_A/(A_A + A_B)`, `beta = A_B/(A_A + A_B)`: the two chamber pressures follow
/// their references through first-order lags and the force is their area-weighted sum.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ForceDynamics {
    /// Time constant of chamber A's pressure `tau_A` (s), >= 0.
    pub tau_a: f64,
    /// Time constant of chamber B's pressure `tau_B` (s), >= 0.
    pub tau_b: f64,
    /// Piston area `A_A` (m^2).
    pub area_a: f64,
    /// Annulus area `A_B` (m^2).
    pub area_b: f64,
}

impl ForceDynamics {
    /// The weights `(alpha, beta) = (A_A, A_B) / (A_A + A_B)` of the two pressure lags.
    pub fn weights(&self) -> (f64, f64) {
        let sum = self.area_a + self.area_b;
        (self.area_a / sum, self.area_b / sum)
    }

    /// The numerator time constant `c = (tau_B A_A + tau_A A_B)/(A_A + A_B)` (s).
    pub fn zero_time_constant(&self) -> f64 {
        let (alpha, beta) = self.weights();
        alpha * self.tau_b + beta * self.tau_a
    }

    /// G_F(j omega). G_F(0) = 1.
    pub fn response(&self, omega: f64) -> Complex<f64> {
        let s = Complex::new(0.0, omega);
        let num = s * self.zero_time_constant() + 1.0;
        num / ((s * self.tau_a + 1.0) * (s * self.tau_b + 1.0))
    }
}

/// One plant of the uncertainty grid: the true model G_T (eq 15).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PlantParams {
    /// Load mass `m` (kg).
    pub mass: f64,
    /// Pressure time constant of chamber A `tau_A` (s).
    pub tau_a: f64,
    /// Pressure time constant of chamber B `tau_B` (s).
    pub tau_b: f64,
    /// Delay `d` (s).
    pub delay: f64,
}

impl PlantParams {
    /// This plant's force dynamics with the cylinder areas `area_a`, `area_b` (m^2).
    pub fn force_dynamics(&self, area_a: f64, area_b: f64) -> ForceDynamics {
        ForceDynamics {
            tau_a: self.tau_a,
            tau_b: self.tau_b,
            area_a,
            area_b,
        }
    }

    /// G_T(j omega) = G_F(j omega) e^{-j omega d} / (m j omega) (eq 15), velocity (m/s) per
    /// force reference (N).
    pub fn response(&self, omega: f64, area_a: f64, area_b: f64) -> Complex<f64> {
        self.force_dynamics(area_a, area_b).response(omega) * delay_response(omega, self.delay)
            / Complex::new(0.0, self.mass * omega)
    }
}

impl NominalModel {
    /// G_N(j omega) = e^{-j omega d_min} / (m_min j omega) (eq 14).
    pub fn response(&self, omega: f64) -> Complex<f64> {
        delay_response(omega, self.delay) / Complex::new(0.0, self.mass * omega)
    }
}

/// The velocity controller G_V = K_Pvel (eq 20), N s/m: a real constant at every frequency.
pub fn velocity_controller_response(k_pvel: f64) -> Complex<f64> {
    Complex::new(k_pvel, 0.0)
}

/// The position-loop plant of eq 21-22: G G_V / (s (1 + G G_V)) at `omega`, from the
/// velocity plant's response `g` (G_N for eq 21, G_T for eq 22) and the velocity gain
/// `k_pvel` (N s/m). Position (m) per velocity reference (m/s).
pub fn position_plant_response(g: Complex<f64>, k_pvel: f64, omega: f64) -> Complex<f64> {
    let l = g * k_pvel;
    l / (Complex::new(0.0, omega) * (l + 1.0))
}

/// The multiplicative error (G_T - G_N)/G_N (eq 16 and 23).
pub fn multiplicative_error(g_true: Complex<f64>, g_nominal: Complex<f64>) -> Complex<f64> {
    (g_true - g_nominal) / g_nominal
}

/// |(1 + L)/L| for the loop gain `L = G C`: the left side of eq 17 and 19. Infinite for
/// `L = 0`.
pub fn inverse_complementary_magnitude(loop_gain: Complex<f64>) -> f64 {
    let n = loop_gain.norm();
    if n == 0.0 {
        f64::INFINITY
    } else {
        (loop_gain + 1.0).norm() / n
    }
}

/// Delta(j omega) (eq 16) of `plant` against `nominal`, with the cylinder areas.
pub fn delta(
    omega: f64,
    plant: &PlantParams,
    nominal: &NominalModel,
    area_a: f64,
    area_b: f64,
) -> Complex<f64> {
    // (G_T - G_N)/G_N = (m_min/m) G_F e^{-j w (d - d_min)} - 1, written so for accuracy.
    plant.force_dynamics(area_a, area_b).response(omega)
        * delay_response(omega, plant.delay - nominal.delay)
        * (nominal.mass / plant.mass)
        - 1.0
}

/// Delta_pos(j omega) (eq 23) of `plant` against `nominal` with velocity gain `k_pvel`.
pub fn delta_pos(
    omega: f64,
    plant: &PlantParams,
    nominal: &NominalModel,
    k_pvel: f64,
    area_a: f64,
    area_b: f64,
) -> Complex<f64> {
    // G_T,pos / G_N,pos = G_T (1 + G_N K) / (G_N (1 + G_T K)).
    let gt = plant.response(omega, area_a, area_b);
    let gn = nominal.response(omega);
    (gt * (gn * k_pvel + 1.0)) / (gn * (gt * k_pvel + 1.0)) - 1.0
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ModifiedPid;

    const AA: f64 = std::f64::consts::PI * 0.02 * 0.02;
    const AB: f64 = std::f64::consts::PI * (0.02 * 0.02 - 0.01 * 0.01);

    #[test]
    fn delay_has_unit_magnitude() {
        for &w in &[0.0, 0.1, 3.0, 1e3, 1e5] {
            for &d in &[0.0, 1.5e-3, 7e-3, 1.0] {
                let z = delay_response(w, d);
                assert!((z.norm() - 1.0).abs() < 1e-15);
                assert!((z.arg() - (-w * d).sin().atan2((-w * d).cos())).abs() < 1e-12);
            }
        }
    }

    #[test]
    fn force_dynamics_unit_dc_gain_and_partial_fractions() {
        let f = ForceDynamics {
            tau_a: 1e-3,
            tau_b: 6.4e-3,
            area_a: AA,
            area_b: AB,
        };
        let g0 = f.response(0.0);
        assert!((g0 - Complex::new(1.0, 0.0)).norm() < 1e-15);
        let (a, b) = f.weights();
        for &w in &[1.0, 100.0, 1e3, 1e4] {
            let s = Complex::new(0.0, w);
            let pf = a / (s * f.tau_a + 1.0) + b / (s * f.tau_b + 1.0);
            assert!((pf - f.response(w)).norm() < 1e-12);
        }
        // Equal time constants: a single lag.
        let f = ForceDynamics {
            tau_a: 5e-3,
            tau_b: 5e-3,
            ..f
        };
        assert!((f.zero_time_constant() - 5e-3).abs() < 1e-18);
    }

    #[test]
    fn delta_vanishes_for_the_nominal_plant() {
        let nominal = NominalModel {
            mass: 250.0,
            delay: 1.5e-3,
        };
        let plant = PlantParams {
            mass: 250.0,
            tau_a: 0.0,
            tau_b: 0.0,
            delay: 1.5e-3,
        };
        for &w in &[0.1, 10.0, 500.0, 1e4] {
            assert!(delta(w, &plant, &nominal, AA, AB).norm() < 1e-15);
            assert!(delta_pos(w, &plant, &nominal, 19000.0, AA, AB).norm() < 1e-12);
            let gt = plant.response(w, AA, AB);
            let gn = nominal.response(w);
            assert!(multiplicative_error(gt, gn).norm() < 1e-14);
        }
    }

    #[test]
    fn delta_matches_its_definition() {
        let nominal = NominalModel::paper();
        let plant = PlantParams {
            mass: 400.0,
            tau_a: 2e-3,
            tau_b: 5e-3,
            delay: 6e-3,
        };
        for &w in &[0.3, 30.0, 300.0, 3000.0] {
            let gt = plant.response(w, AA, AB);
            let gn = nominal.response(w);
            let d = delta(w, &plant, &nominal, AA, AB);
            assert!((d - multiplicative_error(gt, gn)).norm() < 1e-12);
            let k = 19000.0;
            let dp = delta_pos(w, &plant, &nominal, k, AA, AB);
            let tp = position_plant_response(gt, k, w);
            let np = position_plant_response(gn, k, w);
            assert!((dp - multiplicative_error(tp, np)).norm() < 1e-10);
        }
        // Low frequency: Delta -> m_min/m - 1.
        let d0 = delta(1e-9, &plant, &nominal, AA, AB);
        assert!((d0 - Complex::new(250.0 / 400.0 - 1.0, 0.0)).norm() < 1e-9);
    }

    #[test]
    fn pid_terms() {
        let pid = ModifiedPid::paper();
        // Low frequency: the integrator dominates.
        let g = pid.response(1e-3);
        assert!((g.im + 120.0 / 1e-3).abs() / (120.0 / 1e-3) < 1e-3);
        // High frequency: KD / tau_D.
        let g = pid.response(1e9);
        assert!((g.re - 0.4 / 2e-3).abs() < 1e-3);
        let p = ModifiedPid {
            kd: 0.0,
            tau_d: 0.0,
            ..pid
        };
        assert!(p.response(10.0).is_finite());
        assert_eq!(velocity_controller_response(5.0), Complex::new(5.0, 0.0));
    }

    #[test]
    fn inverse_complementary_of_zero_is_infinite() {
        assert!(inverse_complementary_magnitude(Complex::new(0.0, 0.0)).is_infinite());
        assert!((inverse_complementary_magnitude(Complex::new(1.0, 0.0)) - 2.0).abs() < 1e-15);
    }
}
