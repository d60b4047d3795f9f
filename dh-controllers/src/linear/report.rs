//! The report of the full analysis and the function that builds it.

use serde::{Deserialize, Serialize};

use dh_core::error::{Number, Time};
use dh_core::{DhError, Result};

use super::config::{ModifiedPid, RobustConfig, SeriesSelection, StepConfig};
use super::criteria::{BoundCheck, CriterionResult, RobustProblem, VelocityBound};
use super::response::PlantParams;
use super::step::{simulate_step_with, LoopKind, LoopSpec, StepMetrics, StepResponse};

/// The six headline numbers of one loop (the keys of `robust.json`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct LoopSummary {
    /// Whether the loop's robust criterion holds (velocity: eq 19 against Delta_M;
    /// position: eq 17 against the grid's envelope of |Delta_pos|).
    pub criterion_holds: bool,
    /// min over w of |(1 + G C)/(G C)| / bound (dimensionless), > 1 passes.
    pub criterion_margin: f64,
    /// Frequency of that minimum (rad/s).
    pub margin_omega_rad_per_s: f64,
    /// Largest passing gain: K_Pvel (N s/m) for the velocity loop, Kp (1/s, with KI and KD
    /// scaled by the same factor) for the position loop. `None`: see
    /// [`CriterionResult::max_gain_passing`].
    pub max_gain_passing: Option<f64>,
    /// Largest overshoot of the unit steps over the grid (%).
    pub max_overshoot_percent: f64,
    /// Largest 2 % settling time over the grid (s); `None` if some plant did not settle.
    pub worst_settling_time_s: Option<f64>,
}

impl LoopSummary {
    fn new(c: &CriterionResult, s: &StepAnalysis) -> Self {
        Self {
            criterion_holds: c.criterion_holds,
            criterion_margin: c.criterion_margin,
            margin_omega_rad_per_s: c.margin_omega_rad_per_s,
            max_gain_passing: c.max_gain_passing,
            max_overshoot_percent: s.max_overshoot_percent,
            worst_settling_time_s: s.worst_settling_time_2pct_s,
        }
    }
}

/// One kept time series of a step response.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StepSeries {
    /// The plant.
    pub plant: PlantParams,
    /// The output (m/s or m) at t = 0, output_step_s, ...
    pub output: Vec<f64>,
}

/// The unit step responses of one loop over the whole grid.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StepAnalysis {
    /// The loop.
    pub kind: LoopKind,
    /// The simulation settings.
    pub config: StepConfig,
    /// Largest overshoot over the grid (%).
    pub max_overshoot_percent: f64,
    /// The plant giving it.
    pub max_overshoot_plant: PlantParams,
    /// Largest 2 % settling time (s), `None` if some plant did not settle.
    pub worst_settling_time_2pct_s: Option<f64>,
    /// The plant giving it (the first unsettled one, if any).
    pub worst_settling_2pct_plant: PlantParams,
    /// Largest 5 % settling time (s), `None` if some plant did not settle.
    pub worst_settling_time_5pct_s: Option<f64>,
    /// The plant giving it.
    pub worst_settling_5pct_plant: PlantParams,
    /// Whether every plant settled within both bands.
    pub all_settled: bool,
    /// Spacing of the kept series (s).
    pub output_step_s: f64,
    /// The metrics of every plant, in grid order.
    pub metrics: Vec<StepMetrics>,
    /// The kept time series (see [`SeriesSelection`]).
    pub series: Vec<StepSeries>,
}

/// The velocity loop: both criteria and the steps.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct VelocityAnalysis {
    /// Eq 19: |(1 + G_N K)/(G_N K)| against Delta_M.
    pub eq19: CriterionResult,
    /// Eq 17: |(1 + G_N K)/(G_N K)| against the grid's envelope of |Delta|.
    pub eq17: CriterionResult,
    /// Unit velocity steps over the grid (Fig. 5).
    pub steps: StepAnalysis,
}

/// The position loop: its criterion and the steps.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PositionAnalysis {
    /// The PID analysed.
    pub pid: ModifiedPid,
    /// Eq 17 for the position loop: |(1 + G_N,pos G_p)/(G_N,pos G_p)| against the grid's
    /// envelope of |Delta_pos| (Fig. 7).
    pub criterion: CriterionResult,
    /// The largest factor on (Kp, KI, KD) that still passes.
    pub max_scale_passing: Option<f64>,
    /// Unit position steps over the grid (Fig. 8).
    pub steps: StepAnalysis,
}

/// |Delta| and |Delta_pos| of one plant over the frequency grid.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PlantCurves {
    /// The plant.
    pub plant: PlantParams,
    /// |Delta(j w)| (eq 16).
    pub delta_abs: Vec<f64>,
    /// |Delta_pos(j w)| (eq 23).
    pub delta_pos_abs: Vec<f64>,
}

