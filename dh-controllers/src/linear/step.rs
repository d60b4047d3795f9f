//! Closed-loop step responses with exact delays, by fixed-step RK4 simulation.
//!
//! The loop (Fig. 2 and 6 of the paper): the velocity controller's force reference
//! `F_ref = K_Pvel (v_ref - v)` passes through the delay `d` (a delay line of past
//! `F_ref` samples, linearly interpolated between steps; the delay is exact, no Pade) and
//! the force dynamics G_F, realised as two first-order pressure lags weighted by the areas
//! (`F = alpha p_a + beta p_b`, see [`ForceDynamics`](super::response::ForceDynamics)),
//! and accelerates the mass: `m dv/dt = F`, `dx/dt = v`.
//!
//! - Velocity loop: `v_ref = 1` m/s from t = 0 on; the output is `v`.
//! - Position loop: `x_ref = 1` m from t = 0 on, `v_ref = G_p (x_ref - x)` with the
//!   modified PID of eq 24 simulated in continuous form (states of the P lag, the
//!   integrator and the derivative filter); the output is `x`.
//!
//! Everything is at rest before t = 0, so `F_ref(t) = 0` for t < 0 exactly (the jump at
//! t = 0 is not smeared by the interpolation).

use serde::{Deserialize, Serialize};

use nalgebra::SVector;

use dh_core::error::{check_non_negative, check_positive, Number};
use dh_core::ode::{rk4_step, RK4_STAGE_FRACTIONS};
use dh_core::{DhError, Result, Within};

use super::config::{ModifiedPid, StepConfig};
use super::response::PlantParams;

/// A settling time only counts if the output entered its band for good within this
/// fraction of the horizon (so it is seen to stay inside for the remaining 20 %); later
/// or never is reported as not settled.
pub const SETTLE_HORIZON_FRACTION: f64 = 0.8;

/// Which loop a step response belongs to.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum LoopKind {
    /// Unit velocity step, output v (m/s).
    Velocity,
    /// Unit position step, output x (m).
    Position,
}

/// The figures of merit of one unit step response.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct StepMetrics {
    /// The plant simulated.
    pub plant: PlantParams,
    /// Overshoot (max output - 1) x 100 (%), 0 if the output never exceeds 1.
    pub overshoot_percent: f64,
    /// Time of the output's maximum (s).
    pub peak_time_s: f64,
    /// Time after which the output stays within 2 % of 1 (s), `None` if not settled
    /// (see [`SETTLE_HORIZON_FRACTION`]).
    pub settling_time_2pct_s: Option<f64>,
    /// Time after which the output stays within 5 % of 1 (s), `None` if not settled.
    pub settling_time_5pct_s: Option<f64>,
    /// Output at the end of the horizon.
    pub final_value: f64,
}

/// One unit step response: its metrics and the output sampled every `output_step_s`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StepResponse {
    /// The figures of merit.
    pub metrics: StepMetrics,
    /// Spacing of `output` (s): the configured output step rounded to whole RK4 steps.
    pub output_step_s: f64,
    /// The output at t = 0, output_step_s, 2 output_step_s, ...
    pub output: Vec<f64>,
}

/// One closed loop to simulate: the loop, the plant, the cylinder and the controllers.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct LoopSpec {
    /// Velocity or position loop.
    pub kind: LoopKind,
    /// The plant (mass, pressure time constants, delay).
    pub plant: PlantParams,
    /// Piston area `A_A` (m^2).
    pub area_a: f64,
    /// Annulus area `A_B` (m^2).
    pub area_b: f64,
    /// Velocity controller gain `K_Pvel` (N s/m).
    pub velocity_gain: f64,
    /// Position controller (used by the position loop only).
    pub pid: ModifiedPid,
}

impl LoopSpec {
    /// Checks every parameter.
    pub fn validate(&self) -> Result<()> {
        let p = &self.plant;
        check_positive("plant.mass", p.mass)?;
        check_non_negative("plant.tau_a", p.tau_a)?;
        check_non_negative("plant.tau_b", p.tau_b)?;
        check_non_negative("plant.delay", p.delay)?;
        check_positive("area_a", self.area_a)?;
        check_positive("area_b", self.area_b)?;
        check_positive("velocity_gain", self.velocity_gain)?;
        if self.kind == LoopKind::Position {
            self.pid.validate().within("position_pid")?;
        }
        Ok(())
    }
}

