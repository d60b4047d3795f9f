//! `dh reproduce`: every experiment of the paper (the robust analysis of its sections
//! 2.5-2.6, the simulations of its section 3), and a report comparing each result with the
//! paper's. The readings behind each experiment are in `docs/model.md`.
//!
//! | experiment | scenario / configuration | paper |
//! |---|---|---|
//! | force bandwidth (Fig. 9) | `paper-force-700mpa`, `paper-force-1200mpa` | 180, 228 rad/s |
//! | multiplicative error (Fig. 3) | `RobustConfig::paper()` | below Delta_M |
//! | velocity loop (Fig. 4, 5) | same | eq 19 holds; 35 % overshoot, 0.13 s settling |
//! | position loop (Fig. 7, 8) | same | criterion holds |
//! | tracking 250 kg (Fig. 10) | `paper-250kg` | 0.52 mm, 0.0023 s |
//! | tracking 500 kg (Fig. 11) | `paper-500kg` | 0.73 mm, 0.0032 s |

use std::time::Instant;

use serde::Serialize;

use dh_controllers::linear::{RobustConfig, StepConfig};
use dh_core::experiments::{log_space, FrequencyResponse, FrequencyResponseConfig};

use crate::cli::ReproduceArgs;
use crate::error::dh_error;
use crate::keys::Assignment;
use crate::output::Outputs;
use crate::report::{Agreement, Report, ReportFigure, Row, Section};
use crate::scenario::Resolved;
use crate::ui::{sig, Ui};

use super::bode::{bode, scenario_amplitude, Bode};
use super::robust::{robust, Robust};
use super::simulate::{simulate, Simulated, Summary};

/// Simulated time of the quick mode's tracking runs (s): the hold and the first move.
pub const QUICK_TRACKING_DURATION: f64 = 1.6;

/// The experiments' settings for the full or the quick mode.
#[derive(Debug, Clone)]
pub struct Plan {
    /// Quick mode.
    pub quick: bool,
    /// Overrides of the tracking scenarios.
    pub tracking_sets: Vec<Assignment>,
    /// Frequency response settings (the amplitude is the scenario's).
    pub bode: FrequencyResponseConfig,
    /// Robust analysis configuration.
    pub robust: RobustConfig,
}

impl Plan {
    /// The paper's settings, or coarse ones for `quick`.
    pub fn new(quick: bool, threads: usize) -> anyhow::Result<Self> {
        let mut robust = RobustConfig::paper();
        robust.threads = threads;
        let mut bode = FrequencyResponseConfig::default();
        let mut tracking_sets = Vec::new();
        if quick {
            tracking_sets.push(Assignment::parse(&format!(
                "run.duration={QUICK_TRACKING_DURATION}"
            ))?);
            bode.omegas = log_space(60.0, 600.0, 5);
            bode.bisection_steps = 3;
            bode.settle_time = 0.05;
            bode.fit_periods = 2;
            bode.fit_time = 0.05;
            robust.uncertainty = robust.uncertainty.corners_of();
            robust.frequency.points = 200;
            robust.velocity_step = StepConfig {
                duration_s: 0.3,
                step_s: 2e-5,
                output_step_s: 2e-3,
            };
            robust.position_step = StepConfig {
                duration_s: 1.5,
                step_s: 2e-5,
                output_step_s: 1e-2,
            };
        }
        robust
            .validate()
            .map_err(|e| dh_error("robust configuration", e))?;
        Ok(Self {
            quick,
            tracking_sets,
            bode,
            robust,
        })
    }
}

/// Everything `dh reproduce` computed.
#[derive(Debug, Clone)]
pub struct Reproduction {
    /// The plan.
    pub plan: Plan,
    /// Tracking at 250 kg.
    pub tracking_250: Simulated,
    /// Tracking at 500 kg.
    pub tracking_500: Simulated,
    /// Force response at B = 700 MPa.
    pub bode_700: Bode,
    /// Force response at B = 1200 MPa.
    pub bode_1200: Bode,
    /// The robust analysis.
    pub robust: Robust,
    /// Wall-clock time of all experiments (s).
    pub wall_s: f64,
    /// Worker threads.
    pub jobs: usize,
}