/// The curves of Fig. 3, 4 and 7 over the frequency grid.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FrequencyCurves {
    /// The frequencies (rad/s).
    pub omega_rad_per_s: Vec<f64>,
    /// Envelope (max over the grid) of |Delta| (Fig. 3, 4).
    pub delta_envelope: Vec<f64>,
    /// Delta_M = K |tau j w + 1| (eq 18).
    pub delta_bound: Vec<f64>,
    /// |(1 + G_N K_Pvel)/(G_N K_Pvel)| (Fig. 4).
    pub velocity_inverse_complementary: Vec<f64>,
    /// Envelope of |Delta_pos| (Fig. 7).
    pub delta_pos_envelope: Vec<f64>,
    /// |(1 + G_N,pos G_p)/(G_N,pos G_p)| (Fig. 7).
    pub position_inverse_complementary: Vec<f64>,
    /// Per-plant curves of the plants selected by [`SeriesSelection`].
    pub plants: Vec<PlantCurves>,
}

/// Everything the analysis computes.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RobustReport {
    /// Velocity loop headline: eq 19 and the velocity steps.
    pub velocity_loop: LoopSummary,
    /// Position loop headline: eq 17 with Delta_pos and the position steps.
    pub position_loop: LoopSummary,
    /// max over w of envelope(|Delta|) / Delta_M (< 1: Delta_M bounds the grid).
    pub delta_envelope_over_bound_max: f64,
    /// The full bound check (with the frequency of the maximum).
    pub delta_bound_check: BoundCheck,
    /// Number of plants of the grid.
    pub plant_count: usize,
    /// The velocity loop in detail.
    pub velocity: VelocityAnalysis,
    /// The position loop in detail.
    pub position: PositionAnalysis,
    /// The frequency-domain curves.
    pub curves: FrequencyCurves,
}

/// Runs the whole analysis of the paper's section 2.5-2.6 for `config`: envelopes and the
/// bound check, the criteria of eq 17 and 19 for the velocity loop and eq 17 for the
/// position loop with their largest passing gains, and the step responses of every plant
/// of the grid in both loops.
///
/// ```no_run
/// use dh_controllers::linear::{analyse, RobustConfig};
///
/// let report = analyse(&RobustConfig::paper()).unwrap();
/// assert!(report.velocity_loop.criterion_holds);
/// println!("{}", report.velocity_loop.max_overshoot_percent);
/// ```
pub fn analyse(config: &RobustConfig) -> Result<RobustReport> {
    let problem = RobustProblem::new(config)?;
    let bound = problem.bound_check()?;
    let eq19 = problem.velocity_criterion(VelocityBound::DeltaM)?;
    let eq17 = problem.velocity_criterion(VelocityBound::GridEnvelope)?;
    let pos = problem.position_criterion()?;
    let max_scale = pos.max_gain_passing.map(|g| g / config.position_pid.kp);

    let vel_steps = step_analysis(&problem, LoopKind::Velocity)?;
    let pos_steps = step_analysis(&problem, LoopKind::Position)?;

    let mut selected: Vec<PlantParams> = Vec::new();
    for s in vel_steps.series.iter().chain(&pos_steps.series) {
        if !selected.contains(&s.plant) {
            selected.push(s.plant);
        }
    }
    let omega = problem.omega();
    let c = config;
    let plants = selected
        .iter()
        .map(|p| PlantCurves {
            plant: *p,
            delta_abs: omega
                .iter()
                .map(|&w| super::response::delta(w, p, &c.nominal, c.area_a, c.area_b).norm())
                .collect(),
            delta_pos_abs: omega
                .iter()
                .map(|&w| {
                    super::response::delta_pos(
                        w,
                        p,
                        &c.nominal,
                        c.velocity_gain,
                        c.area_a,
                        c.area_b,
                    )
                    .norm()
                })
                .collect(),
        })
        .collect();
    let curves = FrequencyCurves {
        omega_rad_per_s: omega.to_vec(),
        delta_envelope: problem.delta_envelope().to_vec(),
        delta_bound: problem.delta_bound_curve(),
        velocity_inverse_complementary: omega
            .iter()
            .map(|&w| problem.velocity_inverse_complementary(c.velocity_gain, w))
            .collect(),
        delta_pos_envelope: problem.delta_pos_envelope().to_vec(),
        position_inverse_complementary: omega
            .iter()
            .map(|&w| problem.position_inverse_complementary(1.0, w))
            .collect(),
        plants,
    };

    Ok(RobustReport {
        velocity_loop: LoopSummary::new(&eq19, &vel_steps),
        position_loop: LoopSummary::new(&pos, &pos_steps),
        delta_envelope_over_bound_max: bound.max_ratio,
        delta_bound_check: bound,
        plant_count: problem.plants().len(),
        velocity: VelocityAnalysis {
            eq19,
            eq17,
            steps: vel_steps,
        },
        position: PositionAnalysis {
            pid: config.position_pid,
            criterion: pos,
            max_scale_passing: max_scale,
            steps: pos_steps,
        },
        curves,
    })
}