// State: [p_a, p_b, v, x, z_p, z_i, z_d] -- the two pressure lags' outputs (N of force
// reference), velocity, position, the PID's P lag, integrator and derivative filter.
type State = SVector<f64, 7>;

/// Branch-free coefficients of the loop's state equations. A zero time constant turns its
/// lag into a pass-through: the lag's inverse time constant is 0 (its state stays 0) and
/// its weight moves to the direct term.
#[derive(Debug, Clone, Copy)]
struct Coeffs {
    inv_tau_a: f64,
    inv_tau_b: f64,
    w_a: f64,
    w_b: f64,
    w_direct: f64,
    inv_mass: f64,
    k_pvel: f64,
    // PID: P = w_p z_p + kp_direct e; dz_p = (kp e - z_p) inv_tau_p.
    kp: f64,
    inv_tau_p: f64,
    w_p: f64,
    kp_direct: f64,
    ki: f64,
    // D = kd_tau (e - z_d); dz_d = (e - z_d) inv_tau_d.
    kd_tau: f64,
    inv_tau_d: f64,
}

impl Coeffs {
    fn new(spec: &LoopSpec) -> Self {
        let p = &spec.plant;
        let sum = spec.area_a + spec.area_b;
        let (alpha, beta) = (spec.area_a / sum, spec.area_b / sum);
        let lag = |tau: f64, w: f64| {
            if tau > 0.0 {
                (1.0 / tau, w, 0.0)
            } else {
                (0.0, 0.0, w)
            }
        };
        let (inv_tau_a, w_a, da) = lag(p.tau_a, alpha);
        let (inv_tau_b, w_b, db) = lag(p.tau_b, beta);
        let pid = &spec.pid;
        let (inv_tau_p, w_p, kp_direct) = if pid.tau_p > 0.0 {
            (1.0 / pid.tau_p, 1.0, 0.0)
        } else {
            (0.0, 0.0, pid.kp)
        };
        let (kd_tau, inv_tau_d) = if pid.kd != 0.0 {
            (pid.kd / pid.tau_d, 1.0 / pid.tau_d)
        } else {
            (0.0, 0.0)
        };
        Self {
            inv_tau_a,
            inv_tau_b,
            w_a,
            w_b,
            w_direct: da + db,
            inv_mass: 1.0 / p.mass,
            k_pvel: spec.velocity_gain,
            kp: pid.kp,
            inv_tau_p,
            w_p,
            kp_direct,
            ki: pid.ki,
            kd_tau,
            inv_tau_d,
        }
    }

    /// The undelayed force reference F_ref at state `s`.
    #[inline(always)]
    fn f_ref<const POS: bool>(&self, s: &State) -> f64 {
        let v_ref = if POS {
            let e = 1.0 - s[3];
            self.w_p * s[4] + self.kp_direct * e + s[5] + self.kd_tau * (e - s[6])
        } else {
            1.0
        };
        self.k_pvel * (v_ref - s[2])
    }

    /// The state derivative with the delayed force reference `u` (N).
    #[inline(always)]
    fn deriv<const POS: bool>(&self, s: &State, u: f64) -> State {
        let force = self.w_a * s[0] + self.w_b * s[1] + self.w_direct * u;
        let mut ds = [
            (u - s[0]) * self.inv_tau_a,
            (u - s[1]) * self.inv_tau_b,
            force * self.inv_mass,
            s[2],
            0.0,
            0.0,
            0.0,
        ];
        if POS {
            let e = 1.0 - s[3];
            ds[4] = (self.kp * e - s[4]) * self.inv_tau_p;
            ds[5] = self.ki * e;
            ds[6] = (e - s[6]) * self.inv_tau_d;
        }
        State::from(ds)
    }
}

/// Settling bookkeeping for one band: the time the output last entered the band, by
/// linear interpolation between the samples around the crossing.
#[derive(Debug, Clone, Copy)]
struct Band {
    width: f64,
    /// The error |y - 1| of the previous sample if it was outside the band.
    outside: Option<f64>,
    entered_at: f64,
}

