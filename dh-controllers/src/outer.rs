//! Outer loops: the force reference from the motion reference and the measurements.
//!
//! * [`VelocityLoop`] (eq 20 and 29): the P velocity controller with friction compensation,
//!   `F_ref = K_Pvel (v_ref - v_hat) + F_mu_hat(v_hat)`,
//!   `F_mu_hat(v) = F_c tanh(k_c v)`, and optionally an acceleration feed-forward
//!   `m_hat a_ref`.
//! * [`PositionPid`] (eq 24 and 28): the modified PID position controller
//!   `G_p(s) = Kp/(tau_p s + 1) + KI/s + KD s/(tau_D s + 1)` with an integrator dead zone,
//!   producing the velocity reference of the [`VelocityLoop`] it owns.
//!
//! Both run at the controller sample time `Ts` ([`ControlContext::sample_time`], 4 ms in the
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
//! * the integrator `KI/s` by backward Euler on the dead-zoned error (eq 28),
//!   `I(k) = I(k-1) + KI Ts e_I(k)`, `e_I = e` if `|e| >= 0.3 mm`, else 0.
//!
//! The paper does not give the discretisation; in our runs Tustin raises the max tracking
//! error by 1.6 % (250 kg) and 0.5 % (500 kg) (`docs/model.md`, R31).
//!
//! The D term differentiates the sampled error by default ([`DerivativeInput::Error`]). The
//! paper forms the derivative of the error with the velocity filter (eq 27); that reading is
//! [`DerivativeInput::VelocityEstimate`], which filters `de/dt = v_traj - v_hat` by
//! `KD/(tau_D s + 1)` with the same discretisation.
//!
//! ```
//! use dh_controllers::{OuterLoop, PositionPid};
//! use dh_core::{ControlContext, CylinderGeometry, Measurements, Reference};
//!
//! let geometry = CylinderGeometry::paper();
//! let valve = dh_valves::paper_equal_4x16();
//! let ctx = ControlContext { geometry: &geometry, valve: &valve, sample_time: 4e-3 };
//! let mut pid = PositionPid::paper();
//! pid.prepare(&ctx).unwrap();
//! let m = Measurements { position: 0.2, ..Default::default() };
//! let r = Reference { value: 0.201, rate: 0.0, acceleration: 0.0 };
//! // 1 mm behind: push forward.
//! assert!(pid.force_reference(&m, &r) > 0.0);
//! ```
//!
//! ## Reference
//! Linjama, Huova, Huhtala (2016), eq 20, 24, 28, 29.

use serde::{Deserialize, Serialize};

use dh_core::error::{check_non_negative, check_positive};
use dh_core::{ControlContext, DhError, Measurements, OuterLoop, Reference, Result};

fn default_velocity_gain() -> f64 {
    19000.0
}
fn default_friction_compensation() -> f64 {
    250.0
}
fn default_friction_compensation_gain() -> f64 {
    20000.0
}
fn default_mass_estimate() -> f64 {
    250.0
}

