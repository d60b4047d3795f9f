//! The energy account of a run: what a plant integrates ([`EnergyIntegrals`], at its own
//! integration rate) and what the metrics report ([`EnergyMetrics`], `metrics.energy` of
//! `summary.json`).
//!
//! The balance is on the hydraulic side. With the flows of eq 2 and the chamber equation
//! eq 1 (`dp/dt = B / V(x) (Q_net - dV/dt)`), multiplying each chamber's equation by its
//! pressure gives, at every instant,
//!
//! ```text
//! pS (Q_PA + Q_PB) - pT (Q_AT + Q_BT)                        supply - returned to tank
//!   = Q_PA (pS - pA) + Q_AT (pA - pT) + Q_PB (pS - pB) + Q_BT (pB - pT)   throttling
//!   + (pA A_A - pB A_B) v                                      mechanical work
//!   + V_A pA dpA/dt / B + V_B pB dpB/dt / B                    stored in the oil
//! ```
//!
//! The stored term is the work of compressing the oil in the chambers, `(V / B) p dp`: for
//! a chamber of fixed volume its integral is `V (p1^2 - p0^2) / (2 B)`, and for a closed
//! chamber (a fixed mass of oil whose volume the piston changes) it is exactly the change
//! of that oil's compression energy. Friction and the load are not in the balance: they
//! act on the mechanical side, where the mechanical work goes (into friction, the load,
//! kinetic energy and end-stop impacts: [`EnergyIntegrals::mechanical_residual`]). A plant
//! that holds a chamber at a cavitation floor breaks the chamber equation there; the energy
//! that passes the chamber without being stored is its own term,
//! [`EnergyIntegrals::cavitation_floor`].
//! See `docs/model.md` (section "Energy").

use serde::{Deserialize, Serialize};

use crate::valve::PerPath;

/// The energy integrals of a plant since it was built (J), accumulated at the plant's own
/// integration rate. Every term is signed as in the balance of the [module](self):
/// `supply - returned_to_tank = sum(throttling_loss) + mechanical_work + stored_change +
/// cavitation_floor` (to rounding, for a plant that integrates the terms consistently).
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct EnergyIntegrals {
    /// `integral pS (Q_PA + Q_PB) dt`: energy drawn from the supply (flow pushed back into
    /// the supply line counts negative).
    pub supply: f64,
    /// `integral pT (Q_AT + Q_BT) dt`: energy carried into the tank line (0 at pT = 0).
    pub returned_to_tank: f64,
    /// `integral Q (pX - pY) dt` per path: the energy throttled in each DFCU (>= 0, since
    /// eq 2's flow has the sign of its pressure drop).
    pub throttling_loss: PerPath<f64>,
    /// `integral (pA A_A - pB A_B) v dt`: the hydraulic work on the piston (negative while
    /// the piston pumps oil, e.g. braking the mass).
    pub mechanical_work: f64,
    /// `integral max((pA A_A - pB A_B) v, 0) dt`: the positive part of the mechanical work,
    /// the work the oil delivers to the piston.
    pub mechanical_work_out: f64,
    /// `sum over chambers of integral V(x) p dp / B`: the change of the energy stored by
    /// compressing the oil in the chambers.
    pub stored_change: f64,
    /// `sum over chambers of integral p (Q_net - dV/dt) dt` over the times a chamber is
    /// held at the cavitation floor (its pressure cannot fall, so this energy passes it
    /// without being stored). Zero for a floor at 0 Pa (the paper's, where `p` is 0), and
    /// whenever no chamber reaches the floor.
    pub cavitation_floor: f64,
    /// `integral F_mu(v) v dt`: the energy friction dissipates (mechanical side, not in the
    /// balance).
    pub friction_loss: f64,
    /// `integral F_load v dt`: the work done against the external load (mechanical side,
    /// not in the balance).
    pub load_work: f64,
    /// `m (v_end^2 - v_0^2) / 2`: the change of the moving mass's kinetic energy since the
    /// plant was built (mechanical side). 0 for a plant that does not report it.
    pub kinetic_change: f64,
    /// `sum m v^2 / 2` of the velocity an end stop zeroed at each impact: the kinetic energy
    /// the impacts dissipate (mechanical side). 0 for a plant that does not report it.
    pub end_stop_loss: f64,
    /// `sum m v^2 / 2` of the velocity at the start of each step in which friction holds
    /// the piston (the kinetic energy friction takes when it stops it, which `friction_loss`
    /// does not integrate). 0 for a plant that does not report it.
    pub friction_hold_loss: f64,
}

impl EnergyIntegrals {
    /// The throttling losses of the four paths, summed (J).
    pub fn total_throttling_loss(&self) -> f64 {
        let t = &self.throttling_loss;
        t.pa + t.at + t.pb + t.bt
    }

    /// `mechanical_work - (friction + friction hold + load + kinetic change + end stops)`
    /// (J): the mechanical side's balance. Unlike [`balance_residual`](Self::balance_residual)
    /// it is not zero by construction: the kinetic terms are functions of the state, the
    /// works quadratures along the steps, so it measures the integration's error (for a
    /// plant that reports its kinetic terms).
    pub fn mechanical_residual(&self) -> f64 {
        self.mechanical_work
            - (self.friction_loss
                + self.friction_hold_loss
                + self.load_work
                + self.kinetic_change
                + self.end_stop_loss)
    }