impl Band {
    fn new(width: f64, y0: f64) -> Self {
        let mut b = Self {
            width,
            outside: None,
            entered_at: 0.0,
        };
        b.update(0.0, 0.0, y0);
        b
    }

    #[inline(always)]
    fn update(&mut self, t: f64, h: f64, y: f64) {
        let err = (y - 1.0).abs();
        if err <= self.width {
            if let Some(prev) = self.outside.take() {
                // prev > width >= err: the crossing lies in (t - h, t].
                let frac = (prev - self.width) / (prev - err);
                self.entered_at = t - h + h * frac.clamp(0.0, 1.0);
            }
        } else {
            // Outside, or NaN (counts as outside).
            self.outside = Some(if err.is_nan() { f64::INFINITY } else { err });
        }
    }

    fn settling_time(&self, horizon: f64) -> Option<f64> {
        if self.outside.is_some() || self.entered_at > SETTLE_HORIZON_FRACTION * horizon {
            None
        } else {
            Some(self.entered_at)
        }
    }
}

/// Simulates the unit step of `spec` with `config`; `history` is scratch memory for the
/// delay line (a ring buffer of about `delay / step_s` samples, reused between calls to
/// avoid allocation).
///
/// Errors: invalid parameters, a delay shorter than the step (other than 0), or a
/// non-finite state (a violently unstable loop).
pub fn simulate_step_with(
    spec: &LoopSpec,
    config: &StepConfig,
    history: &mut Vec<f64>,
) -> Result<StepResponse> {
    spec.validate()?;
    config.validate().within("step")?;
    let h = config.step_s;
    let plant = &spec.plant;
    if plant.delay > 0.0 && plant.delay < h {
        return Err(DhError::InvalidParameter {
            field: "plant.delay".into(),
            value: plant.delay,
            reason: format!("must be 0 or at least the simulation step {} s", Number(h)),
        });
    }
    match spec.kind {
        LoopKind::Velocity => run::<false>(spec, config, history),
        LoopKind::Position => run::<true>(spec, config, history),
    }
}

fn run<const POS: bool>(
    spec: &LoopSpec,
    config: &StepConfig,
    history: &mut Vec<f64>,
) -> Result<StepResponse> {
    let h = config.step_s;
    let plant = &spec.plant;
    let co = Coeffs::new(spec);
    let steps = config.steps();
    let stride = config.output_stride();
    let horizon = steps as f64 * h;
    // The delay in steps, snapped to an integer when it is one up to rounding, so that the
    // jump of F_ref at t = 0 arrives exactly at a step boundary.
    let delay_steps = {
        let ds = plant.delay / h;
        if (ds - ds.round()).abs() < 1e-9 * ds.max(1.0) {
            ds.round()
        } else {
            ds
        }
    };
    let zero_delay = plant.delay == 0.0;

    // The delay line: a ring buffer of the samples F_ref(k h); while integrating the step
    // (n h, (n+1) h) it holds k = n - cap + 1 ..= n, and the queries need
    // k >= n - floor(delay_steps) - 1, so a capacity of floor(delay_steps) + 3 suffices;
    // it is rounded up to a power of two so that the index wraps with a mask.
    let cap = (delay_steps.floor() as usize)
        .min(steps)
        .saturating_add(3)
        .next_power_of_two();
    let mask = cap - 1;
    history.clear();
    history.resize(cap, 0.0);
    // Delayed F_ref at time (n + theta) h, linearly interpolated between the samples.
    // Inside the step the input is continuous; at its end (theta = 1) the left limit is
    // taken, so F_ref(t) = 0 for t <= 0 there and for t < 0 elsewhere.
    let delayed = |hist: &[f64], n: usize, theta: f64| -> f64 {
        let pos = n as f64 + theta - delay_steps;
        if pos < 0.0 || (theta >= 1.0 && pos <= 0.0) {
            return 0.0;
        }
        let k = (pos as usize).min(n);
        let a = hist[k & mask];
        let frac = pos - k as f64;
        if k < n && frac > 0.0 {
            a + (hist[(k + 1) & mask] - a) * frac
        } else {
            a
        }
    };
    let output_of = |s: &State| if POS { s[3] } else { s[2] };

    let mut s = State::zeros();
    history[0] = co.f_ref::<POS>(&s);
    let mut output = Vec::with_capacity(steps / stride + 1);
    let y0 = output_of(&s);
    output.push(y0);
    let (mut peak, mut peak_n) = (y0, 0usize);
    let mut band2 = Band::new(0.02, y0);
    let mut band5 = Band::new(0.05, y0);

    for n in 0..steps {
        s = if zero_delay {
            rk4_step(&s, h, |_, y: &State| co.deriv::<POS>(y, co.f_ref::<POS>(y)))
        } else {
            // The delayed F_ref at the stage times (n + RK4_STAGE_FRACTIONS[stage]) h; the
            // two middle stages share theirs (interpolating it twice costs `dh robust` 10 %).
            let [t0, th, _, t1] = RK4_STAGE_FRACTIONS;
            let uh = delayed(history, n, th);
            let u = [delayed(history, n, t0), uh, uh, delayed(history, n, t1)];
            rk4_step(&s, h, |stage, y: &State| co.deriv::<POS>(y, u[stage]))
        };
        let t = (n + 1) as f64 * h;
        let y = output_of(&s);
        if !y.is_finite() || !s.iter().all(|v| v.is_finite()) {
            return Err(DhError::NonFiniteState {
                time: t,
                state: if POS {
                    "position loop state"
                } else {
                    "velocity loop state"
                },
            });
        }
        history[(n + 1) & mask] = co.f_ref::<POS>(&s);
        if y > peak {
            peak = y;
            peak_n = n + 1;
        }
        band2.update(t, h, y);
        band5.update(t, h, y);
        if (n + 1) % stride == 0 {
            output.push(y);
        }
    }

    Ok(StepResponse {
        metrics: StepMetrics {
            plant: *plant,
            overshoot_percent: ((peak - 1.0) * 100.0).max(0.0),
            peak_time_s: peak_n as f64 * h,
            settling_time_2pct_s: band2.settling_time(horizon),
            settling_time_5pct_s: band5.settling_time(horizon),
            final_value: output_of(&s),
        },
        output_step_s: stride as f64 * h,
        output,
    })
}

