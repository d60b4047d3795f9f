//! Outer loops: the force reference from the motion reference and the measurements.
//!
//! * [`VelocityLoopConfig`] (eq 20 and 29): the P velocity controller with friction compensation,
//!   `F_ref = K_Pvel (v_ref - v_hat) + F_mu_hat(v_hat)`,
//!   `F_mu_hat(v) = F_c tanh(k_c v)`, and optionally an acceleration feed-forward
//!   `m_hat a_ref`.
//! * [`PositionPidConfig`] (eq 24 and 28): the modified PID position controller
//!   `G_p(s) = Kp/(tau_p s + 1) + KI/s + KD s/(tau_D s + 1)` ([`ModifiedPid`](crate::ModifiedPid)) with an
//!   integrator dead zone, producing the velocity reference of the velocity loop it owns.
//!
//! Each description builds its runtime ([`VelocityLoop`], [`PositionPid`]) for the sample
//! time of a [`ControlContext`](dh_core::ControlContext).
//!
//! Both run at the controller sample time `Ts` ([`ControlContext::sample_time`](dh_core::ControlContext::sample_time), 4 ms in the
//! paper) and allocate nothing per call.
//!
//! ## How the trajectory enters the position loop
//!
//! The paper's block diagram of the position loop is not in its text, so the entry of the
//! trajectory is an option ([`TrajectoryEntry`]):
//!
//! * `feedback`: `v_ref = G_p e`;
//! * `velocity_feed_forward` (default): `v_ref = v_traj + G_p e`, the reading that
//!   reproduces the paper's tracking errors;
//! * `velocity_acceleration_feed_forward`: as above, and `F_ref += m_hat a_traj`
//!   (errors about 20 % below the paper's).
//!
//! The error is `e = x_ref - x_meas` with the measured (quantised) position.
//!
//! ## Discretisation
//!
//! `G_p` is discretised at `Ts` term by term, each term a first-order section
//! `y(k) = a y(k-1) + b0 u(k) + b1 u(k-1)` started at rest (zero state, zero past input):
//!
//! * the filtered P term `Kp/(tau_p s + 1)` and the filtered D term `KD s/(tau_D s + 1)` by
//!   backward Euler, `s = (1 - z^-1)/Ts` (default, [`Discretisation::BackwardEuler`]): the
//!   poles `tau/(tau + Ts)` lie in (0, 1) for any `Ts`, so the sections never ring, even
//!   with `tau_D = 2 ms < Ts = 4 ms`:
//!
//!   ```text
//!   P: y(k) = tau_p/(tau_p+Ts) y(k-1) + Kp Ts/(tau_p+Ts) e(k)
//!   D: y(k) = tau_D/(tau_D+Ts) y(k-1) + KD/(tau_D+Ts) (e(k) - e(k-1))
//!   ```
//!
//!   or by Tustin, `s = 2/Ts (1 - z^-1)/(1 + z^-1)` ([`Discretisation::Tustin`]), whose
//!   pole `(2 tau - Ts)/(2 tau + Ts)` is negative (alternating) when `Ts > 2 tau`;
//! * the integrator `KI/s` on the dead-zoned error (eq 28), `e_I = e` if `|e| >= 0.3 mm`,
//!   else 0: by backward Euler, `I(k) = I(k-1) + KI Ts e_I(k)`, or with Tustin by the
//!   trapezoidal rule, `I(k) = I(k-1) + KI Ts/2 (e_I(k) + e_I(k-1))`.
//!
//! The paper does not give the discretisation; in our runs Tustin raises the max tracking
//! error by 0.2 % (250 kg) and 0.7 % (500 kg) (`docs/model.md`, R31).
//!
//! The D term differentiates the sampled error by default ([`DerivativeInput::Error`]). The
//! paper forms the derivative of the error with the velocity filter (eq 27); that reading is
//! [`DerivativeInput::VelocityEstimate`], which filters `de/dt = v_traj - v_hat` by
//! `KD/(tau_D s + 1)` with the same discretisation.
//!
//! ```
//! use dh_controllers::PositionPidConfig;
//! use dh_core::{Measurements, Reference};
//!
//! let mut pid = PositionPidConfig::paper().build_loop(4e-3).unwrap();
//! let m = Measurements { position: 0.2, ..Default::default() };
//! let r = Reference { value: 0.201, rate: 0.0, acceleration: 0.0 };
//! // 1 mm behind: push forward.
//! assert!(dh_core::OuterLoop::force_reference(&mut pid, &m, &r) > 0.0);
//! ```
//!
//! ## Reference
//! Linjama, Huova, Huhtala (2016), eq 20, 24, 28, 29.

mod position;
#[cfg(test)]
mod tests;
mod velocity;

pub use position::{
    DerivativeInput, Discretisation, PositionPid, PositionPidConfig, TrajectoryEntry,
};
pub use velocity::{VelocityLoop, VelocityLoopConfig};