    /// `supply - returned_to_tank - (throttling + mechanical + stored + cavitation floor)`
    /// (J): zero up to rounding when the balance closes.
    pub fn balance_residual(&self) -> f64 {
        (self.supply - self.returned_to_tank)
            - (self.total_throttling_loss()
                + self.mechanical_work
                + self.stored_change
                + self.cavitation_floor)
    }
}

/// The energy figures of a run, as `metrics.energy` of `summary.json` (J, and a ratio).
/// Built from a plant's [`EnergyIntegrals`] ([`EnergyMetrics::of`]).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct EnergyMetrics {
    /// Energy drawn from the supply, `integral pS Q_P dt` (J).
    pub supply_j: f64,
    /// Energy carried into the tank line, `integral pT Q_T dt` (J).
    pub returned_to_tank_j: f64,
    /// Energy throttled per DFCU, `integral Q dp dt` (J).
    pub throttling_loss_j: PerPath<f64>,
    /// Net hydraulic work on the piston, `integral (pA A_A - pB A_B) v dt` (J).
    pub mechanical_work_j: f64,
    /// Its positive part (J): the work delivered to the piston.
    pub mechanical_work_out_j: f64,
    /// Change of the compression energy stored in the chambers' oil (J).
    pub stored_change_j: f64,
    /// The cavitation floor's term of the balance (J; 0 unless a chamber is held at a
    /// floor above 0 Pa).
    pub cavitation_floor_j: f64,
    /// Energy dissipated by friction (J, mechanical side).
    pub friction_loss_j: f64,
    /// Work done against the external load (J, mechanical side).
    pub load_work_j: f64,
    /// Change of the moving mass's kinetic energy, `m (v_end^2 - v_0^2) / 2` (J, mechanical
    /// side).
    pub kinetic_change_j: f64,
    /// Kinetic energy the end stops' impacts dissipate (J, mechanical side).
    pub end_stop_loss_j: f64,
    /// Kinetic energy friction takes when it holds the piston (J, mechanical side).
    pub friction_hold_loss_j: f64,
    /// `mechanical_work - (friction + friction hold + load + kinetic change + end stops)`
    /// (J): the mechanical side's balance, which measures the integration's error (not
    /// zero by construction, unlike `balance_residual_j`).
    pub mechanical_residual_j: f64,
    /// `supply - returned_to_tank - (throttling + mechanical + stored + cavitation floor)`
    /// (J): how far the balance is from closing. Zero to rounding by construction (every
    /// term is integrated from the same stage values), so it checks that each term is the
    /// one the equations define, not the accuracy of the integration (docs/model.md,
    /// section 9).
    pub balance_residual_j: f64,
    /// `balance_residual_j / supply_j`; `None` when `supply_j` is not positive (nothing
    /// drawn, or more oil pushed back into the supply than drawn), as `efficiency`.
    pub balance_residual_relative: Option<f64>,
    /// `mechanical_work_out_j / supply_j`: the share of the supply energy delivered to the
    /// piston. Negative mechanical work (the piston pumping oil back) is not credited: it
    /// is not recovered but throttled or stored. `None` when `supply_j` is not positive.
    /// Not a measure of good control: work the oil puts into the mass and takes back when
    /// it brakes it counts as delivered, so poorer tracking can raise it (docs/model.md,
    /// section 9).
    pub efficiency: Option<f64>,
}

impl EnergyMetrics {
    /// The figures of the integrals `e`.
    pub fn of(e: &EnergyIntegrals) -> Self {
        let residual = e.balance_residual();
        let positive = e.supply > 0.0;
        Self {
            supply_j: e.supply,
            returned_to_tank_j: e.returned_to_tank,
            throttling_loss_j: e.throttling_loss,
            mechanical_work_j: e.mechanical_work,
            mechanical_work_out_j: e.mechanical_work_out,
            stored_change_j: e.stored_change,
            cavitation_floor_j: e.cavitation_floor,
            friction_loss_j: e.friction_loss,
            load_work_j: e.load_work,
            kinetic_change_j: e.kinetic_change,
            end_stop_loss_j: e.end_stop_loss,
            friction_hold_loss_j: e.friction_hold_loss,
            mechanical_residual_j: e.mechanical_residual(),
            balance_residual_j: residual,
            balance_residual_relative: positive.then(|| residual / e.supply),
            efficiency: positive.then(|| e.mechanical_work_out / e.supply),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_residual_is_what_the_terms_leave() {
        let e = EnergyIntegrals {
            supply: 100.0,
            returned_to_tank: 5.0,
            throttling_loss: PerPath {
                pa: 30.0,
                at: 20.0,
                pb: 10.0,
                bt: 5.0,
            },
            mechanical_work: 25.0,
            mechanical_work_out: 40.0,
            stored_change: 4.0,
            cavitation_floor: 0.5,
            friction_loss: 20.0,
            load_work: 0.0,
            kinetic_change: 2.0,
            end_stop_loss: 1.5,
            friction_hold_loss: 0.25,
        };
        assert_eq!(e.total_throttling_loss(), 65.0);
        assert_eq!(e.mechanical_residual(), 1.25);
        assert!((e.balance_residual() - 0.5).abs() < 1e-12);
        let m = EnergyMetrics::of(&e);
        assert_eq!(m.efficiency, Some(0.4));
        assert!((m.balance_residual_relative.unwrap() - 0.005).abs() < 1e-15);
        let none = EnergyMetrics::of(&EnergyIntegrals::default());
        assert_eq!(
            (none.efficiency, none.balance_residual_relative),
            (None, None)
        );
    }
}