/// [`simulate_step_with`] with its own scratch memory.
///
/// ```
/// use dh_controllers::linear::{LoopKind, LoopSpec, ModifiedPid, PlantParams, StepConfig};
/// use dh_controllers::linear::simulate_step;
///
/// let spec = LoopSpec {
///     kind: LoopKind::Velocity,
///     plant: PlantParams { mass: 250.0, tau_a: 6.4e-3, tau_b: 6.4e-3, delay: 7e-3 },
///     area_a: 1.2566e-3,
///     area_b: 9.4248e-4,
///     velocity_gain: 19000.0,
///     pid: ModifiedPid::paper(),
/// };
/// let r = simulate_step(&spec, &StepConfig::velocity_paper()).unwrap();
/// assert!((r.metrics.overshoot_percent - 35.1).abs() < 0.1);
/// ```
pub fn simulate_step(spec: &LoopSpec, config: &StepConfig) -> Result<StepResponse> {
    let mut history = Vec::new();
    simulate_step_with(spec, config, &mut history)
}

#[cfg(test)]
mod tests {
    use super::*;

    const AA: f64 = std::f64::consts::PI * 0.02 * 0.02;
    const AB: f64 = std::f64::consts::PI * (0.02 * 0.02 - 0.01 * 0.01);

    fn spec(kind: LoopKind, plant: PlantParams, k: f64, pid: ModifiedPid) -> LoopSpec {
        LoopSpec {
            kind,
            plant,
            area_a: AA,
            area_b: AB,
            velocity_gain: k,
            pid,
        }
    }

    fn plant(mass: f64, tau_a: f64, tau_b: f64, delay: f64) -> PlantParams {
        PlantParams {
            mass,
            tau_a,
            tau_b,
            delay,
        }
    }

    fn step_config(duration_s: f64, step_s: f64, output_step_s: f64) -> StepConfig {
        StepConfig {
            duration_s,
            step_s,
            output_step_s,
        }
    }

    fn cfg(duration: f64) -> StepConfig {
        step_config(duration, 10e-6, 1e-3)
    }

    /// The unit step of `kind` around `plant` with K = 19000 and the paper's PID.
    fn paper_step(kind: LoopKind, plant: PlantParams, c: &StepConfig) -> StepResponse {
        simulate_step(&spec(kind, plant, 19000.0, ModifiedPid::paper()), c).unwrap()
    }