/// Runs every experiment.
pub fn reproduce(plan: Plan, ui: &Ui) -> anyhow::Result<Reproduction> {
    let t0 = Instant::now();
    // Resolve and validate everything before the first run.
    let t250 = Resolved::load("paper-250kg", &plan.tracking_sets)?;
    let t500 = Resolved::load("paper-500kg", &plan.tracking_sets)?;
    let f700 = Resolved::load("paper-force-700mpa", &[])?;
    let f1200 = Resolved::load("paper-force-1200mpa", &[])?;
    let cfg = |r: &Resolved| -> anyhow::Result<FrequencyResponseConfig> {
        let c = FrequencyResponseConfig {
            amplitude: scenario_amplitude(r).unwrap_or(2000.0),
            ..plan.bode.clone()
        };
        c.validate()
            .map_err(|e| dh_error("frequency response settings", e))?;
        Ok(c)
    };
    let (c700, c1200) = (cfg(&f700)?, cfg(&f1200)?);

    let n = plan.bode.omegas.len() as u64;
    let bar = ui.bar(2 + 2 * n + 1, "tracking 250 and 500 kg");
    let pool = ui.pool()?;
    let (a, b) = pool.install(|| rayon::join(|| simulate(t250), || simulate(t500)));
    let (tracking_250, tracking_500) = (a?, b?);
    bar.inc(2);
    bar.set_message("force response, B = 700 MPa");
    let bode_700 = bode(f700, c700, ui, &bar)?;
    bar.set_message("force response, B = 1200 MPa");
    let bode_1200 = bode(f1200, c1200, ui, &bar)?;
    bar.set_message("robust analysis");
    let robust = robust(plan.robust.clone())?;
    bar.inc(1);
    bar.finish_and_clear();
    Ok(Reproduction {
        plan,
        tracking_250,
        tracking_500,
        bode_700,
        bode_1200,
        robust,
        wall_s: t0.elapsed().as_secs_f64(),
        jobs: ui.jobs,
    })
}

/// A frequency response in `results.json`.
#[derive(Debug, Clone, Serialize)]
pub struct BodeResult<'a> {
    /// The scenario.
    pub scenario: &'a str,
    /// The response.
    #[serde(flatten)]
    pub response: &'a FrequencyResponse,
}

/// The robust analysis in `results.json`.
#[derive(Debug, Clone, Serialize)]
pub struct RobustResult<'a> {
    /// Velocity loop headline.
    pub velocity_loop: &'a dh_controllers::linear::LoopSummary,
    /// Position loop headline.
    pub position_loop: &'a dh_controllers::linear::LoopSummary,
    /// max over w of envelope(|Delta|) / Delta_M.
    pub delta_envelope_over_bound_max: f64,
    /// Plants of the grid.
    pub plant_count: usize,
}

/// The experiments in `results.json`.
#[derive(Debug, Clone, Serialize)]
pub struct Experiments<'a> {
    /// Tracking at 250 kg (as `summary.json`, without `diagnostics`).
    pub tracking_250kg: Summary,
    /// Tracking at 500 kg.
    pub tracking_500kg: Summary,
    /// Force response at 700 MPa.
    pub bode_700mpa: BodeResult<'a>,
    /// Force response at 1200 MPa.
    pub bode_1200mpa: BodeResult<'a>,
    /// The robust analysis.
    pub robust: RobustResult<'a>,
}

/// The content of `results.json`.
#[derive(Debug, Clone, Serialize)]
pub struct Results<'a> {
    /// `full` or `quick`.
    pub mode: &'static str,
    /// Wall-clock time of the experiments (s).
    pub wall_s: f64,
    /// Worker threads.
    pub jobs: usize,
    /// The comparison, one row per paper result.
    pub rows: &'a [Row],
    /// The experiments' numbers.
    pub experiments: Experiments<'a>,
}

