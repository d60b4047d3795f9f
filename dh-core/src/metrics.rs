//! Metrics of a simulated run.

use serde::{Deserialize, Serialize};

use crate::energy::EnergyMetrics;
use crate::trace::{Trace, TraceRow};
use crate::valve::{Path, PerPath, ValveCommand, MAX_VALVES};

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
    /// The switchings of each valve, per path, in the order the valve description lists
    /// its valves (bit `i` of the opening code is valve `i`): with the paper's equal-size
    /// coding valve `i` is open exactly when the opening exceeds `i`. Each list sums to
    /// the path's [`valve_switches`](Self::valve_switches).
    pub valve_switches_per_valve: PerPath<Vec<u64>>,
    /// The highest switching frequency of any one valve (Hz): the largest per-valve count
    /// of [`valve_switches_per_valve`](Self::valve_switches_per_valve) divided by the
    /// duration of the samples (first to last). Openings and closings both count, so a
    /// valve opening and closing once a second has 2 Hz. 0 for a run of one sample.
    pub max_valve_switching_frequency_hz: f64,
    /// The shortest time between two successive switchings of one valve (s), over every
    /// valve; `None` when no valve switched twice.
    pub min_valve_switch_interval_s: Option<f64>,
    /// The energy account of the run (`None` if the plant keeps none, and from
    /// [`Metrics::of`], which sees only the trace): integrated at the plant's rate.
    pub energy: Option<EnergyMetrics>,
}

impl Metrics {
    /// Computes the metrics of `trace` (over its recorded rows). The trace does not say how
    /// many valves each DFCU has, so each per-valve list runs up to the highest valve ever
    /// commanded open ([`Metrics::of_valves`] gives whole lists); there is no energy
    /// account.
    pub fn of(trace: &Trace) -> Self {
        Self::of_accumulated(trace, MetricsAccumulator::default())
    }

    /// [`Metrics::of`] with the number of valves of each DFCU, so that every per-valve
    /// list has one entry per valve.
    pub fn of_valves(trace: &Trace, valves: PerPath<usize>) -> Self {
        Self::of_accumulated(trace, MetricsAccumulator::new(valves))
    }