    #[test]
    fn first_order_loop_without_lags_or_delay() {
        // tau = 0, d = 0: v' = K/m (1 - v), v = 1 - exp(-t K/m).
        let r = paper_step(LoopKind::Velocity, plant(250.0, 0.0, 0.0, 0.0), &cfg(0.2));
        let a = 19000.0 / 250.0;
        for (i, &v) in r.output.iter().enumerate() {
            let t = i as f64 * r.output_step_s;
            assert!((v - (1.0 - (-a * t).exp())).abs() < 1e-9, "t = {t}");
        }
        assert_eq!(r.metrics.overshoot_percent, 0.0);
        let ts = r.metrics.settling_time_2pct_s.unwrap();
        assert!((ts - 0.02f64.ln().abs() / a).abs() < 2e-5, "{ts}");
    }

    #[test]
    fn pure_delay_shifts_the_response() {
        // tau = 0 with delay d: v(t) = 1 - exp(-(t - d) K/m) for t in [d, 2d]... i.e.
        // until the feedback arrives: F stays K for t in [d, 2d], so v = K (t - d)/m there.
        let d = 5e-3;
        let r = paper_step(
            LoopKind::Velocity,
            plant(250.0, 0.0, 0.0, d),
            &step_config(0.1, 10e-6, 10e-6),
        );
        let a = 19000.0 / 250.0;
        for (i, &v) in r.output.iter().enumerate() {
            let t = i as f64 * r.output_step_s;
            let expect = if t <= d {
                0.0
            } else if t <= 2.0 * d {
                a * (t - d)
            } else {
                continue;
            };
            assert!((v - expect).abs() < 1e-9, "t = {t}: {v} vs {expect}");
        }
    }

    #[test]
    fn lag_matches_analytic_response() {
        // d = 0, tau_A = tau_B = tau: v/v_ref = K/(m s (tau s + 1) + K), a second-order
        // loop; check the final value and compare the peak with the analytic one.
        let tau = 5e-3;
        let r = paper_step(LoopKind::Velocity, plant(250.0, tau, tau, 0.0), &cfg(0.5));
        // s^2 + s/tau + K/(m tau) = 0: wn^2 = K/(m tau), 2 zeta wn = 1/tau.
        let wn = (19000.0 / (250.0 * tau)).sqrt();
        let zeta = 1.0 / (2.0 * tau * wn);
        let os = 100.0 * (-zeta * std::f64::consts::PI / (1.0 - zeta * zeta).sqrt()).exp();
        assert!((r.metrics.overshoot_percent - os).abs() < 1e-4, "{r:?}");
        assert!((r.metrics.final_value - 1.0).abs() < 1e-9);
    }

    #[test]
    fn position_step_settles_to_one_and_overshoots() {
        let r = paper_step(
            LoopKind::Position,
            plant(500.0, 6.4e-3, 6.4e-3, 7e-3),
            &step_config(3.0, 20e-6, 5e-3),
        );
        assert!(r.metrics.overshoot_percent > 0.0);
        assert!((r.metrics.final_value - 1.0).abs() < 0.02);
        assert!(r.metrics.settling_time_2pct_s.is_some());
        assert_eq!(r.output.len(), 601);
    }

    #[test]
    fn delay_longer_than_the_horizon_leaves_the_loop_at_rest() {
        let r = paper_step(
            LoopKind::Velocity,
            plant(250.0, 1e-3, 2e-3, 0.2),
            &step_config(0.1, 1e-4, 1e-3),
        );
        assert!(r.output.iter().all(|&v| v == 0.0));
        assert_eq!(r.metrics.settling_time_2pct_s, None);
    }

    #[test]
    fn bad_inputs_are_errors() {
        let plant = plant(-1.0, 1e-3, 1e-3, 1e-3);
        let pid = ModifiedPid::paper();
        let c = cfg(0.1);
        assert!(simulate_step(&spec(LoopKind::Velocity, plant, 1.0, pid), &c).is_err());
        let plant = PlantParams {
            mass: 1.0,
            delay: 1e-6,
            ..plant
        };
        assert!(simulate_step(&spec(LoopKind::Velocity, plant, 1.0, pid), &c).is_err());
    }
}
