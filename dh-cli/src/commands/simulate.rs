//! `dh simulate`: one closed-loop simulation, its metrics, trace and plots.

use std::time::Instant;

use serde::Serialize;

use dh_core::experiments::TrackingResult;
use dh_core::{
    FaultReport, Metrics, Path, RunDiagnostics, RunObserver, Simulation, Trace, TraceRow,
    TraceSink, ValveCommand,
};
use indicatif::ProgressBar;

use crate::cli::SimulateArgs;
use crate::diagnostics::Report;
use crate::error::dh_error;
use crate::output::{trace_csv, Outputs, TraceFile};
use crate::output_dir::OutputDir;
use crate::plot::{decimate, Figure, Panel, Series};
use crate::scenario::{Format, Resolved};
use crate::ui::{sig, table, Ui};

/// How long a run took.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct RunInfo {
    /// Simulated time (s).
    pub simulated_s: f64,
    /// Wall-clock time of the simulation (s).
    pub wall_s: f64,
}

/// The content of `summary.json`.
#[derive(Debug, Clone, Serialize)]
pub struct Summary {
    /// The scenario's name.
    pub scenario: String,
    /// The metrics (SI units; the field names carry them).
    pub metrics: Metrics,
    /// Simulated and wall-clock time.
    pub run: RunInfo,
    /// The force controller's step times on this machine (us; as `compare.json`); left out
    /// of the tracking summaries of `results.json`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub step_time_us: Option<StepTimes>,
    /// The `--set` overrides applied, as `KEY=VALUE`.
    pub overrides: Vec<String>,
    /// What each plug-in reported, by slot, with its `type` (see [`crate::diagnostics`]);
    /// left out when `None` (the tracking summaries of `results.json`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub diagnostics: Option<Report>,
    /// The scenario's valve faults and their handling: when each fault first changed the
    /// flow, what the identifier found and when (see `docs/faults.md`); left out when the
    /// scenario has no faults, `fault_handling.mode` is `none` and wear levelling is off.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub faults: Option<FaultReport>,
}

/// A finished simulation.
#[derive(Debug, Clone)]
pub struct Simulated {
    /// The scenario as run.
    pub resolved: Resolved,
    /// The trace and metrics. The trace is the run's whole trace from [`simulate`] and
    /// [`simulate_observed`]; from [`simulate_into`] it is empty (the rows went to the sink)
    /// and `dh simulate` puts the rows it keeps for the plots there.
    pub result: TrackingResult,
    /// Timing.
    pub run: RunInfo,
    /// The force controller's step times (every run is timed, see [`crate::timing`]).
    pub step_times: StepTimes,
    /// What the plug-ins reported at the end of the run.
    pub diagnostics: RunDiagnostics,
    /// The chamber pressures' ranges over the recorded rows.
    pub pressures: PressureRanges,
    /// The faults of the run and what became of them.
    pub faults: FaultReport,
}

/// The smallest and largest chamber pressures (Pa) over the rows of a trace.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PressureRanges {
    /// Chamber A: (min, max).
    pub a: (f64, f64),
    /// Chamber B: (min, max).
    pub b: (f64, f64),
}

impl Default for PressureRanges {
    fn default() -> Self {
        let none = (f64::INFINITY, f64::NEG_INFINITY);
        Self { a: none, b: none }
    }
}

impl PressureRanges {
    /// Widens the ranges by `row`.
    pub fn push(&mut self, r: &TraceRow) {
        let (a, b) = (&mut self.a, &mut self.b);
        *a = (a.0.min(r.state.pressure_a), a.1.max(r.state.pressure_a));
        *b = (b.0.min(r.state.pressure_b), b.1.max(r.state.pressure_b));
    }
}

/// Passes the rows on to `inner`, taking the pressure ranges on the way.
struct Ranging<'a> {
    inner: &'a mut dyn TraceSink,
    ranges: PressureRanges,
}

impl TraceSink for Ranging<'_> {
    fn begin(&mut self, motion_reference: bool, rows: usize) -> dh_core::Result<()> {
        self.inner.begin(motion_reference, rows)
    }

    fn record(&mut self, row: &TraceRow) -> dh_core::Result<()> {
        self.ranges.push(row);
        self.inner.record(row)
    }
}

use crate::timing::{StepTimer, StepTimes, Timed, Unobserved};

