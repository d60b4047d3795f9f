//! Metrics of a simulated run.

use serde::{Deserialize, Serialize};

use crate::trace::{Trace, TraceRow};
use crate::valve::{Path, PerPath, ValveCommand};

/// Summary figures of a trace. SI units; the field names carry them.
///
/// Position errors compare the *true* position with the reference (the controller only sees
/// the quantised one); they are `None` for a run without a motion reference. A simulation
/// computes them at every sensor sample ([`MetricsAccumulator`], [`Simulation::metrics`]),
/// whatever `run.trace_every` keeps in the trace; [`Metrics::of`] computes them over the
/// rows of a trace.
///
/// [`Simulation::metrics`]: crate::Simulation::metrics
///
/// The performance index is the paper's (Linjama, Huova, Huhtala 2016, section 3.4: "the
/// peak velocity is 225 mm/s and the maximum position tracking error is 0.52 mm. Thus, the
/// performance index is 0.0023 s"): the largest position error divided by the peak velocity
/// of the *trajectory*, [`Metrics::reference_peak_velocity_m_per_s`]. The same error divided
/// by the simulated piston's peak speed is kept as
/// [`Metrics::performance_index_simulated_peak_s`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Metrics {
    /// Largest |x_ref - x| (m).
    pub max_position_error_m: Option<f64>,
    /// Root mean square of x_ref - x over the trace (m).
    pub rms_position_error_m: Option<f64>,
    /// Largest |v| of the simulated piston (m/s).
    pub peak_velocity_m_per_s: f64,
    /// Largest |v_ref| of the trajectory over the trace's samples (m/s): 0.225 for the
    /// paper's quintic (1.875 x 120 mm / 1 s). `None` without a motion reference.
    pub reference_peak_velocity_m_per_s: Option<f64>,
    /// Max position error / the trajectory's peak velocity (s): the paper's performance
    /// index. `None` without a motion reference, or when the reference never moves (its
    /// peak velocity is 0, e.g. a hold or a `step` trajectory, whose rate is zero).
    pub performance_index_s: Option<f64>,
    /// Max position error / the simulated piston's peak speed (s). `None` without a motion
    /// reference or when the piston never moves.
    pub performance_index_simulated_peak_s: Option<f64>,
    /// Largest |F_ref - F| of the hydraulic force (N).
    pub max_force_error_n: f64,
    /// Individual valve switchings (openings plus closings) per path.
    pub valve_switches: PerPath<u64>,
}

impl Metrics {
    /// Computes the metrics of `trace` (over its recorded rows).
    pub fn of(trace: &Trace) -> Self {
        let mut acc = MetricsAccumulator::default();
        for r in &trace.rows {
            acc.push(r);
        }
        acc.finish(trace.motion_reference)
    }

    /// Total switchings over the four paths.
    pub fn total_switches(&self) -> u64 {
        let s = &self.valve_switches;
        s.pa + s.at + s.pb + s.bt
    }
}

/// The metrics of a run computed sample by sample, at the rate the rows are pushed:
/// [`Simulation::run`](crate::Simulation::run) pushes every sensor sample, whatever
/// `run.trace_every` keeps in the trace. No allocation.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct MetricsAccumulator {
    max_err: f64,
    sum_sq: f64,
    rows: usize,
    peak_v: f64,
    peak_ref_v: f64,
    max_f: f64,
    switches: PerPath<u64>,
    last_command: Option<ValveCommand>,
}

impl MetricsAccumulator {
    /// Adds one sample.
    #[inline]
    pub fn push(&mut self, r: &TraceRow) {
        let e = r.reference - r.state.position;
        self.max_err = self.max_err.max(e.abs());
        self.sum_sq += e * e;
        self.rows += 1;
        self.peak_v = self.peak_v.max(r.state.velocity.abs());
        self.peak_ref_v = self.peak_ref_v.max(r.reference_rate.abs());
        self.max_f = self.max_f.max((r.force_reference - r.state.force).abs());
        if let Some(last) = self.last_command {
            for p in Path::ALL {
                *self.switches.get_mut(p) +=
                    u64::from((last.get(p) ^ r.command.get(p)).count_ones());
            }
        }
        self.last_command = Some(r.command);
    }

    /// The metrics of the samples pushed so far; `motion_reference` as
    /// [`Trace::motion_reference`].
    pub fn finish(&self, motion_reference: bool) -> Metrics {
        let (max_err, peak_v, peak_ref_v) = (self.max_err, self.peak_v, self.peak_ref_v);
        let n = self.rows.max(1) as f64;
        let motion = motion_reference;
        Metrics {
            max_position_error_m: motion.then_some(max_err),
            rms_position_error_m: motion.then_some((self.sum_sq / n).sqrt()),
            peak_velocity_m_per_s: peak_v,
            reference_peak_velocity_m_per_s: motion.then_some(peak_ref_v),
            performance_index_s: (motion && peak_ref_v > 0.0).then(|| max_err / peak_ref_v),
            performance_index_simulated_peak_s: (motion && peak_v > 0.0).then(|| max_err / peak_v),
            max_force_error_n: self.max_f,
            valve_switches: self.switches,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::TraceRow;

    fn row(reference: f64, reference_rate: f64, position: f64, velocity: f64) -> TraceRow {
        let mut r = TraceRow {
            reference,
            reference_rate,
            ..TraceRow::default()
        };
        r.state.position = position;
        r.state.velocity = velocity;
        r
    }

    #[test]
    fn performance_index_divides_by_the_trajectory_peak_velocity() {
        // Errors 1, 2 (the largest), 0.5 mm; reference rates up to |-0.2| m/s (negative:
        // the magnitude counts); the piston peaks at 0.25 m/s.
        let trace = Trace {
            motion_reference: true,
            rows: vec![
                row(0.200, 0.1, 0.199, 0.05),
                row(0.210, -0.2, 0.208, 0.25),
                row(0.220, 0.15, 0.2195, -0.1),
            ],
        };
        let m = Metrics::of(&trace);
        let max_err = m.max_position_error_m.unwrap();
        assert!((max_err - 2e-3).abs() < 1e-12);
        assert_eq!(m.reference_peak_velocity_m_per_s, Some(0.2));
        assert_eq!(m.peak_velocity_m_per_s, 0.25);
        assert_eq!(m.performance_index_s, Some(max_err / 0.2));
        assert_eq!(m.performance_index_simulated_peak_s, Some(max_err / 0.25));
        assert!((m.performance_index_s.unwrap() - 0.01).abs() < 1e-12);
    }

    #[test]
    fn performance_index_is_none_when_the_reference_does_not_move() {
        // A position step: its rate is zero, the piston moves.
        let trace = Trace {
            motion_reference: true,
            rows: vec![row(0.2, 0.0, 0.2, 0.0), row(0.21, 0.0, 0.2, 0.1)],
        };
        let m = Metrics::of(&trace);
        assert_eq!(m.reference_peak_velocity_m_per_s, Some(0.0));
        assert_eq!(m.performance_index_s, None);
        assert!(m.performance_index_simulated_peak_s.is_some());
        // Without a motion reference there are no position metrics.
        let force = Trace {
            motion_reference: false,
            ..trace
        };
        let m = Metrics::of(&force);
        assert_eq!(m.reference_peak_velocity_m_per_s, None);
        assert_eq!(m.performance_index_s, None);
        assert_eq!(m.performance_index_simulated_peak_s, None);
    }
}