    fn of_accumulated(trace: &Trace, mut acc: MetricsAccumulator) -> Self {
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
/// `run.trace_every` keeps in the trace. No allocation per sample (the per-valve counts
/// are fixed arrays of [`MAX_VALVES`] per path).
#[derive(Debug, Clone, PartialEq)]
pub struct MetricsAccumulator {
    max_err: f64,
    sum_sq: f64,
    rows: usize,
    peak_v: f64,
    peak_ref_v: f64,
    max_f: f64,
    /// The valves of each DFCU, if known.
    valves: Option<PerPath<usize>>,
    /// Every valve ever commanded open, per path.
    seen: PerPath<u64>,
    /// Switchings per valve, and the time of each valve's last switching (NaN: none yet).
    switches: SwitchCounter,
    last_switch: PerPath<[f64; MAX_VALVES]>,
    min_interval: f64,
    first_time: f64,
    last_time: f64,
}

impl Default for MetricsAccumulator {
    /// An accumulator that does not know the DFCUs' valve counts (see [`Metrics::of`]).
    fn default() -> Self {
        Self {
            max_err: 0.0,
            sum_sq: 0.0,
            rows: 0,
            peak_v: 0.0,
            peak_ref_v: 0.0,
            max_f: 0.0,
            valves: None,
            seen: PerPath::default(),
            switches: SwitchCounter::default(),
            last_switch: PerPath::from_fn(|_| [f64::NAN; MAX_VALVES]),
            min_interval: f64::INFINITY,
            first_time: 0.0,
            last_time: 0.0,
        }
    }
}

impl MetricsAccumulator {
    /// An empty accumulator for DFCUs of `valves` valves each (at most [`MAX_VALVES`]).
    pub fn new(valves: PerPath<usize>) -> Self {
        Self {
            valves: Some(valves.map(|_, &n| n.min(MAX_VALVES))),
            ..Self::default()
        }
    }

    /// Adds one sample.
    #[inline]
    pub fn push(&mut self, r: &TraceRow) {
        let e = r.reference - r.state.position;
        self.max_err = self.max_err.max(e.abs());
        self.sum_sq += e * e;
        if self.rows == 0 {
            self.first_time = r.time;
        }
        self.last_time = r.time;
        self.rows += 1;
        self.peak_v = self.peak_v.max(r.state.velocity.abs());
        self.peak_ref_v = self.peak_ref_v.max(r.reference_rate.abs());
        self.max_f = self.max_f.max((r.force_reference - r.state.force).abs());
        let (times, min_interval) = (&mut self.last_switch, &mut self.min_interval);
        self.switches.record(&r.command, |p, i| {
            let last = &mut times.get_mut(p)[i];
            // NaN (no earlier switching) never lowers the minimum.
            let gap = r.time - *last;
            if gap < *min_interval {
                *min_interval = gap;
            }
            *last = r.time;
        });
        for p in Path::ALL {
            *self.seen.get_mut(p) |= r.command.get(p);
        }
    }

    /// The metrics of the samples pushed so far; `motion_reference` as
    /// [`Trace::motion_reference`]. No energy account ([`Metrics::energy`] is `None`).
    pub fn finish(&self, motion_reference: bool) -> Metrics {
        let (max_err, peak_v, peak_ref_v) = (self.max_err, self.peak_v, self.peak_ref_v);
        let n = self.rows.max(1) as f64;
        let motion = motion_reference;
        let per_valve = self.switches.per_valve(&match self.valves {
            Some(v) => v,
            None => self
                .seen
                .map(|_, seen| (u64::BITS - seen.leading_zeros()) as usize),
        });
        let busiest = Path::ALL
            .iter()
            .flat_map(|&p| per_valve.get(p).iter().copied())
            .max()
            .unwrap_or(0);
        let duration = self.last_time - self.first_time;
        Metrics {
            max_position_error_m: motion.then_some(max_err),
            rms_position_error_m: motion.then_some((self.sum_sq / n).sqrt()),
            peak_velocity_m_per_s: peak_v,
            reference_peak_velocity_m_per_s: motion.then_some(peak_ref_v),
            performance_index_s: (motion && peak_ref_v > 0.0).then(|| max_err / peak_ref_v),
            performance_index_simulated_peak_s: (motion && peak_v > 0.0).then(|| max_err / peak_v),
            max_force_error_n: self.max_f,
            valve_switches: self.switches.per_path(),
            valve_switches_per_valve: per_valve,
            max_valve_switching_frequency_hz: if duration > 0.0 {
                busiest as f64 / duration
            } else {
                0.0
            },
            min_valve_switch_interval_s: self.min_interval.is_finite().then_some(self.min_interval),
            energy: None,
        }
    }
}

/// Counts the switchings (an opening or a closing) of each valve from the successive
/// commands: one counter for the metrics ([`Metrics::valve_switches_per_valve`]) and the
/// wear figures of a fault run. Fixed arrays of [`MAX_VALVES`] per path: recording never
/// allocates.
#[derive(Debug, Clone, PartialEq)]
pub struct SwitchCounter {
    last: Option<ValveCommand>,
    counts: PerPath<[u64; MAX_VALVES]>,
}

impl Default for SwitchCounter {
    /// No command seen yet, no switching counted.
    fn default() -> Self {
        Self {
            last: None,
            counts: PerPath::from_fn(|_| [0; MAX_VALVES]),
        }
    }
}

impl SwitchCounter {
    /// Notes `command`: each valve whose bit differs from the previous command's (none for
    /// the first command) counts one switching, and `switched(path, valve)` is called for
    /// it, valves in increasing order, paths in [`Path::ALL`] order.
    #[inline]
    pub fn record(&mut self, command: &ValveCommand, mut switched: impl FnMut(Path, usize)) {
        if let Some(last) = self.last {
            for p in Path::ALL {
                let mut changed = last.get(p) ^ command.get(p);
                let counts = self.counts.get_mut(p);
                while changed != 0 {
                    let i = changed.trailing_zeros() as usize;
                    changed &= changed - 1;
                    counts[i] += 1;
                    switched(p, i);
                }
            }
        }
        self.last = Some(*command);
    }

    /// The switchings of each valve (valve `i` at index `i`), all [`MAX_VALVES`] per path.
    pub fn counts(&self) -> &PerPath<[u64; MAX_VALVES]> {
        &self.counts
    }

    /// The switchings of the first `valves` valves of each path (at most [`MAX_VALVES`]).
    pub fn per_valve(&self, valves: &PerPath<usize>) -> PerPath<Vec<u64>> {
        self.counts.map(|p, c| c[..*valves.get(p)].to_vec())
    }

    /// The switchings per path (the sum over its valves).
    pub fn per_path(&self) -> PerPath<u64> {
        self.counts.map(|_, c| c.iter().sum())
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
    fn switchings_are_counted_per_valve_with_frequency_and_interval() {
        let at = |t: f64, pa: u64, bt: u64| {
            let mut r = row(0.0, 0.0, 0.0, 0.0);
            r.time = t;
            r.command.pa = pa;
            r.command.bt = bt;
            r
        };
        // PA: 0 -> 0b011 (valves 0, 1 open) -> 0b001 (1 closes) -> 0b111 (1, 2 open);
        // BT: valve 3 opens at 1 s.
        let trace = Trace {
            motion_reference: false,
            rows: vec![
                at(0.0, 0, 0),
                at(0.5, 0b011, 0),
                at(1.0, 0b001, 0b1000),
                at(1.25, 0b111, 0b1000),
                at(2.0, 0b111, 0b1000),
            ],
        };
        let m = Metrics::of_valves(
            &trace,
            PerPath {
                pa: 4,
                at: 2,
                pb: 1,
                bt: 5,
            },
        );
        assert_eq!(m.valve_switches.pa, 5);
        assert_eq!(m.valve_switches_per_valve.pa, vec![1, 3, 1, 0]);
        assert_eq!(m.valve_switches_per_valve.at, vec![0, 0]);
        assert_eq!(m.valve_switches_per_valve.pb, vec![0]);
        assert_eq!(m.valve_switches_per_valve.bt, vec![0, 0, 0, 1, 0]);
        // The busiest valve (PA 1) switches 3 times in 2 s; its switchings 0.25 s apart
        // are the closest.
        assert_eq!(m.max_valve_switching_frequency_hz, 1.5);
        assert_eq!(m.min_valve_switch_interval_s, Some(0.25));
        // Without the valve counts the lists end at the highest valve ever open.
        let m = Metrics::of(&trace);
        assert_eq!(m.valve_switches_per_valve.pa, vec![1, 3, 1]);
        assert_eq!(m.valve_switches_per_valve.at, Vec::<u64>::new());
        assert_eq!(m.valve_switches_per_valve.bt, vec![0, 0, 0, 1]);
        assert_eq!(m.energy, None);
        // One switching per valve: no interval.
        let once = Trace {
            motion_reference: false,
            rows: vec![at(0.0, 0, 0), at(1.0, 0b1, 0)],
        };
        assert_eq!(Metrics::of(&once).min_valve_switch_interval_s, None);
        assert_eq!(Metrics::of(&once).max_valve_switching_frequency_hz, 1.0);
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