/// What one simulation worker returns: each plant's metrics and, if kept, its series.
type WorkerOutput = Result<Vec<(StepMetrics, Option<Vec<f64>>)>>;

/// Simulates the unit steps of the `kind` loop for every plant of `problem`'s grid (in
/// parallel over `config.threads` workers; the result does not depend on the number) and
/// collects the worst cases.
pub fn step_analysis(problem: &RobustProblem, kind: LoopKind) -> Result<StepAnalysis> {
    let c = problem.config();
    let step = match kind {
        LoopKind::Velocity => c.velocity_step,
        LoopKind::Position => c.position_step,
    };
    let plants = problem.plants();
    let threads = if c.threads == 0 {
        std::thread::available_parallelism().map_or(1, |n| n.get())
    } else {
        c.threads
    }
    .clamp(1, plants.len().max(1));
    // The loop of `kind` around one plant of the grid.
    let spec = |plant: PlantParams| LoopSpec {
        kind,
        plant,
        area_a: c.area_a,
        area_b: c.area_b,
        velocity_gain: c.velocity_gain,
        pid: c.position_pid,
    };
    // A loop whose step response overflows (a violently unstable one): refused naming
    // the gain of that loop (the velocity loop's alone, or the PID around it).
    let simulate = |plant: PlantParams, history: &mut Vec<f64>| {
        simulate_step_with(&spec(plant), &step, history).map_err(|e| match e {
            DhError::NonFiniteState { time, state } => {
                let field = match kind {
                    LoopKind::Velocity => "velocity_gain",
                    LoopKind::Position => "position_pid",
                };
                let p = &c.position_pid;
                DhError::InvalidConfig {
                    field: field.to_owned(),
                    reason: format!(
                        "the {state} of the step response grows beyond a 64-bit float at \
                         t = {} s (plant mass {} kg, delay {} s): the loop is violently \
                         unstable, so the analysis can give no verdict; check velocity_gain \
                         ({} N s/m) and position_pid (kp {}, tau_p {}, ki {}, kd {}, tau_d {})",
                        Time(time),
                        Number(plant.mass),
                        Number(plant.delay),
                        Number(c.velocity_gain),
                        Number(p.kp),
                        Number(p.tau_p),
                        Number(p.ki),
                        Number(p.kd),
                        Number(p.tau_d)
                    ),
                }
            }
            other => other,
        })
    };
    let keep_all = c.series == SeriesSelection::All;
    let keep_corners = c.series == SeriesSelection::CornersAndWorst;

    // Each worker keeps the series it may need (all, or the corners) and the running
    // worst-case series, so memory stays small unless every series is requested.
    let chunk = plants.len().div_ceil(threads);
    let results: Vec<WorkerOutput> = std::thread::scope(|scope| {
        let handles: Vec<_> = plants
            .chunks(chunk)
            .map(|part| {
                scope.spawn(move || -> WorkerOutput {
                    let mut history = Vec::new();
                    let mut out = Vec::with_capacity(part.len());
                    for p in part {
                        let r: StepResponse = simulate(*p, &mut history)?;
                        let keep = keep_all || (keep_corners && c.uncertainty.is_corner(p));
                        out.push((r.metrics, keep.then_some(r.output)));
                    }
                    Ok(out)
                })
            })
            .collect();
        handles
            .into_iter()
            .map(|h| h.join().unwrap_or_else(|e| std::panic::resume_unwind(e)))
            .collect()
    });
    let mut metrics = Vec::with_capacity(plants.len());
    let mut series = Vec::new();
    for part in results {
        for (m, s) in part? {
            if let Some(output) = s {
                series.push(StepSeries {
                    plant: m.plant,
                    output,
                });
            }
            metrics.push(m);
        }
    }

    let settle_key = |t: Option<f64>| t.unwrap_or(f64::INFINITY);
    let first = metrics[0];
    let (mut os, mut ts2, mut ts5) = (first, first, first);
    for m in &metrics[1..] {
        if m.overshoot_percent > os.overshoot_percent {
            os = *m;
        }
        if settle_key(m.settling_time_2pct_s) > settle_key(ts2.settling_time_2pct_s) {
            ts2 = *m;
        }
        if settle_key(m.settling_time_5pct_s) > settle_key(ts5.settling_time_5pct_s) {
            ts5 = *m;
        }
    }
    let all_settled = metrics
        .iter()
        .all(|m| m.settling_time_2pct_s.is_some() && m.settling_time_5pct_s.is_some());

    // The worst plants' series: simulate again if not kept (cheap: at most three runs).
    if c.series != SeriesSelection::None {
        let mut history = Vec::new();
        for w in [os.plant, ts2.plant, ts5.plant] {
            if !series.iter().any(|s| s.plant == w) {
                let r = simulate(w, &mut history)?;
                series.push(StepSeries {
                    plant: w,
                    output: r.output,
                });
            }
        }
    }

    Ok(StepAnalysis {
        kind,
        config: step,
        max_overshoot_percent: os.overshoot_percent,
        max_overshoot_plant: os.plant,
        worst_settling_time_2pct_s: ts2.settling_time_2pct_s,
        worst_settling_2pct_plant: ts2.plant,
        worst_settling_time_5pct_s: ts5.settling_time_5pct_s,
        worst_settling_5pct_plant: ts5.plant,
        all_settled,
        output_step_s: step.output_stride() as f64 * step.step_s,
        metrics,
        series,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tiny() -> RobustConfig {
        let mut c = RobustConfig::paper();
        c.uncertainty = c.uncertainty.corners_of();
        c.frequency.points = 120;
        c.velocity_step.duration_s = 0.3;
        c.velocity_step.step_s = 50e-6;
        c.position_step.duration_s = 1.0;
        c.position_step.step_s = 50e-6;
        c
    }

    /// Issue 13: at `frequency.min_rad_per_s = 1e-300` the integrators' responses overflow
    /// and the margins are NaN; the analysis used to report `criterion_holds = false` and
    /// null margins with exit 0.
    #[test]
    fn a_nan_margin_is_an_error_naming_the_frequency_grid() {
        for (min, max) in [(1e-300, 1e4), (0.1, 1e300)] {
            let mut c = tiny();
            c.frequency.min_rad_per_s = min;
            c.frequency.max_rad_per_s = max;
            let e = analyse(&c).unwrap_err();
            assert_eq!(e.field(), Some("frequency"), "{e}");
            assert!(e.to_string().contains("NaN at omega"), "{e}");
        }
    }

    #[test]
    fn results_do_not_depend_on_the_number_of_threads() {
        let mut c = tiny();
        c.threads = 1;
        let a = analyse(&c).unwrap();
        c.threads = 3;
        let b = analyse(&c).unwrap();
        assert_eq!(a, b);
    }

    #[test]
    fn series_selection() {
        let mut c = tiny();
        c.uncertainty.delay.points = 3;
        c.series = SeriesSelection::None;
        let p = RobustProblem::new(&c).unwrap();
        let s = step_analysis(&p, LoopKind::Velocity).unwrap();
        assert!(s.series.is_empty());
        assert_eq!(s.metrics.len(), 24);
        c.series = SeriesSelection::All;
        let p = RobustProblem::new(&c).unwrap();
        let s = step_analysis(&p, LoopKind::Velocity).unwrap();
        assert_eq!(s.series.len(), 24);
        c.series = SeriesSelection::CornersAndWorst;
        let p = RobustProblem::new(&c).unwrap();
        let s = step_analysis(&p, LoopKind::Velocity).unwrap();
        assert!(s.series.len() >= 16 && s.series.len() <= 19);
        assert!(s.series.iter().any(|x| x.plant == s.max_overshoot_plant));
        c.series = SeriesSelection::Worst;
        let p = RobustProblem::new(&c).unwrap();
        let s = step_analysis(&p, LoopKind::Velocity).unwrap();
        assert!(!s.series.is_empty() && s.series.len() <= 3);
    }

    #[test]
    fn summary_matches_details() {
        let r = analyse(&tiny()).unwrap();
        assert_eq!(
            r.velocity_loop.criterion_margin,
            r.velocity.eq19.criterion_margin
        );
        assert_eq!(
            r.position_loop.criterion_margin,
            r.position.criterion.criterion_margin
        );
        assert_eq!(
            r.velocity_loop.worst_settling_time_s,
            r.velocity.steps.worst_settling_time_2pct_s
        );
        assert_eq!(
            r.delta_envelope_over_bound_max,
            r.delta_bound_check.max_ratio
        );
        let json = serde_json::to_string(&r).unwrap();
        let back: RobustReport = serde_json::from_str(&json).unwrap();
        assert_eq!(back.velocity_loop, r.velocity_loop);
    }
}