impl Reproduction {
    /// The paper-vs-measured rows.
    pub fn rows(&self) -> Vec<Row> {
        let bw = |b: &Bode| b.response.bandwidth_minus90_rad_per_s;
        let r = &self.robust.report;
        let (v, p) = (&r.velocity_loop, &r.position_loop);
        let mut rows = vec![
            Row::number(
                "Force control, B = 700 MPa (Fig. 9)",
                "-90 deg bandwidth",
                "rad/s",
                180.0,
                bw(&self.bode_700),
                3,
            ),
            Row::number(
                "Force control, B = 1200 MPa (Fig. 9)",
                "-90 deg bandwidth",
                "rad/s",
                228.0,
                bw(&self.bode_1200),
                3,
            ),
            Row::statement(
                "Multiplicative error (Fig. 3)",
                "max |Delta| / Delta_M over w",
                "",
                "below Delta_M (< 1)",
                r.delta_envelope_over_bound_max,
                4,
                Agreement::of_bool(r.delta_bound_check.covers),
            ),
            Row::number(
                "Velocity loop robustness (Fig. 4)",
                "eq 19 margin (holds if > 1)",
                "",
                1.0,
                Some(v.criterion_margin),
                5,
            ),
        ];
        rows[3].paper_text = "holds, almost exact fit".to_owned();
        if !v.criterion_holds {
            rows[3].agreement = Agreement::DoesNotHold;
        }
        rows.push(Row::number(
            "Velocity step responses (Fig. 5)",
            "max overshoot",
            "%",
            35.0,
            Some(v.max_overshoot_percent),
            2,
        ));
        let mut settle = Row::number(
            "Velocity step responses (Fig. 5)",
            "worst settling time (2 % band)",
            "s",
            0.13,
            v.worst_settling_time_s,
            2,
        );
        settle.paper_text = "about 0.13 s".to_owned();
        rows.push(settle);
        rows.push(Row::statement(
            "Position loop robustness (Fig. 7)",
            "eq 17 margin (holds if > 1)",
            "",
            "holds",
            p.criterion_margin,
            4,
            Agreement::of_bool(p.criterion_holds),
        ));
        rows.push(Row::statement(
            "Position step responses (Fig. 8)",
            "max overshoot",
            "%",
            "overshoot (integrator)",
            p.max_overshoot_percent,
            3,
            Agreement::of_bool(p.max_overshoot_percent > 0.0),
        ));
        for (label, s, err, pi) in [
            (
                "Position tracking, 250 kg (Fig. 10)",
                &self.tracking_250,
                0.52,
                0.0023,
            ),
            (
                "Position tracking, 500 kg (Fig. 11)",
                &self.tracking_500,
                0.73,
                0.0032,
            ),
        ] {
            let m = &s.result.metrics;
            rows.push(Row::number(
                label,
                "max position error",
                "mm",
                err,
                m.max_position_error_m.map(|e| e * 1e3),
                2,
            ));
            rows.push(Row::number(
                label,
                "performance index",
                "s",
                pi,
                m.performance_index_s,
                2,
            ));
            rows.push(Row::number(
                label,
                "peak velocity",
                "mm/s",
                225.0,
                Some(m.peak_velocity_m_per_s * 1e3),
                3,
            ));
        }
        rows
    }