/// Builds and runs `resolved` (validated, e.g. by [`crate::scenario::load`]): what
/// `dh simulate` computes before it writes its files ([`Simulated::outputs`]).
pub fn simulate(resolved: Resolved) -> anyhow::Result<Simulated> {
    simulate_observed(resolved, &mut Unobserved)
}

/// [`simulate`], calling `observer` around every force-controller step
/// ([`dh_core::Simulation::run_observed`]); `dh compare` times the steps this way.
pub fn simulate_observed(
    resolved: Resolved,
    observer: &mut dyn RunObserver,
) -> anyhow::Result<Simulated> {
    let mut trace = Trace::default();
    let mut done = simulate_into(resolved, observer, &mut trace)?;
    done.result.trace = trace;
    Ok(done)
}

/// [`simulate`] without keeping the trace ([`dh_core::trace::Discard`]): the metrics,
/// diagnostics and timing of a run whose rows are not wanted (each run of a sweep).
pub fn simulate_untraced(resolved: Resolved) -> anyhow::Result<Simulated> {
    simulate_into(resolved, &mut Unobserved, &mut dh_core::trace::Discard)
}

/// [`simulate_observed`], handing every recorded row to `sink` as the run makes it
/// ([`dh_core::Simulation::run_into`]) instead of keeping the trace: the result's trace is
/// empty, its metrics, diagnostics and pressure ranges are those of the whole run. For a
/// run whose trace is streamed to a file, or not wanted ([`dh_core::trace::Discard`]).
pub fn simulate_into(
    resolved: Resolved,
    observer: &mut dyn RunObserver,
    sink: &mut dyn TraceSink,
) -> anyhow::Result<Simulated> {
    let sim = resolved.build()?;
    simulate_built(resolved, sim, observer, sink)
}

/// [`simulate_into`] with the simulation `sim` already built from `resolved` (and not run),
/// for a caller that built it to look at it first: a large valve's tables are built once.
pub fn simulate_built(
    resolved: Resolved,
    mut sim: Simulation,
    observer: &mut dyn RunObserver,
    sink: &mut dyn TraceSink,
) -> anyhow::Result<Simulated> {
    let simulated_s = sim.duration();
    let mut ranging = Ranging {
        inner: sink,
        ranges: PressureRanges::default(),
    };
    let mut timer = StepTimer::for_scenario(&resolved.scenario);
    let mut timed = Timed {
        inner: observer,
        timer: &mut timer,
    };
    let t0 = Instant::now();
    sim.run_into(&mut timed, &mut ranging)
        .map_err(|e| dh_error(&resolved.what(), e))?;
    let wall_s = t0.elapsed().as_secs_f64();
    Ok(Simulated {
        result: TrackingResult {
            trace: Trace {
                motion_reference: sim.outer_loop().is_some(),
                rows: Vec::new(),
            },
            metrics: sim.metrics(),
        },
        run: RunInfo {
            simulated_s,
            wall_s,
        },
        step_times: timer.times(),
        diagnostics: sim.diagnostics(),
        pressures: ranging.ranges,
        resolved,
        faults: sim.fault_report(),
    })
}

impl Simulated {
    /// The content of `summary.json`.
    pub fn summary(&self) -> Summary {
        Summary {
            scenario: self.resolved.name.clone(),
            metrics: self.result.metrics.clone(),
            run: self.run,
            step_time_us: Some(self.step_times),
            overrides: self.resolved.sets.iter().map(|s| s.display()).collect(),
            diagnostics: Some(self.diagnostics_report()),
            faults: (!self.faults.is_empty()).then(|| self.faults.clone()),
        }
    }

    /// The `diagnostics` of `summary.json`: each slot's `type` and named numbers.
    pub fn diagnostics_report(&self) -> Report {
        Report::of(&self.resolved.scenario, &self.diagnostics)
    }

    /// Every output file: summary.json, trace.csv, scenario.toml (scenario.json for a
    /// scenario TOML cannot write, [`Resolved::format`]) and (with `plots`) the SVG plots.
    pub fn outputs(&self, plots: bool) -> anyhow::Result<Outputs> {
        let mut o = self.outputs_but_trace(plots)?;
        o.add("trace.csv", trace_csv(&self.result.trace)?);
        Ok(o)
    }

