//! `dh robust`: the linear robust analysis of the velocity and position loops.
//!
//! `dh robust SCENARIO` analyses the controller of a scenario: the gains of its outer
//! loop ([`ScenarioGains`]) replace the configuration's `velocity_gain` and `position_pid`;
//! the uncertainty grid, the nominal model and the bounds stay the configuration's.

use std::path::Path;
use std::time::Instant;

use serde::Serialize;

use dh_controllers::linear::{
    analyse, BoundCheck, CriterionResult, LoopSummary, RobustConfig, RobustReport, StepAnalysis,
};
use dh_core::trace::number;
use dh_core::{LinearOuterLoop, OuterLoopConfig};

use crate::cli::RobustArgs;
use crate::diagnostics::tag_of;
use crate::error::{bad, dh_error};
use crate::keys::{apply_sets, Alias, Assignment};
use crate::output::{csv_table, Outputs};
use crate::plot::{Figure, Legend, Panel, Series, COLORS, GREY};
use crate::scenario::{from_toml, parse_sets, Resolved};
use crate::ui::{sig, Ui};

/// Short keys of the robust configuration and the dotted keys they stand for.
pub const ALIASES: &[Alias] = &[
    ("mass_min", &["uncertainty.mass.min"]),
    ("mass_max", &["uncertainty.mass.max"]),
    ("mass_points", &["uncertainty.mass.points"]),
    (
        "tau_min",
        &["uncertainty.tau_a.min", "uncertainty.tau_b.min"],
    ),
    (
        "tau_max",
        &["uncertainty.tau_a.max", "uncertainty.tau_b.max"],
    ),
    (
        "tau_points",
        &["uncertainty.tau_a.points", "uncertainty.tau_b.points"],
    ),
    ("delay_min", &["uncertainty.delay.min"]),
    ("delay_max", &["uncertainty.delay.max"]),
    ("delay_points", &["uncertainty.delay.points"]),
    ("m_min", &["nominal.mass"]),
    ("d_min", &["nominal.delay"]),
    ("k_pvel", &["velocity_gain"]),
    ("delta_k", &["delta_bound.k"]),
    ("delta_tau", &["delta_bound.tau"]),
    ("kp", &["position_pid.kp"]),
    ("tau_p", &["position_pid.tau_p"]),
    ("ki", &["position_pid.ki"]),
    ("kd", &["position_pid.kd"]),
    ("tau_d", &["position_pid.tau_d"]),
];

/// The controller gains of a scenario's outer loop, the ones the linear analysis models:
/// the loop's [`LinearOuterLoop`] ([`OuterLoopConfig::linear_model`]).
///
/// A `position_pid` gives K_Pvel (`outer_loop.velocity.gain`) and the PID gains (`kp`,
/// `tau_p`, `ki`, `kd`, `tau_d`), a `velocity_p` gives K_Pvel (`outer_loop.gain`) only, a
/// plug-in loop what its `linear_model` returns. The rest of the loop (friction
/// compensation, dead zone, discretisation, feed-forward) is nonlinear or sampled and not
/// part of the linear model.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ScenarioGains(pub LinearOuterLoop);

impl ScenarioGains {
    /// The gains of the outer loop of `resolved`. A scenario without an outer loop, or with
    /// one without a linear model, is bad input naming `outer_loop`.
    pub fn of(resolved: &Resolved) -> anyhow::Result<Self> {
        let what = resolved.what();
        let outer = resolved.scenario.outer_loop.as_deref().ok_or_else(|| {
            bad(format!(
                "{what} has no `outer_loop`: the robust analysis takes its controller gains \
                 from the linear model of the outer loop"
            ))
        })?;
        Self::of_outer_loop(outer).map_err(|e| bad(format!("{what}: {e}")))
    }

