//! The P velocity loop of eq 20 with the friction compensation of eq 29.

use serde::{Deserialize, Serialize};

use dh_core::error::{check_non_negative, check_positive};
use dh_core::{
    ControlContext, LinearOuterLoop, Measurements, OuterLoop, OuterLoopConfig, Reference, Result,
};

/// The P velocity controller of eq 20 with the friction compensation of eq 29:
///
/// ```text
/// F_ref = gain (v_ref - v_hat) + friction_compensation tanh(friction_compensation_gain v_hat)
///         [+ mass_estimate a_ref]
/// ```
///
/// As a stand-alone outer loop its reference is a velocity: [`Reference::rate`] is `v_ref`
/// and [`Reference::acceleration`] is `a_ref` (used only with `acceleration_feed_forward`).
/// It has no state; it builds a [`VelocityLoop`]. Every field has the paper's default.
///
/// ```toml
/// type = "velocity_p"
/// gain = 19000.0
/// friction_compensation = 250.0
/// friction_compensation_gain = 20000.0
/// acceleration_feed_forward = false
/// mass_estimate = 250.0
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct VelocityLoopConfig {
    /// Proportional gain `K_Pvel` (N s/m, > 0). Paper: 19000 (Example 2).
    pub gain: f64,
    /// Amplitude of the friction estimate `F_mu_hat` (N, >= 0; 0 disables). Paper: 250
    /// (eq 29), below the true Coulomb friction so that the loop stays stable at rest.
    pub friction_compensation: f64,
    /// Slope factor of the friction estimate's `tanh` (s/m, >= 0). Paper: 20000 (eq 29).
    pub friction_compensation_gain: f64,
    /// Whether to add `mass_estimate * a_ref` to the force reference. Default: off. Must be
    /// off inside a position loop, which has its own acceleration feed-forward
    /// (`entry = "velocity_acceleration_feed_forward"`).
    pub acceleration_feed_forward: bool,
    /// Moving mass estimate for the acceleration feed-forward (kg, >= 0). Typical: the
    /// smallest load, 250.
    pub mass_estimate: f64,
}

impl VelocityLoopConfig {
    /// The paper's velocity loop: `K_Pvel = 19000 N s/m`, friction compensation
    /// `250 tanh(20000 v)` N, no acceleration feed-forward.
    pub fn paper() -> Self {
        Self {
            gain: 19000.0,
            friction_compensation: 250.0,
            friction_compensation_gain: 20000.0,
            acceleration_feed_forward: false,
            mass_estimate: 250.0,
        }
    }

    /// Checks every field; errors name the fields (`gain`).
    pub fn validate(&self) -> Result<()> {
        check_positive("gain", self.gain)?;
        check_non_negative("friction_compensation", self.friction_compensation)?;
        check_non_negative(
            "friction_compensation_gain",
            self.friction_compensation_gain,
        )?;
        check_non_negative("mass_estimate", self.mass_estimate)
    }

    /// Validates the description and builds the loop.
    pub fn build_loop(&self) -> Result<VelocityLoop> {
        self.validate()?;
        Ok(VelocityLoop { config: *self })
    }
}

impl Default for VelocityLoopConfig {
    fn default() -> Self {
        Self::paper()
    }
}

#[typetag::serde(name = "velocity_p")]
impl OuterLoopConfig for VelocityLoopConfig {
    fn build(&self, ctx: &ControlContext<'_>) -> Result<Box<dyn OuterLoop>> {
        check_positive("sample_time", ctx.sample_time)?;
        Ok(Box::new(self.build_loop()?))
    }

    /// The P velocity loop of gain `gain` (K_Pvel); the friction compensation and the
    /// feed-forward are not part of the linear model.
    fn linear_model(&self) -> Option<LinearOuterLoop> {
        Some(LinearOuterLoop::velocity(self.gain))
    }
}

/// The running velocity loop, built by [`VelocityLoopConfig`] (validated, stateless).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VelocityLoop {
    config: VelocityLoopConfig,
}

impl VelocityLoop {
    /// The validated description.
    pub fn config(&self) -> &VelocityLoopConfig {
        &self.config
    }

    /// The friction estimate of eq 29 (N) at the estimated velocity `v_hat` (m/s): positive
    /// for positive velocity, so that adding it to the force reference pushes along the
    /// motion against the friction.
    #[inline]
    pub fn friction_estimate(&self, v_hat: f64) -> f64 {
        let c = &self.config;
        c.friction_compensation * (c.friction_compensation_gain * v_hat).tanh()
    }

    /// The force reference (N) of eq 20 plus friction compensation for the velocity
    /// reference `v_ref` and estimate `v_hat` (m/s), without acceleration feed-forward.
    #[inline]
    pub fn control(&self, v_ref: f64, v_hat: f64) -> f64 {
        self.config.gain * (v_ref - v_hat) + self.friction_estimate(v_hat)
    }
}

impl OuterLoop for VelocityLoop {
    fn force_reference(&mut self, measurements: &Measurements, reference: &Reference) -> f64 {
        let f = self.control(reference.rate, measurements.velocity);
        if self.config.acceleration_feed_forward {
            f + self.config.mass_estimate * reference.acceleration
        } else {
            f
        }
    }
}
