//! `dh simulate`: one closed-loop simulation, its metrics, trace and plots.

use std::time::Instant;

use serde::Serialize;

use dh_core::experiments::TrackingResult;
use dh_core::{FaultReport, Metrics, Path, RunDiagnostics, RunObserver, Trace};

use crate::cli::SimulateArgs;
use crate::diagnostics::Report;
use crate::error::dh_error;
use crate::output::{trace_csv, Outputs};
use crate::plot::{decimate, Figure, Panel, Series};
use crate::scenario::Resolved;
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
    /// The trace and metrics.
    pub result: TrackingResult,
    /// Timing.
    pub run: RunInfo,
    /// What the plug-ins reported at the end of the run.
    pub diagnostics: RunDiagnostics,
    /// The faults of the run and what became of them.
    pub faults: FaultReport,
}

/// Builds and runs `resolved` (validated, e.g. by [`crate::scenario::load`]): what
/// `dh simulate` computes before it writes its files ([`Simulated::outputs`]).
pub fn simulate(resolved: Resolved) -> anyhow::Result<Simulated> {
    let mut sim = resolved.build()?;
    let simulated_s = sim.duration();
    let t0 = Instant::now();
    let trace = sim
        .run()
        .map_err(|e| dh_error(&format!("scenario `{}`", resolved.name), e))?;
    let wall_s = t0.elapsed().as_secs_f64();
    finish(resolved, &sim, trace, simulated_s, wall_s)
}

/// [`simulate`], calling `observer` around every force-controller step
/// ([`dh_core::Simulation::run_observed`]); `dh compare` times the steps this way.
pub fn simulate_observed(
    resolved: Resolved,
    observer: &mut dyn RunObserver,
) -> anyhow::Result<Simulated> {
    let mut sim = resolved.build()?;
    let simulated_s = sim.duration();
    let t0 = Instant::now();
    let trace = sim
        .run_observed(observer)
        .map_err(|e| dh_error(&format!("scenario `{}`", resolved.name), e))?;
    let wall_s = t0.elapsed().as_secs_f64();
    finish(resolved, &sim, trace, simulated_s, wall_s)
}

fn finish(
    resolved: Resolved,
    sim: &dh_core::Simulation,
    trace: Trace,
    simulated_s: f64,
    wall_s: f64,
) -> anyhow::Result<Simulated> {
    let metrics = sim.metrics();
    Ok(Simulated {
        resolved,
        result: TrackingResult { trace, metrics },
        run: RunInfo {
            simulated_s,
            wall_s,
        },
        diagnostics: sim.diagnostics(),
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
            overrides: self.resolved.sets.iter().map(|s| s.display()).collect(),
            diagnostics: Some(self.diagnostics_report()),
            faults: (!self.faults.is_empty()).then(|| self.faults.clone()),
        }
    }

    /// The `diagnostics` of `summary.json`: each slot's `type` and named numbers.
    pub fn diagnostics_report(&self) -> Report {
        Report::of(&self.resolved.scenario, &self.diagnostics)
    }

    /// Every output file: summary.json, trace.csv, scenario.toml and (with `plots`) the
    /// SVG plots.
    pub fn outputs(&self, plots: bool) -> anyhow::Result<Outputs> {
        let mut o = Outputs::new();
        o.add_json("summary.json", &self.summary())?;
        o.add("trace.csv", trace_csv(&self.result.trace)?);
        o.add(
            "scenario.toml",
            format!(
                "# The scenario as run: every default filled in, overrides applied.\n{}",
                self.resolved.to_toml()?
            ),
        );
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
        let (a, b) = pressure_ranges(&self.result.trace);
        rows.push((
            "pressure A".to_owned(),
            format!("{} ... {} MPa", sig(a.0 * 1e-6, 3), sig(a.1 * 1e-6, 3)),
        ));
        rows.push((
            "pressure B".to_owned(),
            format!("{} ... {} MPa", sig(b.0 * 1e-6, 3), sig(b.1 * 1e-6, 3)),
        ));
        let s = &m.valve_switches;
        rows.push((
            "valve switches".to_owned(),
            format!(
                "{} (PA {}, AT {}, PB {}, BT {})",
                m.total_switches(),
                s.pa,
                s.at,
                s.pb,
                s.bt
            ),
        ));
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
        }
        rows.push((format!("fault {}", o.fault.display()), text));
    }
    for i in &r.identified {
        let listed = r
            .faults
            .iter()
            .any(|o| o.fault.path == i.path && o.fault.valve == i.valve && o.fault.kind == i.kind);
        if !listed {
            rows.push((
                format!("identified {}:{}:{}", i.path.name(), i.valve, i.kind.name()),
                format!("at {} s (not a fault of the scenario)", sig(i.time_s, 4)),
            ));
        }
    }
    rows
}