/// The P velocity controller of eq 20 with the friction compensation of eq 29:
///
/// ```text
/// F_ref = gain (v_ref - v_hat) + friction_compensation tanh(friction_compensation_gain v_hat)
///         [+ mass_estimate a_ref]
/// ```
///
/// As a stand-alone outer loop its reference is a velocity: [`Reference::rate`] is `v_ref`
/// and [`Reference::acceleration`] is `a_ref` (used only with `acceleration_feed_forward`).
/// It has no state.
///
/// ```toml
/// type = "velocity_p"
/// gain = 19000.0
/// friction_compensation = 250.0
/// friction_compensation_gain = 20000.0
/// acceleration_feed_forward = false
/// mass_estimate = 250.0
/// ```
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct VelocityLoop {
    /// Proportional gain `K_Pvel` (N s/m, > 0). Paper: 19000 (Example 2).
    #[serde(default = "default_velocity_gain")]
    pub gain: f64,
    /// Amplitude of the friction estimate `F_mu_hat` (N, >= 0; 0 disables). Paper: 250
    /// (eq 29), below the true Coulomb friction so that the loop stays stable at rest.
    #[serde(default = "default_friction_compensation")]
    pub friction_compensation: f64,
    /// Slope factor of the friction estimate's `tanh` (s/m, >= 0). Paper: 20000 (eq 29).
    #[serde(default = "default_friction_compensation_gain")]
    pub friction_compensation_gain: f64,
    /// Whether to add `mass_estimate * a_ref` to the force reference. Default: off. Must be
    /// off inside a [`PositionPid`], which has its own acceleration feed-forward
    /// ([`TrajectoryEntry::VelocityAccelerationFeedForward`]).
    #[serde(default)]
    pub acceleration_feed_forward: bool,
    /// Moving mass estimate for the acceleration feed-forward (kg, >= 0). Typical: the
    /// smallest load, 250.
    #[serde(default = "default_mass_estimate")]
    pub mass_estimate: f64,
}

impl VelocityLoop {
    /// The paper's velocity loop: `K_Pvel = 19000 N s/m`, friction compensation
    /// `250 tanh(20000 v)` N, no acceleration feed-forward.
    pub fn paper() -> Self {
        Self {
            gain: default_velocity_gain(),
            friction_compensation: default_friction_compensation(),
            friction_compensation_gain: default_friction_compensation_gain(),
            acceleration_feed_forward: false,
            mass_estimate: default_mass_estimate(),
        }
    }

    /// Checks every field; `prefix` is the dotted path used in errors (`outer_loop`).
    pub fn validate(&self, prefix: &str) -> Result<()> {
        check_positive(&format!("{prefix}.gain"), self.gain)?;
        check_non_negative(
            &format!("{prefix}.friction_compensation"),
            self.friction_compensation,
        )?;
        check_non_negative(
            &format!("{prefix}.friction_compensation_gain"),
            self.friction_compensation_gain,
        )?;
        check_non_negative(&format!("{prefix}.mass_estimate"), self.mass_estimate)
    }

    /// The friction estimate of eq 29 (N) at the estimated velocity `v_hat` (m/s): positive
    /// for positive velocity, so that adding it to the force reference pushes along the
    /// motion against the friction.
    #[inline]
    pub fn friction_estimate(&self, v_hat: f64) -> f64 {
        self.friction_compensation * (self.friction_compensation_gain * v_hat).tanh()
    }

    /// The force reference (N) of eq 20 plus friction compensation for the velocity
    /// reference `v_ref` and estimate `v_hat` (m/s), without acceleration feed-forward.
    #[inline]
    pub fn control(&self, v_ref: f64, v_hat: f64) -> f64 {
        self.gain * (v_ref - v_hat) + self.friction_estimate(v_hat)
    }
}

impl Default for VelocityLoop {
    fn default() -> Self {
        Self::paper()
    }
}

#[typetag::serde(name = "velocity_p")]
impl OuterLoop for VelocityLoop {
    fn prepare(&mut self, ctx: &ControlContext<'_>) -> Result<()> {
        check_positive("sample_time", ctx.sample_time)?;
        self.validate("outer_loop")
    }

    fn force_reference(&mut self, measurements: &Measurements, reference: &Reference) -> f64 {
        let f = self.control(reference.rate, measurements.velocity);
        if self.acceleration_feed_forward {
            f + self.mass_estimate * reference.acceleration
        } else {
            f
        }
    }
}

/// How the trajectory enters the position loop (the paper leaves it open).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum TrajectoryEntry {
    /// Pure feedback: `v_ref = G_p e`. Errors 5-7 times the paper's.
    Feedback,
    /// Velocity feed-forward: `v_ref = v_traj + G_p e`. Reproduces the paper (default).
    #[default]
    VelocityFeedForward,
    /// Velocity and acceleration feed-forward: `v_ref = v_traj + G_p e` and
    /// `F_ref += mass_estimate a_traj`. About 20 % below the paper's errors.
    VelocityAccelerationFeedForward,
}