    /// [`outputs`](Self::outputs) without `trace.csv` (for a run that streamed it), the
    /// plots drawn from the rows of the result's trace.
    pub fn outputs_but_trace(&self, plots: bool) -> anyhow::Result<Outputs> {
        let mut o = Outputs::new();
        o.add_json("summary.json", &self.summary())?;
        match self.resolved.format() {
            Format::Toml => o.add(
                "scenario.toml",
                format!(
                    "# The scenario as run: every default filled in, overrides applied.\n{}",
                    self.resolved.to_toml()?
                ),
            ),
            // JSON has no comments; it holds a number TOML cannot.
            Format::Json => o.add("scenario.json", self.resolved.to_json()?),
        }
        if plots {
            for (name, fig) in trace_figures(&self.result.trace, &self.resolved.name) {
                o.add(name, fig.to_svg()?);
            }
        }
        Ok(o)
    }

    /// The human summary: metrics in mm, mm/s, kN and MPa.
    pub fn table(&self) -> String {
        let m = &self.result.metrics;
        let mut rows = Vec::new();
        let mm = |x: f64| format!("{} mm", sig(x * 1e3, 3));
        if let Some(e) = m.max_position_error_m {
            rows.push(("max position error".to_owned(), mm(e)));
        }
        if let Some(e) = m.rms_position_error_m {
            rows.push(("rms position error".to_owned(), mm(e)));
        }
        rows.push((
            "peak velocity".to_owned(),
            format!("{} mm/s", sig(m.peak_velocity_m_per_s * 1e3, 4)),
        ));
        if let Some(v) = m.reference_peak_velocity_m_per_s {
            rows.push((
                "trajectory peak velocity".to_owned(),
                format!("{} mm/s", sig(v * 1e3, 4)),
            ));
        }
        if let Some(p) = m.performance_index_s {
            rows.push(("performance index".to_owned(), format!("{} s", sig(p, 3))));
        }
        rows.push((
            "max force error".to_owned(),
            format!("{} kN", sig(m.max_force_error_n * 1e-3, 3)),
        ));
        let PressureRanges { a, b } = self.pressures;
        rows.push((
            "pressure A".to_owned(),
            format!("{} ... {} MPa", sig(a.0 * 1e-6, 3), sig(a.1 * 1e-6, 3)),
        ));
        rows.push((
            "pressure B".to_owned(),
            format!("{} ... {} MPa", sig(b.0 * 1e-6, 3), sig(b.1 * 1e-6, 3)),
        ));
        rows.push(("valve switches".to_owned(), crate::energy::switches(m)));
        rows.extend(crate::energy::rows(m));
        rows.push(("controller step".to_owned(), self.step_time_text()));
        if !self.faults.is_empty() {
            rows.extend(fault_rows(&self.faults));
        }
        format!(
            "scenario {}: {} s simulated in {} s\n{}",
            self.resolved.name,
            sig(self.run.simulated_s, 4),
            sig(self.run.wall_s, 3),
            table(&rows)
        )
    }
}

impl Simulated {
    /// The force controller's step times against the sample time, e.g. `median 3.31 us, p99
    /// 9.80 us, max 21.4 us (sample time 4.00 ms)`.
    fn step_time_text(&self) -> String {
        let t = &self.step_times;
        let debug = if cfg!(debug_assertions) {
            ", a debug build"
        } else {
            ""
        };
        format!(
            "median {}, p99 {}, max {} (sample time {}{debug})",
            duration_text(t.median_us * 1e-6),
            duration_text(t.p99_us * 1e-6),
            duration_text(t.max_us * 1e-6),
            duration_text(self.resolved.scenario.run.sample_time)
        )
    }

    /// A warning when the force controller's median step is longer than the sample time
    /// (the layout and search do not run in real time on this machine), or else when its
    /// p99 is (at least 1 % of the steps miss the sample time, as an exhaustive search
    /// whose bounds prune little on some samples does). A lone long step is the
    /// [`Simulated::preempted_note`]'s, not a warning: it leaves the p99 alone.
    pub fn real_time_warning(&self) -> Option<String> {
        let ts = self.resolved.scenario.run.sample_time;
        let median_s = self.step_times.median_us * 1e-6;
        let p99_s = self.step_times.p99_us * 1e-6;
        if median_s > ts {
            Some(format!(
                "warning: {}: the force controller's median step ({}) is longer than \
                 run.sample_time ({}): it does not run in real time on this machine \
                 (docs/controllers.md, \"Cost per step\")",
                self.resolved.what(),
                duration_text(median_s),
                duration_text(ts)
            ))
        } else if p99_s > ts {
            Some(format!(
                "warning: {}: the force controller's p99 step ({}) is longer than \
                 run.sample_time ({}), though its median ({}) is not: at least 1 % of the \
                 steps miss the sample time on this machine (docs/controllers.md, \"Cost \
                 per step\")",
                self.resolved.what(),
                duration_text(p99_s),
                duration_text(ts),
                duration_text(median_s)
            ))
        } else {
            None
        }
    }

