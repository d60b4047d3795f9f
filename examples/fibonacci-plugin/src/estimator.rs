//! The explicit midpoint rule as a one-step pressure estimator.

use dh::plugin::*;

/// The explicit midpoint rule: `p(k+1) = p + Ts f(p + Ts/2 f(p, x), x + Ts/2 v)`. Second
/// order, like the paper's Heun, with one evaluation per candidate after the batched first
/// stage. Builds a [`Midpoint`]; no parameters.
///
/// ```toml
/// [controller.estimator]
/// type = "fib_midpoint"
/// ```
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MidpointConfig {}

#[typetag::serde(name = "fib_midpoint")]
impl EstimatorConfig for MidpointConfig {
    fn build(&self, _ctx: &ControlContext<'_>) -> Result<Box<dyn Estimator>> {
        Ok(Box::new(Midpoint))
    }
}

/// The running midpoint estimator (stateless). It offers no bounds, so the searches
/// predict every candidate with it.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Midpoint;

impl Estimator for Midpoint {
    fn predict(&self, step: &ChamberStep, candidates: &SideCandidates, out: &mut [f64]) {
        let (p, ts) = (step.pressure, step.sample_time);
        let x_mid = step.position + 0.5 * ts * step.velocity;
        // The first stage of every candidate at once (one flow-law evaluation per DFCU).
        step.rates(candidates, p, step.position, out);
        for (j, r) in out.iter_mut().enumerate() {
            let p_mid = p + 0.5 * ts * *r;
            *r = p + ts * step.rate(candidates, j, p_mid, x_mid);
        }
    }

    fn order(&self) -> u32 {
        2
    }
}