/// How the filtered P and D terms of `G_p` are discretised at `Ts`.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Discretisation {
    /// Backward Euler, `s = (1 - z^-1)/Ts` (default): never rings.
    #[default]
    BackwardEuler,
    /// Tustin (bilinear), `s = 2/Ts (1 - z^-1)/(1 + z^-1)`.
    Tustin,
}

/// What the D term differentiates.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum DerivativeInput {
    /// The sampled position error, through `KD s/(tau_D s + 1)` (default).
    #[default]
    Error,
    /// The error rate `v_traj - v_hat` from the velocity filter (eq 27), through
    /// `KD/(tau_D s + 1)`.
    VelocityEstimate,
}

fn default_kp() -> f64 {
    32.0
}
fn default_tau_p() -> f64 {
    0.015
}
fn default_ki() -> f64 {
    120.0
}
fn default_kd() -> f64 {
    0.4
}
fn default_tau_d() -> f64 {
    0.002
}
fn default_dead_zone() -> f64 {
    3e-4
}

/// The modified PID position controller of eq 24 with the integrator dead zone of eq 28,
/// cascaded with the [`VelocityLoop`] it owns:
///
/// ```text
/// e     = x_ref - x_meas
/// v_ref = [v_traj +] Kp/(tau_p s + 1) e + KI/s e_I + KD s/(tau_D s + 1) e
/// F_ref = velocity.control(v_ref, v_hat) [+ mass_estimate a_traj]
/// ```
///
/// See the [module documentation](self) for the discretisation and the trajectory entry.
/// Before `prepare` the force reference is zero.
///
/// ```toml
/// type = "position_pid"
/// kp = 32.0
/// tau_p = 0.015
/// ki = 120.0
/// kd = 0.4
/// tau_d = 0.002
/// integrator_dead_zone = 0.0003
/// entry = "velocity_feed_forward"
/// mass_estimate = 250.0
/// discretisation = "backward_euler"
/// derivative = "error"
/// [velocity]
/// gain = 19000.0
/// friction_compensation = 250.0
/// friction_compensation_gain = 20000.0
/// ```
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PositionPid {
    /// Proportional gain `Kp` (1/s, > 0). Paper: 32 (Example 3).
    #[serde(default = "default_kp")]
    pub kp: f64,
    /// Time constant of the P term's low-pass filter `tau_p` (s, > 0). Paper: 0.015.
    #[serde(default = "default_tau_p")]
    pub tau_p: f64,
    /// Integral gain `KI` (1/s^2, >= 0; 0 disables). Paper: 120.
    #[serde(default = "default_ki")]
    pub ki: f64,
    /// Derivative gain `KD` (dimensionless: m/s of `v_ref` per m/s of error rate, >= 0).
    /// Paper: 0.4.
    #[serde(default = "default_kd")]
    pub kd: f64,
    /// Time constant of the D term's filter `tau_D` (s, > 0). Paper: 0.002.
    #[serde(default = "default_tau_d")]
    pub tau_d: f64,
    /// Half width of the integrator dead zone (m, >= 0): the integrator sees zero error while
    /// `|e| < integrator_dead_zone` (eq 28). Paper: 3e-4 (0.3 mm).
    #[serde(default = "default_dead_zone")]
    pub integrator_dead_zone: f64,
    /// How the trajectory enters. Default: velocity feed-forward.
    #[serde(default)]
    pub entry: TrajectoryEntry,
    /// Moving mass estimate for the acceleration feed-forward (kg, >= 0). Typical: 250, the
    /// smallest load of the paper. Used only with `velocity_acceleration_feed_forward`.
    #[serde(default = "default_mass_estimate")]
    pub mass_estimate: f64,
    /// Discretisation of the filtered P and D terms. Default: backward Euler.
    #[serde(default)]
    pub discretisation: Discretisation,
    /// What the D term differentiates. Default: the sampled error.
    #[serde(default)]
    pub derivative: DerivativeInput,
    /// The inner velocity loop. Default: the paper's (eq 20, 29).
    #[serde(default)]
    pub velocity: VelocityLoop,
    #[serde(skip)]
    state: PidState,
}