    /// A note when the longest step is one outlier far above the others
    /// ([`StepTimes::preempted`]), as `dh compare` prints under its table.
    pub fn preempted_note(&self) -> Option<String> {
        let t = &self.step_times;
        t.preempted().then(|| {
            format!(
                "note: {}: the longest controller step ({}) is over 10 x its p99 ({}) and over \
                 1 ms: {}",
                self.resolved.what(),
                duration_text(t.max_us * 1e-6),
                duration_text(t.p99_us * 1e-6),
                crate::timing::PREEMPTED_NOTE
            )
        })
    }

    /// A warning naming the metrics that are not finite (written as `null`), see
    /// [`crate::energy::non_finite_metrics`].
    pub fn non_finite_warning(&self) -> Option<String> {
        let names = crate::energy::non_finite_metrics(&self.result.metrics);
        (!names.is_empty()).then(|| {
            format!(
                "warning: {}: {} not finite (an overflow: inputs at the edge of the floating-point \
                 range?) and written as null",
                self.resolved.what(),
                if names.len() == 1 {
                    format!("metric {} is", names[0])
                } else {
                    format!("metrics {} are", names.join(", "))
                }
            )
        })
    }

    /// A warning when the force controller never opened a valve in the whole run although
    /// the reference asks for motion or force (a reference rate or a force reference other
    /// than 0): no valve switched at any sample and the command kept is all closed. Its
    /// costs then outweigh the force error everywhere (e.g. `controller.switch_weight` or
    /// `force_weight` of 1e308, or `bulk_modulus_estimate` of 1 Pa); the results are those
    /// of the run, the warning only says so.
    pub fn idle_valves_warning(&self) -> Option<String> {
        let rows = &self.result.trace.rows;
        let closed = rows.first()?.command == ValveCommand::default();
        let asks = rows
            .iter()
            .any(|r| r.reference_rate != 0.0 || r.force_reference != 0.0);
        (self.result.metrics.total_switches() == 0 && closed && asks).then(|| {
            format!(
                "warning: {}: the force controller never opened a valve in the whole run, \
                 though the reference asks for motion or force: its costs outweigh the force \
                 error (check controller.force_weight, switch_weight, pressure_weight and \
                 bulk_modulus_estimate, and run.sample_time: over a very short sample a \
                 valve moves the force little; docs/controllers.md)",
                self.resolved.what()
            )
        })
    }
}

/// `seconds` to 3 digits in us below 1 ms, else in ms below 1 s, else in s.
fn duration_text(seconds: f64) -> String {
    if seconds < 1e-3 {
        format!("{} us", sig(seconds * 1e6, 3))
    } else if seconds < 1.0 {
        format!("{} ms", sig(seconds * 1e3, 3))
    } else {
        format!("{} s", sig(seconds, 3))
    }
}

/// A row for each path none of whose valves can be switched any more (every one stuck
/// closed or stuck open from some time on, or, under `known`, slow and so never commanded):
/// no handling can work around that, so the tracking error it causes is not the
/// controller's.
fn stuck_paths(r: &FaultReport) -> Vec<(String, String)> {
    use dh_core::{FaultKind, FaultMode};
    Path::ALL
        .iter()
        .filter_map(|&p| {
            let valves = r.wear.valve_switches.get(p).len();
            let count = |kind: FaultKind| {
                r.faults
                    .iter()
                    .filter(|o| o.fault.path == p && o.fault.kind == kind)
                    .count()
            };
            let (closed, open) = (count(FaultKind::StuckClosed), count(FaultKind::StuckOpen));
            let slow = if r.mode == FaultMode::Known {
                count(FaultKind::Slow)
            } else {
                0
            };
            (valves > 0 && closed + open + slow == valves).then(|| {
                let what = match (closed, open, slow) {
                    (_, 0, 0) => "every valve stuck closed: it cannot flow".to_owned(),
                    (0, _, 0) => "every valve stuck open: it cannot close".to_owned(),
                    (_, _, 0) => format!("every valve stuck ({closed} closed, {open} open): fixed"),
                    _ => format!(
                        "no valve left to command ({closed} stuck closed, {open} stuck open, \
                         {slow} slow, which `known` never commands)"
                    ),
                };
                (
                    format!("path {}", p.name().to_uppercase()),
                    format!("{what}, whatever the handling"),
                )
            })
        })
        .collect()
}

