//! The modified PID position loop of eq 24 and 28, discretised at the sample time.

use serde::{Deserialize, Serialize};

use dh_core::error::{check_non_negative, check_positive};
use dh_core::{
    ControlContext, DhError, LinearOuterLoop, Measurements, OuterLoop, OuterLoopConfig, Reference,
    Result, Within,
};

use super::velocity::{VelocityLoop, VelocityLoopConfig};
use crate::pid::ModifiedPid;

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

/// How `G_p` is discretised at `Ts`.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Discretisation {
    /// Backward Euler, `s = (1 - z^-1)/Ts`, for every term (default): never rings.
    #[default]
    BackwardEuler,
    /// Tustin (bilinear), `s = 2/Ts (1 - z^-1)/(1 + z^-1)`, for every term: the filtered
    /// P and D terms and the integrator (the trapezoidal rule).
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

/// The modified PID position controller of eq 24 with the integrator dead zone of eq 28,
/// cascaded with the velocity loop it owns:
///
/// ```text
/// e     = x_ref - x_meas
/// v_ref = [v_traj +] Kp/(tau_p s + 1) e + KI/s e_I + KD s/(tau_D s + 1) e
/// F_ref = velocity.control(v_ref, v_hat) [+ mass_estimate a_traj]
/// ```
///
/// See the [module documentation](super) for the discretisation and the trajectory entry.
/// Builds a [`PositionPid`]. In a scenario file the gains are keys of the loop's table:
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
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(from = "PositionPidFile", into = "PositionPidFile")]
pub struct PositionPidConfig {
    /// The gains of eq 24 (`kp`, `tau_p`, `ki`, `kd`, `tau_d`), validated by
    /// [`ModifiedPid::validate`], the rule the linear analysis uses too. Paper: Example 3.
    pub pid: ModifiedPid,
    /// Half width of the integrator dead zone (m, >= 0): the integrator sees zero error while
    /// `|e| < integrator_dead_zone` (eq 28). Paper: 3e-4 (0.3 mm).
    pub integrator_dead_zone: f64,
    /// How the trajectory enters. Default: velocity feed-forward.
    pub entry: TrajectoryEntry,
    /// Moving mass estimate for the acceleration feed-forward (kg, >= 0). Typical: 250, the
    /// smallest load of the paper. Used only with `velocity_acceleration_feed_forward`.
    pub mass_estimate: f64,
    /// Discretisation of `G_p`. Default: backward Euler.
    pub discretisation: Discretisation,
    /// What the D term differentiates. Default: the sampled error.
    pub derivative: DerivativeInput,
    /// The inner velocity loop. Default: the paper's (eq 20, 29).
    pub velocity: VelocityLoopConfig,
}

/// The scenario-file form of [`PositionPidConfig`]: the gains flat beside the other keys.
#[derive(Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
struct PositionPidFile {
    kp: f64,
    tau_p: f64,
    ki: f64,
    kd: f64,
    tau_d: f64,
    integrator_dead_zone: f64,
    entry: TrajectoryEntry,
    mass_estimate: f64,
    discretisation: Discretisation,
    derivative: DerivativeInput,
    velocity: VelocityLoopConfig,
}

impl Default for PositionPidFile {
    fn default() -> Self {
        PositionPidConfig::paper().into()
    }
}

impl From<PositionPidFile> for PositionPidConfig {
    fn from(f: PositionPidFile) -> Self {
        Self {
            pid: ModifiedPid {
                kp: f.kp,
                tau_p: f.tau_p,
                ki: f.ki,
                kd: f.kd,
                tau_d: f.tau_d,
            },
            integrator_dead_zone: f.integrator_dead_zone,
            entry: f.entry,
            mass_estimate: f.mass_estimate,
            discretisation: f.discretisation,
            derivative: f.derivative,
            velocity: f.velocity,
        }
    }
}

