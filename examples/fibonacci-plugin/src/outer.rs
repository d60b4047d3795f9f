//! A PD position loop with velocity and acceleration feed-forward.

use dh::plugin::*;

/// `F_ref = kp (x_ref - x) + kd (v_ref - v_hat) + mass_estimate a_ref`: the position error
/// straight to force, without the paper's inner velocity loop. Builds a [`PdPosition`].
///
/// Its linear part is still the paper's structure, `kd ((kp / kd) e - v_hat)`: a P velocity
/// loop of gain `kd` inside a P position loop of gain `kp / kd` (the feed-forward terms are
/// the trajectory's), which it declares for `dh robust` (`linear_model`; none without `kd`).
///
/// ```toml
/// [outer_loop]
/// type = "fib_pd_position"
/// kp = 6.0e5
/// kd = 19000.0
/// mass_estimate = 250.0
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PdPositionConfig {
    /// Position gain (N/m, > 0).
    pub kp: f64,
    /// Velocity gain (N s/m, >= 0).
    pub kd: f64,
    /// Mass of the acceleration feed-forward (kg, >= 0).
    pub mass_estimate: f64,
}

impl Default for PdPositionConfig {
    /// About the paper's loop gains folded together: `K_Pvel Kp = 19000 x 32` N/m and
    /// `K_Pvel = 19000` N s/m, with a 250 kg feed-forward.
    fn default() -> Self {
        Self {
            kp: 6.08e5,
            kd: 19000.0,
            mass_estimate: 250.0,
        }
    }
}

#[typetag::serde(name = "fib_pd_position")]
impl OuterLoopConfig for PdPositionConfig {
    fn build(&self, _ctx: &ControlContext<'_>) -> Result<Box<dyn OuterLoop>> {
        check_positive("kp", self.kp)?;
        check_non_negative("kd", self.kd)?;
        check_non_negative("mass_estimate", self.mass_estimate)?;
        Ok(Box::new(PdPosition { config: *self }))
    }

    fn linear_model(&self) -> Option<LinearOuterLoop> {
        (self.kd > 0.0).then(|| {
            LinearOuterLoop::velocity(self.kd).with_position(ModifiedPid {
                kp: self.kp / self.kd,
                tau_p: 0.0,
                ki: 0.0,
                kd: 0.0,
                tau_d: 0.0,
            })
        })
    }
}

/// The running PD loop (stateless), built by [`PdPositionConfig`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PdPosition {
    config: PdPositionConfig,
}

impl OuterLoop for PdPosition {
    fn force_reference(&mut self, m: &Measurements, r: &Reference) -> f64 {
        let c = &self.config;
        c.kp * (r.value - m.position)
            + c.kd * (r.rate - m.velocity)
            + c.mass_estimate * r.acceleration
    }
}