fn pressure_ranges(trace: &Trace) -> ((f64, f64), (f64, f64)) {
    let mut a = (f64::INFINITY, f64::NEG_INFINITY);
    let mut b = a;
    for r in &trace.rows {
        a = (a.0.min(r.state.pressure_a), a.1.max(r.state.pressure_a));
        b = (b.0.min(r.state.pressure_b), b.1.max(r.state.pressure_b));
    }
    (a, b)
}

const MAX_POINTS: usize = 2400;

fn series_of(trace: &Trace, f: impl Fn(&dh_core::TraceRow) -> f64) -> Vec<(f64, f64)> {
    let pts: Vec<(f64, f64)> = trace.rows.iter().map(|r| (r.time, f(r))).collect();
    decimate(&pts, MAX_POINTS)
}

/// The plots of a trace: position and reference, tracking error (motion references
/// only), pressures with their references, force reference vs force, valve openings.
pub fn trace_figures(trace: &Trace, name: &str) -> Vec<(&'static str, Figure)> {
    let t = "time (s)".to_owned();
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
    figs.push((
        "position.svg",
        Figure::single(Panel {
            title: format!("{name}: piston position"),
            x_label: t.clone(),
            y_label: "position (mm)".into(),
            series: pos,
            ..Panel::default()
        }),
    ));
    if trace.motion_reference {
        figs.push((
            "error.svg",
            Figure::single(Panel {
                title: format!("{name}: tracking error x_ref - x"),
                x_label: t.clone(),
                y_label: "error (mm)".into(),
                series: vec![Series::line(
                    "x_ref - x",
                    series_of(trace, |r| (r.reference - r.state.position) * 1e3),
                    3,
                )],
                ..Panel::default()
            }),
        ));
    }
    let mpa = 1e-6;
    figs.push((
        "pressures.svg",
        Figure::single(Panel {
            title: format!("{name}: chamber pressures and their references (eq 6)"),
            x_label: t.clone(),
            y_label: "pressure (MPa)".into(),
            series: vec![
                Series::line("p_A", series_of(trace, |r| r.state.pressure_a * mpa), 0),
                Series::line(
                    "p_A,ref",
                    series_of(trace, |r| r.prediction.pressure_a_ref * mpa),
                    0,
                )
                .dashed()
                .width(1),
                Series::line("p_B", series_of(trace, |r| r.state.pressure_b * mpa), 1),
                Series::line(
                    "p_B,ref",
                    series_of(trace, |r| r.prediction.pressure_b_ref * mpa),
                    1,
                )
                .dashed()
                .width(1),
            ],
            ..Panel::default()
        }),
    ));
    figs.push((
        "force.svg",
        Figure::single(Panel {
            title: format!("{name}: force reference and hydraulic force"),
            x_label: t.clone(),
            y_label: "force (kN)".into(),
            series: vec![
                Series::line("F", series_of(trace, |r| r.state.force * 1e-3), 0),
                Series::line("F_ref", series_of(trace, |r| r.force_reference * 1e-3), 1).dashed(),
            ],
            ..Panel::default()
        }),
    ));
    type Signal = fn(&dh_core::TraceRow) -> f64;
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
            title: format!("{name}: DFCU {p} opening"),
            x_label: t.clone(),
            y_label: "opening (fraction)".into(),
            series: vec![Series::line("", series_of(trace, f), i).width(1)],
            y_range: Some((-0.02, 1.02)),
            ..Panel::default()
        })
        .collect();
    figs.push(("valves.svg", Figure::stacked(panels, 210)));
    figs
}

/// Runs `dh simulate`.
pub fn run(args: SimulateArgs, ui: &Ui) -> anyhow::Result<()> {
    let sets = args.overrides.assignments()?;
    let resolved = Resolved::load(&args.scenario, &sets)?;
    let done = simulate(resolved)?;
    let outputs = done.outputs(!args.no_plots)?;
    outputs.write_and_report(&args.out, ui, done.table())?;
    Ok(())
}