    fn notes(&self) -> Vec<String> {
        let b = &self.bode_1200.config;
        let c = &self.plan.robust;
        let mut n = vec![
            "Units: SI in every file; the tables show mm, mm/s and MPa where they read better. \
             Deviation = (measured - paper) / paper. The velocity loop's eq 19 margin is \
             min over w of |(1 + G_N G_V)/(G_N G_V)| / Delta_M (the paper's \"almost exact fit\" \
             reads as a margin of 1); the position loop's is eq 17 with the grid's envelope of \
             |Delta_pos| (eq 23). Performance index = max position error / the trajectory's \
             peak velocity (225 mm/s for the quintic), the paper's definition (section 3.4: \
             0.52 mm / 225 mm/s = 0.0023 s); the peak velocity row is the simulated piston's, \
             and summary.json also gives the error over it (performance_index_simulated_peak_s)."
                .to_owned(),
            "Tracking: the paper's quintic trajectory (start 0.2 m, +120 mm in 1 s, hold 1 s, back \
             in 1 s; the start and the holds are our reading, docs/model.md), position PID with \
             velocity feed-forward (our reading of Fig. 6, whose block diagram is not in the \
             paper's text: it reproduces the paper; pure feedback gives 5-7 times larger errors \
             in our runs), K_Pvel = 19000 N s/m with 250 N friction compensation, LS6 velocity \
             filter, N_cand = 6 with Heun, B_hat = 1500 MPa. The error uses the true position; \
             the controller sees the 0.01 mm encoder."
                .to_owned(),
            format!(
                "Force responses: outer loop off, m = 500 kg at x0 = 0.2 m, F_ref = {} N cos(w t); \
                 gain and phase by a least-squares sine fit over whole periods after at least \
                 {} s of settling; {} grid frequencies from {} to {} rad/s, the -90 deg crossing \
                 refined by {} bisection steps.",
                sig(b.amplitude, 4),
                sig(b.settle_time, 3),
                b.omegas.len(),
                sig(b.omegas[0], 3),
                sig(*b.omegas.last().unwrap_or(&0.0), 3),
                b.bisection_steps
            ),
            format!(
                "Robust analysis: {} plants (m = {} ... {} kg, tau_A, tau_B = {} ... {} ms, d = {} \
                 ... {} ms), nominal m_min = {} kg and d_min = {} ms (the low end of the delay \
                 range, our reading of the paper's \"minimum delay of the valves\", \
                 docs/model.md), {} frequencies; step responses with exact delays (RK4, {} us). \
                 A criterion holds when its margin is above 1.",
                self.robust.report.plant_count,
                sig(c.uncertainty.mass.min, 3),
                sig(c.uncertainty.mass.max, 3),
                sig(c.uncertainty.tau_a.min * 1e3, 3),
                sig(c.uncertainty.tau_a.max * 1e3, 3),
                sig(c.uncertainty.delay.min * 1e3, 3),
                sig(c.uncertainty.delay.max * 1e3, 3),
                sig(c.nominal.mass, 3),
                sig(c.nominal.delay * 1e3, 3),
                c.frequency.points,
                sig(c.velocity_step.step_s * 1e6, 3)
            ),
        ];
        if self.plan.quick {
            n.push(format!(
                "Quick mode: tracking runs stop at {QUICK_TRACKING_DURATION} s (the first move \
                 only), the frequency grids are coarse and the robust grid holds only its corners."
            ));
        }
        n
    }

    /// The paper-vs-measured table, as printed.
    pub fn table(&self) -> String {
        table(&self.rows())
    }