impl From<PositionPidConfig> for PositionPidFile {
    fn from(c: PositionPidConfig) -> Self {
        let ModifiedPid {
            kp,
            tau_p,
            ki,
            kd,
            tau_d,
        } = c.pid;
        Self {
            kp,
            tau_p,
            ki,
            kd,
            tau_d,
            integrator_dead_zone: c.integrator_dead_zone,
            entry: c.entry,
            mass_estimate: c.mass_estimate,
            discretisation: c.discretisation,
            derivative: c.derivative,
            velocity: c.velocity,
        }
    }
}

impl PositionPidConfig {
    /// The paper's position loop (Example 3): [`ModifiedPid::paper`] (`Kp = 32 1/s`,
    /// `tau_p = 15 ms`, `KI = 120 1/s^2`, `KD = 0.4`, `tau_D = 2 ms`), dead zone 0.3 mm,
    /// velocity feed-forward, backward Euler, and the paper's velocity loop.
    pub fn paper() -> Self {
        Self {
            pid: ModifiedPid::paper(),
            integrator_dead_zone: 3e-4,
            entry: TrajectoryEntry::default(),
            mass_estimate: 250.0,
            discretisation: Discretisation::default(),
            derivative: DerivativeInput::default(),
            velocity: VelocityLoopConfig::paper(),
        }
    }

    /// Validates the description; errors name the fields (`kp`, `velocity.gain`).
    pub fn validate(&self) -> Result<()> {
        self.pid.validate()?;
        check_non_negative("integrator_dead_zone", self.integrator_dead_zone)?;
        check_non_negative("mass_estimate", self.mass_estimate)?;
        self.velocity.validate().within("velocity")?;
        if self.velocity.acceleration_feed_forward {
            return Err(DhError::InvalidConfig {
                field: "velocity.acceleration_feed_forward".to_owned(),
                reason: "must be false inside a position loop; use \
                         entry = \"velocity_acceleration_feed_forward\""
                    .to_owned(),
            });
        }
        Ok(())
    }

    /// Validates the description and builds the loop for the sample time `ts` (s), at rest.
    pub fn build_loop(&self, ts: f64) -> Result<PositionPid> {
        check_positive("sample_time", ts)?;
        self.validate()?;
        let g = &self.pid;
        let (tp, td) = (g.tau_p, g.tau_d);
        let (proportional, derivative, integrator) = match (self.discretisation, self.derivative) {
            (Discretisation::BackwardEuler, input) => {
                let p = Section::new(tp / (tp + ts), g.kp * ts / (tp + ts), 0.0);
                let a = td / (td + ts);
                let d = match input {
                    DerivativeInput::Error => {
                        let b = g.kd / (td + ts);
                        Section::new(a, b, -b)
                    }
                    DerivativeInput::VelocityEstimate => {
                        Section::new(a, g.kd * ts / (td + ts), 0.0)
                    }
                };
                (p, d, Integrator::BackwardEuler { gain: g.ki * ts })
            }
            (Discretisation::Tustin, input) => {
                let bp = g.kp * ts / (2.0 * tp + ts);
                let p = Section::new((2.0 * tp - ts) / (2.0 * tp + ts), bp, bp);
                let a = (2.0 * td - ts) / (2.0 * td + ts);
                let d = match input {
                    DerivativeInput::Error => {
                        let b = 2.0 * g.kd / (2.0 * td + ts);
                        Section::new(a, b, -b)
                    }
                    DerivativeInput::VelocityEstimate => {
                        let b = g.kd * ts / (2.0 * td + ts);
                        Section::new(a, b, b)
                    }
                };
                let integrator = Integrator::Trapezoidal {
                    half_gain: 0.5 * g.ki * ts,
                    previous: 0.0,
                };
                (p, d, integrator)
            }
        };
        Ok(PositionPid {
            integrator_dead_zone: self.integrator_dead_zone,
            entry: self.entry,
            mass_estimate: self.mass_estimate,
            derivative_input: self.derivative,
            velocity: self.velocity.build_loop().within("velocity")?,
            proportional,
            derivative,
            integrator,
            integral: 0.0,
            velocity_reference: 0.0,
        })
    }
}

impl Default for PositionPidConfig {
    fn default() -> Self {
        Self::paper()
    }
}