/// `y(k) = a y(k-1) + b0 u(k) + b1 u(k-1)`.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
struct Section {
    a: f64,
    b0: f64,
    b1: f64,
    y: f64,
    u_prev: f64,
}

impl Section {
    fn new(a: f64, b0: f64, b1: f64) -> Self {
        Self {
            a,
            b0,
            b1,
            y: 0.0,
            u_prev: 0.0,
        }
    }

    #[inline]
    fn update(&mut self, u: f64) -> f64 {
        self.y = self.a * self.y + self.b0 * u + self.b1 * self.u_prev;
        self.u_prev = u;
        self.y
    }
}

#[derive(Debug, Clone, Copy, Default, PartialEq)]
struct PidState {
    prepared: bool,
    proportional: Section,
    derivative: Section,
    /// `KI Ts`.
    integral_gain: f64,
    integral: f64,
    velocity_reference: f64,
}

impl PositionPid {
    /// The paper's position loop (Example 3): `Kp = 32 1/s`, `tau_p = 15 ms`,
    /// `KI = 120 1/s^2`, `KD = 0.4`, `tau_D = 2 ms`, dead zone 0.3 mm, velocity
    /// feed-forward, backward Euler, and the paper's velocity loop.
    pub fn paper() -> Self {
        Self {
            kp: default_kp(),
            tau_p: default_tau_p(),
            ki: default_ki(),
            kd: default_kd(),
            tau_d: default_tau_d(),
            integrator_dead_zone: default_dead_zone(),
            entry: TrajectoryEntry::default(),
            mass_estimate: default_mass_estimate(),
            discretisation: Discretisation::default(),
            derivative: DerivativeInput::default(),
            velocity: VelocityLoop::paper(),
            state: PidState::default(),
        }
    }

    /// The velocity reference (m/s) behind the last force reference.
    pub fn velocity_reference(&self) -> f64 {
        self.state.velocity_reference
    }

    /// The integrator's output `KI/s e_I` (m/s) now.
    pub fn integral(&self) -> f64 {
        self.state.integral
    }

    /// The output of `G_p` for the error `e` (m) and error rate `e_rate` (m/s, used only by
    /// [`DerivativeInput::VelocityEstimate`]), advancing the state by one sample.
    #[inline]
    fn pid(&mut self, e: f64, e_rate: f64) -> f64 {
        let s = &mut self.state;
        let p = s.proportional.update(e);
        let e_i = if e.abs() >= self.integrator_dead_zone {
            e
        } else {
            0.0
        };
        s.integral += s.integral_gain * e_i;
        let d = match self.derivative {
            DerivativeInput::Error => s.derivative.update(e),
            DerivativeInput::VelocityEstimate => s.derivative.update(e_rate),
        };
        p + s.integral + d
    }
}

impl Default for PositionPid {
    fn default() -> Self {
        Self::paper()
    }
}