    /// The gains of an outer-loop description: its linear model, validated (a loop that
    /// builds gives a valid one, [`OuterLoopConfig::linear_model`]; an invalid one is the
    /// loop's fault and said so). Errors name `outer_loop` and its `type`.
    pub fn of_outer_loop(outer: &dyn OuterLoopConfig) -> Result<Self, String> {
        let model = outer.linear_model().ok_or_else(|| {
            format!(
                "`outer_loop` of type `{}` has no linear model for the robust analysis to take \
                 its gains from (`position_pid` and `velocity_p` have one; a plug-in loop \
                 provides one by implementing `OuterLoopConfig::linear_model`: docs/plugins.md, \
                 section \"The linear model, for dh robust\")",
                tag_of(outer)
            )
        })?;
        model.validate().map_err(|e| {
            format!(
                "`outer_loop` of type `{}` gives an invalid linear model \
                 (`OuterLoopConfig::linear_model`): {e}",
                tag_of(outer)
            )
        })?;
        Ok(Self(model))
    }

    /// Puts the gains into `config` ([`RobustConfig::set_outer_loop`]).
    pub fn apply(&self, config: &mut RobustConfig) {
        config.set_outer_loop(&self.0);
    }

    /// The configuration keys the gains set, for messages.
    pub fn keys(&self) -> &'static str {
        if self.0.position_pid.is_some() {
            "velocity_gain and position_pid"
        } else {
            "velocity_gain"
        }
    }
}

/// The configuration: the paper's (or `file`), with the controller gains of a scenario
/// (if any), then the overrides, validated. `--set` addresses the robust configuration and
/// comes last, so it can still change a gain taken from the scenario.
pub fn config(
    file: Option<&Path>,
    gains: Option<&ScenarioGains>,
    sets: &[Assignment],
    threads: usize,
) -> anyhow::Result<RobustConfig> {
    let mut base = match file {
        None => RobustConfig::paper(),
        Some(path) => {
            let label = path.display().to_string();
            if !path.exists() {
                return Err(bad(format!(
                    "robust configuration `{label}` does not exist"
                )));
            }
            let text = crate::output::read_input(path, &format!("`{label}`"))?;
            from_toml::<RobustConfig>(&label, &text).map_err(bad)?
        }
    };
    if let Some(g) = gains {
        g.apply(&mut base);
    }
    let (mut cfg, _) =
        apply_sets(&base, "robust configuration", sets, ALIASES).map_err(|e| match gains {
            // A scenario key (`plant.mass`) is the likely slip.
            Some(_) => bad(format!(
                "{e:#} (--set keys address the robust configuration, not the scenario)"
            )),
            None => e,
        })?;
    cfg.threads = threads;
    cfg.validate()
        .map_err(|e| dh_error("robust configuration", e))?;
    Ok(cfg)
}

/// The content of `robust.json`: the headline numbers of both loops, then details.
#[derive(Debug, Clone, Serialize)]
pub struct RobustFile<'a> {
    /// Velocity loop: eq 19 against Delta_M, velocity steps.
    pub velocity_loop: &'a LoopSummary,
    /// Position loop: eq 17 against the envelope of |Delta_pos|, position steps.
    pub position_loop: &'a LoopSummary,
    /// max over w of envelope(|Delta|) / Delta_M (< 1: Delta_M bounds the grid).
    pub delta_envelope_over_bound_max: f64,
    /// The bound check in full.
    pub delta_bound_check: &'a BoundCheck,
    /// Eq 17 for the velocity loop (against the grid's envelope rather than Delta_M).
    pub velocity_loop_eq17: &'a CriterionResult,
    /// The largest factor on (Kp, KI, KD) that passes.
    pub position_max_scale_passing: Option<f64>,
    /// Number of plants of the grid.
    pub plant_count: usize,
    /// Wall-clock time (s).
    pub wall_s: f64,
    /// The configuration analysed.
    pub config: &'a RobustConfig,
}