#[typetag::serde(name = "position_pid")]
impl OuterLoopConfig for PositionPidConfig {
    fn build(&self, ctx: &ControlContext<'_>) -> Result<Box<dyn OuterLoop>> {
        Ok(Box::new(self.build_loop(ctx.sample_time)?))
    }

    /// The velocity loop's K_Pvel (`velocity.gain`) inside the PID of eq 24 (`kp`, `tau_p`,
    /// `ki`, `kd`, `tau_d`); the dead zone, the trajectory entry, the derivative input and
    /// the discretisation are not part of the linear model.
    fn linear_model(&self) -> Option<LinearOuterLoop> {
        Some(LinearOuterLoop::velocity(self.velocity.gain).with_position(self.pid))
    }
}

/// `y(k) = a y(k-1) + b0 u(k) + b1 u(k-1)`, started at rest.
#[derive(Debug, Clone, Copy, PartialEq)]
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

/// The discrete integrator `KI/s` of the dead-zoned error.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Integrator {
    /// `I(k) = I(k-1) + gain e_I(k)`, `gain = KI Ts`.
    BackwardEuler { gain: f64 },
    /// `I(k) = I(k-1) + half_gain (e_I(k) + e_I(k-1))`, `half_gain = KI Ts / 2`.
    Trapezoidal { half_gain: f64, previous: f64 },
}

impl Integrator {
    /// The increment of the integral for the dead-zoned error `e_i`.
    #[inline]
    fn increment(&mut self, e_i: f64) -> f64 {
        match self {
            Integrator::BackwardEuler { gain } => *gain * e_i,
            Integrator::Trapezoidal {
                half_gain,
                previous,
            } => {
                let d = *half_gain * (e_i + *previous);
                *previous = e_i;
                d
            }
        }
    }
}

/// The running position loop, built by [`PositionPidConfig`]: the discretised sections of
/// `G_p`, the integrator and the velocity loop.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PositionPid {
    integrator_dead_zone: f64,
    entry: TrajectoryEntry,
    mass_estimate: f64,
    derivative_input: DerivativeInput,
    velocity: VelocityLoop,
    proportional: Section,
    derivative: Section,
    integrator: Integrator,
    integral: f64,
    velocity_reference: f64,
}

impl PositionPid {
    /// The velocity reference (m/s) behind the last force reference.
    pub fn velocity_reference(&self) -> f64 {
        self.velocity_reference
    }

    /// The integrator's output `KI/s e_I` (m/s) now.
    pub fn integral(&self) -> f64 {
        self.integral
    }

    /// The output of `G_p` for the error `e` (m) and error rate `e_rate` (m/s, used only by
    /// [`DerivativeInput::VelocityEstimate`]), advancing the state by one sample.
    #[inline]
    fn pid(&mut self, e: f64, e_rate: f64) -> f64 {
        let p = self.proportional.update(e);
        let e_i = if e.abs() >= self.integrator_dead_zone {
            e
        } else {
            0.0
        };
        self.integral += self.integrator.increment(e_i);
        let d = match self.derivative_input {
            DerivativeInput::Error => self.derivative.update(e),
            DerivativeInput::VelocityEstimate => self.derivative.update(e_rate),
        };
        p + self.integral + d
    }
}

impl OuterLoop for PositionPid {
    fn force_reference(&mut self, measurements: &Measurements, reference: &Reference) -> f64 {
        let e = reference.value - measurements.position;
        let g = self.pid(e, reference.rate - measurements.velocity);
        let v_ref = match self.entry {
            TrajectoryEntry::Feedback => g,
            TrajectoryEntry::VelocityFeedForward
            | TrajectoryEntry::VelocityAccelerationFeedForward => reference.rate + g,
        };
        self.velocity_reference = v_ref;
        let f = self.velocity.control(v_ref, measurements.velocity);
        match self.entry {
            TrajectoryEntry::VelocityAccelerationFeedForward => {
                f + self.mass_estimate * reference.acceleration
            }
            _ => f,
        }
    }
}
