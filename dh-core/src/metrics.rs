//! Metrics of a simulated run.

use serde::{Deserialize, Serialize};

use crate::sim::{valve_switches, Trace};
use crate::valve::PerPath;

/// Summary figures of a trace. SI units; the field names carry them.
///
/// Position errors compare the *true* position with the reference (the controller only sees
/// the quantised one); they are `None` for a run without a motion reference.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Metrics {
    /// Largest |x_ref - x| (m).
    pub max_position_error_m: Option<f64>,
    /// Root mean square of x_ref - x over the trace (m).
    pub rms_position_error_m: Option<f64>,
    /// Largest |v| of the piston (m/s).
    pub peak_velocity_m_per_s: f64,
    /// Max position error / peak velocity (s): the paper's performance index.
    pub performance_index_s: Option<f64>,
    /// Largest |F_ref - F| of the hydraulic force (N).
    pub max_force_error_n: f64,
    /// Individual valve switchings (openings plus closings) per path.
    pub valve_switches: PerPath<u64>,
}

impl Metrics {
    /// Computes the metrics of `trace`.
    pub fn of(trace: &Trace) -> Self {
        let mut max_err: f64 = 0.0;
        let mut sum_sq = 0.0;
        let mut peak_v: f64 = 0.0;
        let mut max_f: f64 = 0.0;
        for r in &trace.rows {
            let e = r.reference - r.state.position;
            max_err = max_err.max(e.abs());
            sum_sq += e * e;
            peak_v = peak_v.max(r.state.velocity.abs());
            max_f = max_f.max((r.force_reference - r.state.force).abs());
        }
        let n = trace.rows.len().max(1) as f64;
        let motion = trace.motion_reference;
        Self {
            max_position_error_m: motion.then_some(max_err),
            rms_position_error_m: motion.then_some((sum_sq / n).sqrt()),
            peak_velocity_m_per_s: peak_v,
            performance_index_s: (motion && peak_v > 0.0).then(|| max_err / peak_v),
            max_force_error_n: max_f,
            valve_switches: valve_switches(trace),
        }
    }

    /// Total switchings over the four paths.
    pub fn total_switches(&self) -> u64 {
        let s = &self.valve_switches;
        s.pa + s.at + s.pb + s.bt
    }
}