/// The table rows of a run's faults: the handling, each fault with when it changed the
/// flow and was identified, and any valve identified that the scenario does not list.
fn fault_rows(r: &FaultReport) -> Vec<(String, String)> {
    let ms = |t: Option<f64>| t.map_or("never".to_owned(), |t| format!("{} s", sig(t, 4)));
    let mut rows = vec![(
        "fault handling".to_owned(),
        format!(
            "{}{}",
            r.mode.name(),
            if r.wear_levelling {
                ", wear levelling"
            } else {
                ""
            }
        ),
    )];
    let w = &r.wear;
    rows.push((
        "valve switches, most / mean".to_owned(),
        Path::ALL
            .iter()
            .map(|&p| {
                format!(
                    "{} {}/{}",
                    p.name().to_uppercase(),
                    w.max_valve_switches.get(p),
                    sig(*w.mean_valve_switches.get(p), 3)
                )
            })
            .collect::<Vec<_>>()
            .join(", "),
    ));
    for o in &r.faults {
        let mut text = format!("effective {}", ms(o.fault_effective_at_s));
        if r.mode == dh_core::FaultMode::Identify {
            text.push_str(&format!(", identified {}", ms(o.identified_at_s)));
            if o.identified_at_s.is_none() && o.suspected_at_s.is_some() {
                text.push_str(&format!(", in a consistent set {}", ms(o.suspected_at_s)));
            }
        }
        rows.push((format!("fault {}", o.fault.display()), text));
    }
    rows.extend(stuck_paths(r));
    for i in &r.identified {
        let listed = r
            .faults
            .iter()
            .any(|o| o.fault.path == i.path && o.fault.valve == i.valve && o.fault.kind == i.kind);
        if !listed {
            let members = i.consistent_with.as_slice();
            let note = if members.is_empty() {
                "not a fault of the scenario".to_owned()
            } else {
                // An unresolved detection: the data cannot tell these valves apart.
                let list: Vec<String> = members
                    .iter()
                    .map(|m| format!("{}:{}", m.path.name(), m.valve))
                    .collect();
                format!("consistent with {}", list.join(", "))
            };
            rows.push((
                format!("identified {}:{}:{}", i.path.name(), i.valve, i.kind.name()),
                format!("at {} s ({note})", sig(i.time_s, 4)),
            ));
        }
    }
    rows
}

const MAX_POINTS: usize = 2400;

fn series_of(trace: &Trace, f: impl Fn(&dh_core::TraceRow) -> f64) -> Vec<(f64, f64)> {
    let pts: Vec<(f64, f64)> = trace.rows.iter().map(|r| (r.time, f(r))).collect();
    decimate(&pts, MAX_POINTS)
}

/// A panel over the run's time, titled `title` and its `y_label` saying the unit.
fn time_panel(title: String, y_label: &str, series: Vec<Series>) -> Panel {
    Panel {
        title,
        x_label: "time (s)".into(),
        y_label: y_label.into(),
        series,
        ..Panel::default()
    }
}