#[typetag::serde(name = "position_pid")]
impl OuterLoop for PositionPid {
    fn prepare(&mut self, ctx: &ControlContext<'_>) -> Result<()> {
        self.state = PidState::default();
        let ts = ctx.sample_time;
        check_positive("sample_time", ts)?;
        check_positive("outer_loop.kp", self.kp)?;
        check_positive("outer_loop.tau_p", self.tau_p)?;
        check_non_negative("outer_loop.ki", self.ki)?;
        check_non_negative("outer_loop.kd", self.kd)?;
        check_positive("outer_loop.tau_d", self.tau_d)?;
        check_non_negative("outer_loop.integrator_dead_zone", self.integrator_dead_zone)?;
        check_non_negative("outer_loop.mass_estimate", self.mass_estimate)?;
        self.velocity.validate("outer_loop.velocity")?;
        if self.velocity.acceleration_feed_forward {
            return Err(DhError::InvalidConfig {
                field: "outer_loop.velocity.acceleration_feed_forward".to_owned(),
                reason: "must be false inside a position loop; use \
                         entry = \"velocity_acceleration_feed_forward\""
                    .to_owned(),
            });
        }
        let (tp, td) = (self.tau_p, self.tau_d);
        let (proportional, derivative) = match (self.discretisation, self.derivative) {
            (Discretisation::BackwardEuler, input) => {
                let p = Section::new(tp / (tp + ts), self.kp * ts / (tp + ts), 0.0);
                let a = td / (td + ts);
                let d = match input {
                    DerivativeInput::Error => {
                        let b = self.kd / (td + ts);
                        Section::new(a, b, -b)
                    }
                    DerivativeInput::VelocityEstimate => {
                        Section::new(a, self.kd * ts / (td + ts), 0.0)
                    }
                };
                (p, d)
            }
            (Discretisation::Tustin, input) => {
                let bp = self.kp * ts / (2.0 * tp + ts);
                let p = Section::new((2.0 * tp - ts) / (2.0 * tp + ts), bp, bp);
                let a = (2.0 * td - ts) / (2.0 * td + ts);
                let d = match input {
                    DerivativeInput::Error => {
                        let b = 2.0 * self.kd / (2.0 * td + ts);
                        Section::new(a, b, -b)
                    }
                    DerivativeInput::VelocityEstimate => {
                        let b = self.kd * ts / (2.0 * td + ts);
                        Section::new(a, b, b)
                    }
                };
                (p, d)
            }
        };
        self.state = PidState {
            prepared: true,
            proportional,
            derivative,
            integral_gain: self.ki * ts,
            integral: 0.0,
            velocity_reference: 0.0,
        };
        Ok(())
    }