/// A finished analysis.
#[derive(Debug, Clone)]
pub struct Robust {
    /// The configuration.
    pub config: RobustConfig,
    /// The report.
    pub report: RobustReport,
    /// Wall-clock time (s).
    pub wall_s: f64,
    /// Where the controller gains came from (`dh robust SCENARIO`): the scenario's name and
    /// the configuration keys they set. `None`: the configuration's own.
    pub gains_from: Option<(String, &'static str)>,
}

/// Runs the analysis.
pub fn robust(config: RobustConfig) -> anyhow::Result<Robust> {
    let t0 = Instant::now();
    let report = analyse(&config).map_err(|e| dh_error("robust analysis", e))?;
    Ok(Robust {
        config,
        report,
        wall_s: t0.elapsed().as_secs_f64(),
        gains_from: None,
    })
}

impl Robust {
    /// robust.json, robust_config.toml, robust_curves.csv, the step metrics and the plots.
    pub fn outputs(&self) -> anyhow::Result<Outputs> {
        let r = &self.report;
        let mut o = Outputs::new();
        o.add_json(
            "robust.json",
            &RobustFile {
                velocity_loop: &r.velocity_loop,
                position_loop: &r.position_loop,
                delta_envelope_over_bound_max: r.delta_envelope_over_bound_max,
                delta_bound_check: &r.delta_bound_check,
                velocity_loop_eq17: &r.velocity.eq17,
                position_max_scale_passing: r.position.max_scale_passing,
                plant_count: r.plant_count,
                wall_s: self.wall_s,
                config: &self.config,
            },
        )?;
        let mut cfg = self.config.clone();
        cfg.threads = 0;
        let origin = self
            .gains_from
            .as_ref()
            .map(|(name, keys)| {
                format!("# {keys}: from the outer loop of scenario {name}, before any --set.\n")
            })
            .unwrap_or_default();
        o.add(
            "robust_config.toml",
            format!(
                "# The robust analysis configuration as run (`dh robust --config FILE`).\n\
                 {origin}{}",
                crate::keys::to_toml_pretty(&cfg)?
            ),
        );
        let c = &r.curves;
        let curves = (0..c.omega_rad_per_s.len()).map(|i| CurveRow {
            omega_rad_per_s: c.omega_rad_per_s[i],
            delta_envelope: c.delta_envelope[i],
            delta_bound: c.delta_bound[i],
            velocity_inverse_complementary: c.velocity_inverse_complementary[i],
            delta_pos_envelope: c.delta_pos_envelope[i],
            position_inverse_complementary: c.position_inverse_complementary[i],
        });
        o.add("robust_curves.csv", csv_table(curves)?);
        o.add(
            "robust_steps.csv",
            steps_csv(&r.velocity.steps, &r.position.steps)?,
        );
        for (name, fig) in self.figures() {
            o.add(name, fig.to_svg()?);
        }
        Ok(o)
    }

    /// The plots of Fig. 3, 4, 5, 7 and 8.
    pub fn figures(&self) -> Vec<(&'static str, Figure)> {
        let r = &self.report;
        let c = &r.curves;
        let w = &c.omega_rad_per_s;
        let zip =
            |y: &[f64]| -> Vec<(f64, f64)> { w.iter().copied().zip(y.iter().copied()).collect() };
        let b = &self.config.delta_bound;
        let mut delta = Vec::new();
        for (i, p) in c.plants.iter().enumerate() {
            delta.push(
                Series::line(
                    if i == 0 {
                        "|Delta| of corner and worst plants"
                    } else {
                        ""
                    },
                    zip(&p.delta_abs),
                    7,
                )
                .width(1),
            );
        }
        delta.push(Series::line(
            format!("envelope of |Delta| over {} plants", r.plant_count),
            zip(&c.delta_envelope),
            0,
        ));
        delta.push(
            Series::line(
                format!("Delta_M = {} |{} s jw + 1|", sig(b.k, 3), sig(b.tau, 3)),
                zip(&c.delta_bound),
                3,
            )
            .dashed(),
        );
        let fig3 = magnitude_panel(
            format!(
                "Multiplicative error (Fig. 3): max |Delta| / Delta_M = {}",
                sig(r.delta_envelope_over_bound_max, 4)
            ),
            delta,
        );
        let v = &r.velocity_loop;
        let fig4 = magnitude_panel(
            format!(
                "Velocity loop robustness (Fig. 4, eq 19), K_Pvel = {} N s/m: margin {}",
                sig(self.config.velocity_gain, 5),
                margin_text(v.criterion_margin)
            ),
            vec![
                Series::line(
                    "|(1 + G_N G_V) / (G_N G_V)|",
                    zip(&c.velocity_inverse_complementary),
                    2,
                ),
                Series::line("Delta_M", zip(&c.delta_bound), 3).dashed(),
                Series::line("envelope of |Delta|", zip(&c.delta_envelope), 0),
            ],
        );
        let p = &r.position_loop;
        let fig7 = magnitude_panel(
            format!(
                "Position loop robustness (Fig. 7, eq 17, 23): margin {}",
                margin_text(p.criterion_margin)
            ),
            vec![
                Series::line(
                    "|(1 + G_N,pos G_p) / (G_N,pos G_p)|",
                    zip(&c.position_inverse_complementary),
                    2,
                ),
                Series::line("envelope of |Delta_pos|", zip(&c.delta_pos_envelope), 0),
            ],
        );
        vec![
            ("robust_delta.svg", Figure::single(fig3)),
            ("robust_velocity.svg", Figure::single(fig4)),
            ("robust_position.svg", Figure::single(fig7)),
            (
                "steps_velocity.svg",
                Figure::single(step_panel(
                    &r.velocity.steps,
                    "Velocity step responses (Fig. 5)",
                    "velocity (m/s per m/s)",
                    v,
                )),
            ),
            (
                "steps_position.svg",
                Figure::single(step_panel(
                    &r.position.steps,
                    "Position step responses (Fig. 8)",
                    "position (m per m)",
                    p,
                )),
            ),
        ]
    }