    /// Every output file: the report, results.json and each experiment's files.
    pub fn outputs(&self) -> anyhow::Result<Outputs> {
        let rows = self.rows();
        let mut o = Outputs::new();
        let t250 = self.tracking_250.outputs(true)?;
        let t500 = self.tracking_500.outputs(true)?;
        let b700 = self.bode_700.outputs()?;
        let b1200 = self.bode_1200.outputs()?;
        let rob = self.robust.outputs()?;
        let bode_both = super::bode::figure(&[
            ("B = 700 MPa", &self.bode_700.response),
            ("B = 1200 MPa", &self.bode_1200.response),
        ])
        .to_svg()?;
        let svg = |o: &Outputs, name: &str| -> String {
            o.get(name)
                .map(|b| String::from_utf8_lossy(b).into_owned())
                .unwrap_or_default()
        };
        let fig = |caption: &str, path: &str, svg: String| ReportFigure {
            caption: caption.to_owned(),
            path: path.to_owned(),
            svg,
        };
        let figures = vec![
            fig(
                "Fig. 9: force-control frequency responses at B = 700 and 1200 MPa",
                "bode.svg",
                bode_both.clone(),
            ),
            fig(
                "Fig. 10: position tracking, 250 kg: position and reference",
                "tracking-250kg/position.svg",
                svg(&t250, "position.svg"),
            ),
            fig(
                "Fig. 10: position tracking error, 250 kg",
                "tracking-250kg/error.svg",
                svg(&t250, "error.svg"),
            ),
            fig(
                "Fig. 11: position tracking error, 500 kg",
                "tracking-500kg/error.svg",
                svg(&t500, "error.svg"),
            ),
            fig(
                "Tracking, 250 kg: chamber pressures and their references",
                "tracking-250kg/pressures.svg",
                svg(&t250, "pressures.svg"),
            ),
            fig(
                "Tracking, 250 kg: force reference and force",
                "tracking-250kg/force.svg",
                svg(&t250, "force.svg"),
            ),
            fig(
                "Tracking, 250 kg: valve openings per DFCU",
                "tracking-250kg/valves.svg",
                svg(&t250, "valves.svg"),
            ),
            fig(
                "Fig. 3: multiplicative error and its bound",
                "robust/robust_delta.svg",
                svg(&rob, "robust_delta.svg"),
            ),
            fig(
                "Fig. 4: velocity loop robustness",
                "robust/robust_velocity.svg",
                svg(&rob, "robust_velocity.svg"),
            ),
            fig(
                "Fig. 5: velocity step responses",
                "robust/steps_velocity.svg",
                svg(&rob, "steps_velocity.svg"),
            ),
            fig(
                "Fig. 7: position loop robustness",
                "robust/robust_position.svg",
                svg(&rob, "robust_position.svg"),
            ),
            fig(
                "Fig. 8: position step responses",
                "robust/steps_position.svg",
                svg(&rob, "steps_position.svg"),
            ),
        ];
        let mode = if self.plan.quick { "quick" } else { "full" };
        let report = Report {
            title: "dh reproduce: Linjama, Huova, Huhtala (2016), sections 2.5-2.6 and 3"
                .to_owned(),
            header: vec![
                format!(
                    "Mode: {mode}. {} s on {}; dh {}.",
                    sig(self.wall_s, 3),
                    crate::ui::threads(self.jobs),
                    env!("CARGO_PKG_VERSION")
                ),
                "Paper: M. Linjama, M. Huova, K. Huhtala, Model-based force and position tracking \
                 control of an asymmetric cylinder with a digital hydraulic valve, Int. J. Fluid \
                 Power 17(3), 163-172."
                    .to_owned(),
            ],
            warning: self.plan.quick.then(|| {
                "QUICK MODE: coarse grids and short horizons, for tests. These numbers are not \
                 the paper comparison; run `dh reproduce` without --quick for that."
                    .to_owned()
            }),
            rows: rows.clone(),
            notes: self.notes(),
            sections: vec![Section {
                title: "Switching and energy (not in the paper)".to_owned(),
                text: "The tracking runs above: valve switchings counted on the commands \
                       (per valve as the valve description lists them), the energy account \
                       integrated at the plant's RK4 rate (docs/model.md, section 9). \
                       The balance supply - returned to tank = throttling + mechanical work \
                       + stored change + cavitation floor leaves the residual shown, zero to \
                       rounding by construction: it checks that every term is the one the \
                       equations define, not the integration's accuracy (for that, the \
                       mechanical side's residual in summary.json, and the state-function \
                       residual of docs/model.md, section 9)."
                    .to_owned(),
                head: vec!["quantity".into(), "250 kg".into(), "500 kg".into()],
                rows: crate::energy::side_by_side(&[
                    &self.tracking_250.result.metrics,
                    &self.tracking_500.result.metrics,
                ]),
            }],
            figures,
            files: vec![
                (
                    "results.json".into(),
                    "the table above and every experiment's numbers".into(),
                ),
                ("report.md".into(), "this report as Markdown".into()),
                ("report.html".into(), "this report, self-contained".into()),
                ("bode.svg".into(), "both frequency responses".into()),
                (
                    "tracking-250kg/, tracking-500kg/".into(),
                    "summary.json, trace.csv, scenario.toml and plots of `dh simulate`".into(),
                ),
                (
                    "bode-700mpa/, bode-1200mpa/".into(),
                    "bode.json, bode.csv, bode.svg of `dh bode`".into(),
                ),
                (
                    "robust/".into(),
                    "robust.json, curves, step metrics and plots of `dh robust`".into(),
                ),
            ],
        };
        let results = Results {
            mode,
            wall_s: self.wall_s,
            jobs: self.jobs,
            rows: &rows,
            experiments: Experiments {
                tracking_250kg: tracking_summary(&self.tracking_250),
                tracking_500kg: tracking_summary(&self.tracking_500),
                bode_700mpa: BodeResult {
                    scenario: &self.bode_700.resolved.name,
                    response: &self.bode_700.response,
                },
                bode_1200mpa: BodeResult {
                    scenario: &self.bode_1200.resolved.name,
                    response: &self.bode_1200.response,
                },
                robust: RobustResult {
                    velocity_loop: &self.robust.report.velocity_loop,
                    position_loop: &self.robust.report.position_loop,
                    delta_envelope_over_bound_max: self.robust.report.delta_envelope_over_bound_max,
                    plant_count: self.robust.report.plant_count,
                },
            },
        };
        o.add("report.html", report.html());
        o.add("report.md", report.markdown());
        o.add_json("results.json", &results)?;
        o.add("bode.svg", bode_both);
        o.extend_under("tracking-250kg", t250);
        o.extend_under("tracking-500kg", t500);
        o.extend_under("bode-700mpa", b700);
        o.extend_under("bode-1200mpa", b1200);
        o.extend_under("robust", rob);
        Ok(o)
    }
}