/// The plots of a trace: position and reference, tracking error (motion references
/// only), pressures with their references, force reference vs force, valve openings.
pub fn trace_figures(trace: &Trace, name: &str) -> Vec<(&'static str, Figure)> {
    let mut figs = Vec::new();
    let mut pos = vec![Series::line(
        "position x",
        series_of(trace, |r| r.state.position * 1e3),
        0,
    )];
    if trace.motion_reference {
        pos.push(
            Series::line(
                "reference x_ref",
                series_of(trace, |r| r.reference * 1e3),
                1,
            )
            .dashed(),
        );
    }
    let title = format!("{name}: piston position");
    figs.push((
        "position.svg",
        Figure::single(time_panel(title, "position (mm)", pos)),
    ));
    if trace.motion_reference {
        let error = series_of(trace, |r| (r.reference - r.state.position) * 1e3);
        let title = format!("{name}: tracking error x_ref - x");
        let series = vec![Series::line("x_ref - x", error, 3)];
        figs.push((
            "error.svg",
            Figure::single(time_panel(title, "error (mm)", series)),
        ));
    }
    type Signal = fn(&dh_core::TraceRow) -> f64;
    // Each chamber's pressure and its reference (Pa).
    let chambers: [(&str, Signal, Signal); 2] = [
        ("A", |r| r.state.pressure_a, |r| r.prediction.pressure_a_ref),
        ("B", |r| r.state.pressure_b, |r| r.prediction.pressure_b_ref),
    ];
    let mut pressures = Vec::new();
    for (i, (c, p, p_ref)) in chambers.into_iter().enumerate() {
        let mpa = |f: Signal| series_of(trace, move |r| f(r) * 1e-6);
        pressures.push(Series::line(format!("p_{c}"), mpa(p), i));
        pressures.push(
            Series::line(format!("p_{c},ref"), mpa(p_ref), i)
                .dashed()
                .width(1),
        );
    }
    let title = format!("{name}: chamber pressures and their references (eq 6)");
    figs.push((
        "pressures.svg",
        Figure::single(time_panel(title, "pressure (MPa)", pressures)),
    ));
    let forces = vec![
        Series::line("F", series_of(trace, |r| r.state.force * 1e-3), 0),
        Series::line("F_ref", series_of(trace, |r| r.force_reference * 1e-3), 1).dashed(),
    ];
    let title = format!("{name}: force reference and hydraulic force");
    figs.push((
        "force.svg",
        Figure::single(time_panel(title, "force (kN)", forces)),
    ));
    let paths: [(&str, Signal); 4] = [
        ("PA", |r| r.state.opening.pa),
        ("AT", |r| r.state.opening.at),
        ("PB", |r| r.state.opening.pb),
        ("BT", |r| r.state.opening.bt),
    ];
    let panels = paths
        .iter()
        .enumerate()
        .map(|(i, (p, f))| Panel {
            y_range: Some((-0.02, 1.02)),
            ..time_panel(
                format!("{name}: DFCU {p} opening"),
                "opening (fraction)",
                vec![Series::line("", series_of(trace, f), i).width(1)],
            )
        })
        .collect();
    figs.push(("valves.svg", Figure::stacked(panels, 210)));
    figs
}

/// Runs longer than this many estimated integration steps (about 2 s) show a progress bar.
const LONG_RUN_STEPS: u64 = 5_000_000;

/// Moves a progress bar along the simulated time, every 64 control samples.
struct Progress<'a> {
    bar: &'a ProgressBar,
    samples: u64,
}

impl RunObserver for Progress<'_> {
    fn before_step(&mut self, measurements: &dh_core::Measurements, _force_reference: f64) {
        self.samples += 1;
        if self.samples % 64 == 0 {
            self.bar.set_position((measurements.time * 1e3) as u64);
        }
    }
}

/// Runs `dh simulate`: validates, begins the output directory, streams `trace.csv` into
/// it as the run goes (keeping at most [`crate::output::PLOT_ROWS`] rows for the plots),
/// then writes the other files and swaps the directory in.
pub fn run(args: SimulateArgs, ui: &Ui) -> anyhow::Result<()> {
    let sets = args.overrides.assignments()?;
    // One build: it validates, sizes the progress bar and runs.
    let (resolved, sim) = Resolved::load_built(&args.scenario, &sets)?;
    let (duration, work) = (sim.duration(), sim.integration_steps());
    let out = OutputDir::begin(&args.out)?;
    let mut trace = TraceFile::create(&out, "trace.csv")?;
    let bar = if work > LONG_RUN_STEPS {
        ui.bar((duration * 1e3) as u64, "ms simulated")
    } else {
        ProgressBar::hidden()
    };
    let mut progress = Progress {
        bar: &bar,
        samples: 0,
    };
    let done = simulate_built(resolved, sim, &mut progress, &mut trace);
    bar.finish_and_clear();
    let mut done = done?;
    // `wall_s` times the simulation, as for a run whose trace is kept in memory.
    done.run.wall_s = (done.run.wall_s - trace.writing_s()).max(0.0);
    done.result.trace = trace.finish()?;
    let outputs = done.outputs_but_trace(!args.no_plots)?;
    out.write(&outputs)?;
    let dir = out.dir().to_path_buf();
    out.commit()?;
    ui.say(done.table());
    for w in [
        done.real_time_warning(),
        done.idle_valves_warning(),
        done.non_finite_warning(),
    ]
    .into_iter()
    .flatten()
    {
        crate::ui::eprint_line(&w);
    }
    // A note, not a warning: quiet mode leaves it out.
    if let Some(n) = done.preempted_note().filter(|_| !ui.quiet) {
        crate::ui::eprint_line(&n);
    }
    // trace.csv is in place already.
    ui.say(format!(
        "wrote {} files to {}",
        outputs.len() + 1,
        dir.display()
    ));
    Ok(())
}