    /// The human summary.
    pub fn table(&self) -> String {
        let r = &self.report;
        let (v, p) = (&r.velocity_loop, &r.position_loop);
        let yes = |b: bool| if b { "yes" } else { "NO" }.to_owned();
        let settle =
            |s: Option<f64>| s.map_or("not settled".to_owned(), |s| format!("{} s", sig(s, 3)));
        let gain = |g: Option<f64>, unit: &str| {
            g.map_or("-".to_owned(), |g| format!("{} {unit}", sig(g, 5)))
        };
        let rows = [
            (
                "criterion holds",
                yes(v.criterion_holds),
                yes(p.criterion_holds),
            ),
            (
                "criterion margin",
                sig(v.criterion_margin, 4),
                sig(p.criterion_margin, 4),
            ),
            (
                "at omega",
                format!("{} rad/s", sig(v.margin_omega_rad_per_s, 4)),
                format!("{} rad/s", sig(p.margin_omega_rad_per_s, 4)),
            ),
            (
                "max gain passing",
                gain(v.max_gain_passing, "N s/m"),
                gain(p.max_gain_passing, "1/s (Kp)"),
            ),
            (
                "max overshoot",
                format!("{} %", sig(v.max_overshoot_percent, 3)),
                format!("{} %", sig(p.max_overshoot_percent, 3)),
            ),
            (
                "worst settling (2 %)",
                settle(v.worst_settling_time_s),
                settle(p.worst_settling_time_s),
            ),
        ];
        let origin = self
            .gains_from
            .as_ref()
            .map(|(name, _)| format!(", the controller of scenario {name}"))
            .unwrap_or_default();
        let mut s = format!(
            "robust analysis{origin}: {} plants, {} frequencies, {} s\n  {:<22}{:<20}{}\n",
            r.plant_count,
            r.curves.omega_rad_per_s.len(),
            sig(self.wall_s, 3),
            "",
            "velocity loop",
            "position loop"
        );
        for (a, b, c) in rows {
            s.push_str(&format!("  {a:<22}{b:<20}{c}\n"));
        }
        s.push_str(&format!(
            "  max |Delta| / Delta_M  {} ({})",
            sig(r.delta_envelope_over_bound_max, 4),
            if r.delta_bound_check.covers {
                "Delta_M bounds the grid"
            } else {
                "Delta_M does NOT bound the grid"
            }
        ));
        s
    }
}

/// One line of `robust_curves.csv`: the curves of Fig. 3 and 7 at one frequency.
#[derive(Serialize)]
struct CurveRow {
    #[serde(serialize_with = "number::serialize")]
    omega_rad_per_s: f64,
    #[serde(serialize_with = "number::serialize")]
    delta_envelope: f64,
    #[serde(serialize_with = "number::serialize")]
    delta_bound: f64,
    #[serde(serialize_with = "number::serialize")]
    velocity_inverse_complementary: f64,
    #[serde(serialize_with = "number::serialize")]
    delta_pos_envelope: f64,
    #[serde(serialize_with = "number::serialize")]
    position_inverse_complementary: f64,
}

/// One line of `robust_steps.csv`: the step metrics of one loop with one plant.
#[derive(Serialize)]
struct StepRow {
    #[serde(rename = "loop")]
    loop_name: &'static str,
    #[serde(serialize_with = "number::serialize")]
    mass_kg: f64,
    #[serde(serialize_with = "number::serialize")]
    tau_a_s: f64,
    #[serde(serialize_with = "number::serialize")]
    tau_b_s: f64,
    #[serde(serialize_with = "number::serialize")]
    delay_s: f64,
    #[serde(serialize_with = "number::serialize")]
    overshoot_percent: f64,
    #[serde(serialize_with = "number::serialize")]
    peak_time_s: f64,
    #[serde(serialize_with = "number::serialize_option")]
    settling_time_2pct_s: Option<f64>,
    #[serde(serialize_with = "number::serialize_option")]
    settling_time_5pct_s: Option<f64>,
    #[serde(serialize_with = "number::serialize")]
    final_value: f64,
}

fn steps_csv(v: &StepAnalysis, p: &StepAnalysis) -> anyhow::Result<Vec<u8>> {
    let rows = [("velocity", v), ("position", p)]
        .into_iter()
        .flat_map(|(name, a)| {
            a.metrics.iter().map(move |m| StepRow {
                loop_name: name,
                mass_kg: m.plant.mass,
                tau_a_s: m.plant.tau_a,
                tau_b_s: m.plant.tau_b,
                delay_s: m.plant.delay,
                overshoot_percent: m.overshoot_percent,
                peak_time_s: m.peak_time_s,
                settling_time_2pct_s: m.settling_time_2pct_s,
                settling_time_5pct_s: m.settling_time_5pct_s,
                final_value: m.final_value,
            })
        });
    csv_table(rows)
}

/// A criterion margin for a figure's title. An infinite one (a loop gain so small that the
/// criterion's ratio overflows, `null` in robust.json) reads `above 1.8e308`, not `inf`.
fn margin_text(margin: f64) -> String {
    if margin == f64::INFINITY {
        "above 1.8e308".to_owned()
    } else {
        sig(margin, 4)
    }
}

/// A panel of magnitudes over angular frequency, both axes logarithmic (Fig. 3, 4, 7).
fn magnitude_panel(title: String, series: Vec<Series>) -> Panel {
    Panel {
        title,
        x_label: "angular frequency (rad/s)".into(),
        y_label: "magnitude".into(),
        series,
        log_x: true,
        log_y: true,
        legend: Legend::UpperLeft,
        ..Panel::default()
    }
}

fn step_panel(a: &StepAnalysis, title: &str, y: &str, summary: &LoopSummary) -> Panel {
    let dt = a.output_step_s;
    let mut series = Vec::new();
    let mut t_end: f64 = 0.0;
    for (i, s) in a.series.iter().enumerate() {
        let worst = s.plant == a.max_overshoot_plant || s.plant == a.worst_settling_2pct_plant;
        let pts: Vec<(f64, f64)> = s
            .output
            .iter()
            .enumerate()
            .map(|(k, &v)| (k as f64 * dt, v))
            .collect();
        t_end = t_end.max(pts.last().map_or(0.0, |q| q.0));
        let label = if worst {
            format!(
                "m = {} kg, tau = {}/{} ms, d = {} ms",
                sig(s.plant.mass, 3),
                sig(s.plant.tau_a * 1e3, 2),
                sig(s.plant.tau_b * 1e3, 2),
                sig(s.plant.delay * 1e3, 2)
            )
        } else if i == 0 {
            "grid corners".to_owned()
        } else {
            String::new()
        };
        let mut line = Series::line(label, pts, if worst { 3 } else { 0 });
        if !worst {
            line = line.width(1).color(COLORS[0]);
        }
        series.push(line);
    }
    series.push(
        Series::line("", vec![(0.0, 1.02), (t_end, 1.02)], 0)
            .color(GREY)
            .dashed()
            .width(1),
    );
    series.push(
        Series::line("2 % band", vec![(0.0, 0.98), (t_end, 0.98)], 0)
            .color(GREY)
            .dashed()
            .width(1),
    );
    let settle = summary
        .worst_settling_time_s
        .map_or("not settled".to_owned(), |s| format!("{} s", sig(s, 3)));
    Panel {
        title: format!(
            "{title}: max overshoot {} %, worst 2 % settling {settle}",
            sig(summary.max_overshoot_percent, 3)
        ),
        x_label: "time (s)".into(),
        y_label: y.into(),
        series,
        legend: Legend::LowerRight,
        ..Panel::default()
    }
}

/// Runs `dh robust`.
pub fn run(args: RobustArgs, ui: &Ui) -> anyhow::Result<()> {
    let sets = parse_sets(&args.set)?;
    let from = match &args.scenario {
        Some(arg) => {
            let resolved = Resolved::load(arg, &[])?;
            let gains = ScenarioGains::of(&resolved)?;
            // A copied file keeps the name inside it: say which file it was.
            let name = if *arg == resolved.name {
                resolved.name
            } else {
                format!("{} ({arg})", resolved.name)
            };
            Some((gains, name))
        }
        None => None,
    };
    let cfg = config(
        args.config.as_deref(),
        from.as_ref().map(|(g, _)| g),
        &sets,
        ui.jobs,
    )?;
    let out = crate::output_dir::OutputDir::begin(&args.out)?;
    let bar = ui.bar(1, "robust analysis");
    let done = robust(cfg);
    bar.finish_and_clear();
    let mut done = done?;
    done.gains_from = from.map(|(g, name)| (name, g.keys()));
    out.finish(&done.outputs()?, ui, done.table())?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use dh_controllers::{ModifiedPid, PositionPidConfig, VelocityLoopConfig};
    use dh_core::{ControlContext, DhError, OuterLoop};
    use serde::Deserialize;

    #[test]
    fn gains_of_the_known_outer_loops() {
        let mut pid = PositionPidConfig::paper();
        pid.pid.kp = 20.0;
        pid.velocity.gain = 15000.0;
        let g = ScenarioGains::of_outer_loop(&pid).unwrap();
        assert_eq!(g.0.velocity_gain, 15000.0);
        assert_eq!(g.0.position_pid, Some(pid.pid));
        let v = VelocityLoopConfig {
            gain: 12345.0,
            ..VelocityLoopConfig::paper()
        };
        let g = ScenarioGains::of_outer_loop(&v).unwrap();
        assert_eq!(g.0.velocity_gain, 12345.0);
        assert_eq!(g.0.position_pid, None);
        let mut c = RobustConfig::paper();
        g.apply(&mut c);
        assert_eq!(c.velocity_gain, 12345.0);
        assert_eq!(c.position_pid, ModifiedPid::paper());
        // The paper's loop gives exactly the paper's configuration.
        let mut c = RobustConfig::paper();
        ScenarioGains::of_outer_loop(&PositionPidConfig::paper())
            .unwrap()
            .apply(&mut c);
        assert_eq!(c, RobustConfig::paper());
    }

    /// An outer loop without a linear model, or with the one its field says.
    #[derive(Debug, Clone, Serialize, Deserialize)]
    struct Bang {
        model: Option<f64>,
    }

    #[typetag::serde(name = "test_bang_bang")]
    impl OuterLoopConfig for Bang {
        fn build(&self, _: &ControlContext<'_>) -> dh_core::Result<Box<dyn OuterLoop>> {
            Err(DhError::InvalidConfig {
                field: "force".into(),
                reason: "a test description only".into(),
            })
        }

        fn linear_model(&self) -> Option<LinearOuterLoop> {
            self.model.map(LinearOuterLoop::velocity)
        }
    }

    #[test]
    fn loops_without_a_valid_linear_model_are_named() {
        let e = ScenarioGains::of_outer_loop(&Bang { model: None }).unwrap_err();
        assert!(
            e.contains("`outer_loop`")
                && e.contains("test_bang_bang")
                && e.contains("OuterLoopConfig::linear_model")
                && e.contains("docs/plugins.md"),
            "{e}"
        );
        let e = ScenarioGains::of_outer_loop(&Bang { model: Some(-1.0) }).unwrap_err();
        assert!(
            e.contains("`outer_loop`")
                && e.contains("test_bang_bang")
                && e.contains("invalid linear model")
                && e.contains("`velocity_gain`"),
            "{e}"
        );
        let g = ScenarioGains::of_outer_loop(&Bang { model: Some(7.0) }).unwrap();
        assert_eq!(g.0, LinearOuterLoop::velocity(7.0));
    }
}