/// The comparison as a terminal table.
pub fn table(rows: &[Row]) -> String {
    let w0 = rows.iter().map(|r| r.experiment.len()).max().unwrap_or(0);
    let w1 = rows.iter().map(|r| r.quantity.len()).max().unwrap_or(0);
    let w2 = rows.iter().map(|r| r.paper_text.len()).max().unwrap_or(0);
    let w3 = rows
        .iter()
        .map(|r| r.measured_text.len())
        .max()
        .unwrap_or(0);
    let mut s = format!(
        "  {:<w0$}  {:<w1$}  {:<w2$}  {:<w3$}  {:>9}  agreement\n",
        "experiment", "quantity", "paper", "measured", "deviation"
    );
    for r in rows {
        let q = &r.quantity;
        s.push_str(&format!(
            "  {:<w0$}  {:<w1$}  {:<w2$}  {:<w3$}  {:>9}  {}\n",
            r.experiment,
            q,
            r.paper_text,
            r.measured_text,
            r.deviation_percent
                .map_or("-".to_owned(), |d| format!("{d:+.1} %")),
            r.agreement.text()
        ));
    }
    s.push_str("  ");
    s.push_str(Agreement::LEGEND);
    s
}

/// A tracking run's summary in `results.json`: `summary.json` without its diagnostics,
/// which stay in each experiment's own `summary.json`.
fn tracking_summary(s: &Simulated) -> Summary {
    Summary {
        diagnostics: None,
        // Timed while the other tracking run shared the machine.
        step_time_us: None,
        ..s.summary()
    }
}

/// Runs `dh reproduce`.
pub fn run(args: ReproduceArgs, ui: &Ui) -> anyhow::Result<()> {
    let plan = Plan::new(args.quick, ui.jobs)?;
    let out = crate::output_dir::OutputDir::begin(&args.out)?;
    let done = reproduce(plan, ui)?;
    let outputs = done.outputs()?;
    out.write(&outputs)?;
    out.commit()?;
    let mode = if args.quick {
        " (QUICK MODE: not the paper comparison)"
    } else {
        ""
    };
    ui.say(format!(
        "dh reproduce{mode}: {} s on {}\n{}",
        sig(done.wall_s, 3),
        crate::ui::threads(done.jobs),
        done.table()
    ));
    ui.say(format!(
        "wrote {} files to {}; open {}",
        outputs.len(),
        args.out.display(),
        args.out.join("report.html").display()
    ));
    Ok(())
}