    fn force_reference(&mut self, measurements: &Measurements, reference: &Reference) -> f64 {
        if !self.state.prepared {
            return 0.0;
        }
        let e = reference.value - measurements.position;
        let g = self.pid(e, reference.rate - measurements.velocity);
        let v_ref = match self.entry {
            TrajectoryEntry::Feedback => g,
            TrajectoryEntry::VelocityFeedForward
            | TrajectoryEntry::VelocityAccelerationFeedForward => reference.rate + g,
        };
        self.state.velocity_reference = v_ref;
        let f = self.velocity.control(v_ref, measurements.velocity);
        match self.entry {
            TrajectoryEntry::VelocityAccelerationFeedForward => {
                f + self.mass_estimate * reference.acceleration
            }
            _ => f,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use dh_core::CylinderGeometry;

    fn with_ctx<T>(ts: f64, f: impl FnOnce(&ControlContext<'_>) -> T) -> T {
        let g = CylinderGeometry::paper();
        let valve = dh_valves::paper_equal_4x16();
        f(&ControlContext {
            geometry: &g,
            valve: &valve,
            sample_time: ts,
        })
    }

    fn at(position: f64, velocity: f64) -> Measurements {
        Measurements {
            position,
            velocity,
            ..Default::default()
        }
    }

    /// Continuous unit-step response of G_p.
    fn continuous_step(p: &PositionPid, t: f64) -> f64 {
        p.kp * (1.0 - (-t / p.tau_p).exp()) + p.ki * t + p.kd / p.tau_d * (-t / p.tau_d).exp()
    }

    /// Discrete response of G_p to a unit step in the error (feedback entry, zero velocity,
    /// v_ref read back).
    fn discrete_step(p: &mut PositionPid, ts: f64, n: usize) -> Vec<f64> {
        with_ctx(ts, |ctx| p.prepare(ctx)).unwrap();
        p.entry = TrajectoryEntry::Feedback;
        p.integrator_dead_zone = 0.0;
        let r = Reference {
            value: 1.0,
            rate: 0.0,
            acceleration: 0.0,
        };
        (0..n)
            .map(|_| {
                p.force_reference(&at(0.0, 0.0), &r);
                p.velocity_reference()
            })
            .collect()
    }

    #[test]
    fn discrete_step_response_matches_the_continuous_one() {
        for disc in [Discretisation::BackwardEuler, Discretisation::Tustin] {
            let ts = 2e-5;
            let mut p = PositionPid::paper();
            p.discretisation = disc;
            p.integrator_dead_zone = 0.0;
            let ys = discrete_step(&mut p, ts, 5000);
            // Sample k holds the output at t = k Ts; skip the first D impulse samples whose
            // area, not value, is what a discretisation preserves.
            for (k, y) in ys.iter().enumerate().skip(20) {
                let t = k as f64 * ts;
                let c = continuous_step(&p, t);
                assert!(
                    (y - c).abs() < 0.02 * c.abs().max(1.0),
                    "{disc:?} k {k}: {y} vs {c}"
                );
            }
            // The D term's impulse keeps its area KD.
            let area: f64 = ys.iter().take(2000).sum::<f64>() * ts;
            let expected = {
                let t = 2000.0 * ts;
                p.kp * (t - p.tau_p * (1.0 - (-t / p.tau_p).exp())) + 0.5 * p.ki * t * t + p.kd
            };
            assert!(
                (area - expected).abs() < 0.02 * expected,
                "{disc:?}: {area} vs {expected}"
            );
        }
    }

    #[test]
    fn p_and_i_terms_at_the_paper_sample_time() {
        // At Ts = 4 ms without the D term, backward Euler stays within a few percent.
        let ts = 4e-3;
        let mut p = PositionPid::paper();
        p.kd = 0.0;
        let ys = discrete_step(&mut p, ts, 100);
        for (k, y) in ys.iter().enumerate().skip(5) {
            let c = continuous_step(&p, k as f64 * ts);
            assert!((y - c).abs() < 0.1 * c, "k {k}: {y} vs {c}");
        }
        // The integrator contributes KI Ts per sample of unit error.
        assert!((ys[99] - ys[98] - 120.0 * ts).abs() < 1e-3);
    }

    #[test]
    fn integrator_dead_zone() {
        let mut p = PositionPid::paper();
        with_ctx(4e-3, |ctx| p.prepare(ctx)).unwrap();
        let r = Reference::default();
        // 0.29 mm error: inside the dead zone, no integration.
        for _ in 0..50 {
            p.force_reference(&at(-2.9e-4, 0.0), &r);
        }
        assert_eq!(p.integral(), 0.0);
        // 0.3 mm: on the edge, integrates (eq 28 uses |e| >= 0.3 mm).
        p.force_reference(&at(-3e-4, 0.0), &r);
        assert!((p.integral() - 120.0 * 4e-3 * 3e-4).abs() < 1e-15);
        // Negative errors integrate downwards.
        for _ in 0..3 {
            p.force_reference(&at(1e-3, 0.0), &r);
        }
        assert!(p.integral() < 0.0);
        // prepare resets.
        with_ctx(4e-3, |ctx| p.prepare(ctx)).unwrap();
        assert_eq!(p.integral(), 0.0);
    }

    #[test]
    fn friction_compensation_sign() {
        let mut v = VelocityLoop::paper();
        assert!(v.friction_estimate(0.01) > 249.0);
        assert!(v.friction_estimate(-0.01) < -249.0);
        assert_eq!(v.friction_estimate(0.0), 0.0);
        // Moving forward at the reference speed: only the compensation remains, pushing forward.
        let r = Reference {
            value: 0.0,
            rate: 0.1,
            acceleration: 2.0,
        };
        let f = v.force_reference(&at(0.0, 0.1), &r);
        assert!((f - 250.0 * (2000.0f64).tanh()).abs() < 1e-9);
        // Too slow: more force.
        assert!(v.force_reference(&at(0.0, 0.05), &r) > f);
        // Acceleration feed-forward.
        v.acceleration_feed_forward = true;
        assert!((v.force_reference(&at(0.0, 0.1), &r) - f - 500.0).abs() < 1e-9);
        // Disabled compensation.
        v.friction_compensation = 0.0;
        v.acceleration_feed_forward = false;
        assert_eq!(v.force_reference(&at(0.0, 0.1), &r), 0.0);
    }

    #[test]
    fn trajectory_entries() {
        let r = Reference {
            value: 0.2,
            rate: 0.1,
            acceleration: 3.0,
        };
        let m = at(0.2, 0.0);
        let mut out = Vec::new();
        for entry in [
            TrajectoryEntry::Feedback,
            TrajectoryEntry::VelocityFeedForward,
            TrajectoryEntry::VelocityAccelerationFeedForward,
        ] {
            let mut p = PositionPid::paper();
            p.entry = entry;
            p.velocity.friction_compensation = 0.0;
            with_ctx(4e-3, |ctx| p.prepare(ctx)).unwrap();
            out.push((p.force_reference(&m, &r), p.velocity_reference()));
        }
        // Zero error: feedback gives nothing, feed-forward the trajectory velocity.
        assert_eq!(out[0], (0.0, 0.0));
        assert!((out[1].1 - 0.1).abs() < 1e-15);
        assert!((out[1].0 - 19000.0 * 0.1).abs() < 1e-9);
        assert!((out[2].0 - out[1].0 - 250.0 * 3.0).abs() < 1e-9);
    }

    #[test]
    fn velocity_estimate_derivative_input() {
        let mut p = PositionPid::paper();
        p.derivative = DerivativeInput::VelocityEstimate;
        p.kp = 1e-9;
        p.ki = 0.0;
        p.entry = TrajectoryEntry::Feedback;
        with_ctx(4e-3, |ctx| p.prepare(ctx)).unwrap();
        let r = Reference {
            value: 0.2,
            rate: 0.1,
            acceleration: 0.0,
        };
        // Constant error rate 0.1 m/s: the D term settles at KD * 0.1.
        for _ in 0..100 {
            p.force_reference(&at(0.2, 0.0), &r);
        }
        assert!((p.velocity_reference() - 0.04).abs() < 1e-6);
    }

    #[test]
    fn validation_names_fields() {
        let msg = |p: &mut PositionPid| {
            with_ctx(4e-3, |ctx| p.prepare(ctx))
                .unwrap_err()
                .to_string()
        };
        let mut p = PositionPid::paper();
        p.kp = 0.0;
        assert!(msg(&mut p).contains("outer_loop.kp"));
        let mut p = PositionPid::paper();
        p.tau_d = -1.0;
        assert!(msg(&mut p).contains("outer_loop.tau_d"));
        let mut p = PositionPid::paper();
        p.integrator_dead_zone = -1e-3;
        assert!(msg(&mut p).contains("outer_loop.integrator_dead_zone"));
        let mut p = PositionPid::paper();
        p.velocity.gain = f64::NAN;
        assert!(msg(&mut p).contains("outer_loop.velocity.gain"));
        let mut p = PositionPid::paper();
        p.velocity.acceleration_feed_forward = true;
        assert!(msg(&mut p).contains("outer_loop.velocity.acceleration_feed_forward"));
        let mut v = VelocityLoop::paper();
        v.friction_compensation = -1.0;
        let e = with_ctx(4e-3, |ctx| v.prepare(ctx)).unwrap_err();
        assert!(e.to_string().contains("outer_loop.friction_compensation"));
        // Before prepare a position loop asks for nothing.
        let mut p = PositionPid::paper();
        let r = Reference {
            value: 1.0,
            ..Default::default()
        };
        assert_eq!(p.force_reference(&at(0.0, 0.0), &r), 0.0);
    }
}
