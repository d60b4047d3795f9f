//! `dh bode`: the force-control frequency response and its -90 degree bandwidth.

use std::time::Instant;

use indicatif::ProgressBar;
use rayon::prelude::*;
use serde::Serialize;

use dh_core::error::Number;
use dh_core::experiments::{
    frequency_response_with, log_space, nyquist_rad_per_s, FrequencyResponse,
    FrequencyResponseConfig,
};
use dh_core::trace::number;

use crate::cli::BodeArgs;
use crate::error::{bad, dh_error};
use crate::output::{csv_table, Outputs};
use crate::output_dir::OutputDir;
use crate::plot::{Figure, Legend, Panel, Series, GREY};
use crate::scenario::Resolved;
use crate::ui::{sig, Ui};

/// Parses a `MIN:MAX:N` frequency grid (rad/s) into `N` log-spaced values.
pub fn parse_omega(text: &str) -> anyhow::Result<Vec<f64>> {
    let parts: Vec<&str> = text.split(':').map(str::trim).collect();
    let err = |why: &str| {
        bad(format!(
            "--omega {text}: {why} (expected MIN:MAX:N, e.g. 10:600:25)"
        ))
    };
    if parts.len() != 3 {
        return Err(err("three fields are needed"));
    }
    let lo: f64 = parts[0].parse().map_err(|_| err("MIN is not a number"))?;
    let hi: f64 = parts[1].parse().map_err(|_| err("MAX is not a number"))?;
    let n: usize = parts[2]
        .parse()
        .map_err(|_| err("N is not a whole number"))?;
    if !(lo.is_finite() && lo > 0.0) {
        return Err(err("MIN must be a finite number > 0"));
    }
    if !(hi.is_finite() && hi >= lo) {
        return Err(err("MAX must be a finite number >= MIN"));
    }
    if n == 0 || n > 10_000 {
        return Err(err("N must lie in 1 ... 10000"));
    }
    if n > 1 && hi == lo {
        return Err(err("MAX must be > MIN for more than one point"));
    }
    // As `dh sweep --vary` ranges: one point cannot be both ends (it ran MIN alone).
    if n == 1 && hi != lo {
        return Err(err(
            "N = 1 runs MIN alone, not MAX: give N >= 2 for both ends, or MIN = MAX",
        ));
    }
    Ok(log_space(lo, hi, n))
}

/// The content of `bode.json`.
#[derive(Debug, Clone, Serialize)]
pub struct BodeFile<'a> {
    /// The scenario.
    pub scenario: &'a str,
    /// The response: `points` and `bandwidth_minus90_rad_per_s`.
    #[serde(flatten)]
    pub response: &'a FrequencyResponse,
    /// Force reference amplitude (N).
    pub amplitude_n: f64,
    /// The settings.
    pub settings: &'a FrequencyResponseConfig,
    /// Wall-clock time (s).
    pub wall_s: f64,
    /// The `--set` overrides applied.
    pub overrides: Vec<String>,
}

/// A finished frequency response.
#[derive(Debug, Clone)]
pub struct Bode {
    /// The scenario.
    pub resolved: Resolved,
    /// The settings.
    pub config: FrequencyResponseConfig,
    /// The response.
    pub response: FrequencyResponse,
    /// Wall-clock time (s).
    pub wall_s: f64,
}

/// The sine amplitude of the scenario's trajectory (N), if it is a sine.
pub fn scenario_amplitude(r: &Resolved) -> Option<f64> {
    let kind = r.get("trajectory.type")?.as_str()?;
    (kind == "sine")
        .then(|| r.number("trajectory.amplitude"))
        .flatten()
}

/// Runs the frequency response of `resolved` (validated) with `config`, over the worker
/// pool of `ui`, advancing `bar` once per grid frequency.
pub fn bode(
    resolved: Resolved,
    config: FrequencyResponseConfig,
    ui: &Ui,
    bar: &ProgressBar,
) -> anyhow::Result<Bode> {
    config
        .validate_for(&resolved.scenario)
        .map_err(|e| dh_error("frequency response settings", e))?;
    let pool = ui.pool()?;
    let t0 = Instant::now();
    let response = pool
        .install(|| {
            frequency_response_with(&resolved.scenario, &config, |ws, f| {
                ws.par_iter()
                    .map(|&w| {
                        let p = f(w);
                        bar.inc(1);
                        p
                    })
                    .collect()
            })
        })
        .map_err(|e| dh_error(&resolved.what(), e))?;
    Ok(Bode {
        resolved,
        config,
        response,
        wall_s: t0.elapsed().as_secs_f64(),
    })
}

/// One line of `bode.csv`.
#[derive(Serialize)]
struct BodeRow {
    #[serde(serialize_with = "number::serialize")]
    omega_rad_per_s: f64,
    #[serde(serialize_with = "number::serialize")]
    gain: f64,
    #[serde(serialize_with = "number::serialize")]
    gain_db: f64,
    #[serde(serialize_with = "number::serialize")]
    phase_deg: f64,
    #[serde(serialize_with = "number::serialize")]
    saturated_fraction: f64,
}

/// A point is flagged as not linear when some DFCU was fully open in more than this
/// fraction of its fitted samples.
pub const SATURATION_WARNING: f64 = 0.05;

impl Bode {
    /// bode.json, bode.csv and bode.svg.
    pub fn outputs(&self) -> anyhow::Result<Outputs> {
        let mut o = Outputs::new();
        o.add_json(
            "bode.json",
            &BodeFile {
                scenario: &self.resolved.name,
                response: &self.response,
                amplitude_n: self.config.amplitude,
                settings: &self.config,
                wall_s: self.wall_s,
                overrides: self.resolved.sets.iter().map(|s| s.display()).collect(),
            },
        )?;
        let rows = self.response.points.iter().map(|p| BodeRow {
            omega_rad_per_s: p.omega_rad_per_s,
            gain: p.gain,
            gain_db: 20.0 * p.gain.log10(),
            phase_deg: p.phase_deg,
            saturated_fraction: p.saturated_fraction,
        });
        o.add("bode.csv", csv_table(rows)?);
        o.add("bode.svg", self.figure().to_svg()?);
        Ok(o)
    }

    /// The Bode plot: gain (dB) and phase (deg) over log frequency, with the -90 degree
    /// line and the bandwidth.
    pub fn figure(&self) -> Figure {
        figure(&[(self.resolved.name.as_str(), &self.response)])
    }

    /// The human summary.
    pub fn table(&self) -> String {
        let mut s = format!(
            "scenario {}: force-control frequency response, {} N amplitude, {} frequencies in {} s\n",
            self.resolved.name,
            sig(self.config.amplitude, 4),
            self.response.points.len(),
            sig(self.wall_s, 3)
        );
        s.push_str("  omega (rad/s)   gain (dB)   phase (deg)   valve fully open (%)\n");
        for p in &self.response.points {
            let row = format!(
                "  {:>13}   {:>9}   {:>11}   {:>20}",
                sig(p.omega_rad_per_s, 4),
                format!("{:.2}", 20.0 * p.gain.log10()),
                if p.phase_deg.is_nan() {
                    "no phase".to_owned()
                } else {
                    format!("{:.1}", p.phase_deg)
                },
                format!(
                    "{:.1}{}",
                    100.0 * p.saturated_fraction,
                    if p.saturated_fraction > SATURATION_WARNING {
                        " *"
                    } else {
                        "  "
                    }
                )
            );
            s.push_str(row.trim_end());
            s.push('\n');
        }
        let saturated: Vec<String> = self
            .response
            .points
            .iter()
            .filter(|p| p.saturated_fraction > SATURATION_WARNING)
            .map(|p| sig(p.omega_rad_per_s, 4))
            .collect();
        if !saturated.is_empty() {
            s.push_str(&format!(
                "warning (*): at {} rad/s some DFCU was fully open in more than {} % of the fitted \
                 samples: the flow limits the force there, so those points are not a linear \
                 response (lower --amplitude)\n",
                saturated.join(", "),
                100.0 * SATURATION_WARNING
            ));
        }
        s.push_str(&match self.response.bandwidth_minus90_rad_per_s {
            Some(w) => format!(
                "-90 deg bandwidth: {} rad/s ({} Hz)",
                sig(w, 4),
                sig(w / std::f64::consts::TAU, 3)
            ),
            None => "-90 deg bandwidth: the phase does not reach -90 deg on this grid".to_owned(),
        });
        s
    }
}

/// A Bode plot of one or more responses.
pub fn figure(responses: &[(&str, &FrequencyResponse)]) -> Figure {
    let mut gain = Vec::new();
    let mut phase = Vec::new();
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for (i, (name, r)) in responses.iter().enumerate() {
        let g: Vec<(f64, f64)> = r
            .points
            .iter()
            .map(|p| (p.omega_rad_per_s, 20.0 * p.gain.log10()))
            .collect();
        let ph: Vec<(f64, f64)> = r
            .points
            .iter()
            .map(|p| (p.omega_rad_per_s, p.phase_deg))
            .collect();
        for p in &r.points {
            lo = lo.min(p.omega_rad_per_s);
            hi = hi.max(p.omega_rad_per_s);
        }
        gain.push(Series::line(*name, g.clone(), i));
        gain.push(Series::line("", g, i).points().width(0));
        phase.push(Series::line(*name, ph.clone(), i));
        phase.push(Series::line("", ph, i).points().width(0));
        if let Some(w) = r.bandwidth_minus90_rad_per_s {
            phase.push(
                Series::line(
                    format!("{name}: -90 deg at {} rad/s", sig(w, 4)),
                    vec![(w, -90.0)],
                    i,
                )
                .points()
                .width(2),
            );
        }
    }
    if lo.is_finite() {
        phase.push(
            Series::line("-90 deg", vec![(lo, -90.0), (hi, -90.0)], 0)
                .color(GREY)
                .dashed()
                .width(1),
        );
    }
    Figure::stacked(
        vec![
            Panel {
                title: "Force control: gain |F / F_ref|".into(),
                x_label: "angular frequency (rad/s)".into(),
                y_label: "gain (dB)".into(),
                series: gain,
                log_x: true,
                ..Panel::default()
            },
            Panel {
                title: "Force control: phase of F relative to F_ref".into(),
                x_label: "angular frequency (rad/s)".into(),
                y_label: "phase (deg)".into(),
                series: phase,
                log_x: true,
                legend: Legend::LowerLeft,
                ..Panel::default()
            },
        ],
        380,
    )
}

/// The settings of `dh bode` from its flags.
pub fn config_of(args: &BodeArgs, resolved: &Resolved) -> anyhow::Result<FrequencyResponseConfig> {
    let omegas = parse_omega(&args.omega)?;
    let nyquist = nyquist_rad_per_s(&resolved.scenario);
    let top = omegas.iter().copied().fold(0.0, f64::max);
    if top >= nyquist {
        return Err(bad(format!(
            "--omega {}: its largest frequency, {} rad/s, is not below the Nyquist frequency \
             of the controller's \
             sample, pi / run.sample_time = {} rad/s (run.sample_time = {} s): the sampled \
             controller cannot follow such a reference",
            args.omega,
            Number(top),
            sig(nyquist, 4),
            Number(resolved.scenario.run.sample_time)
        )));
    }
    let amplitude = args
        .amplitude
        .or_else(|| scenario_amplitude(resolved))
        .unwrap_or(2000.0);
    for (flag, v) in [
        ("--amplitude", amplitude),
        ("--settle-time", args.settle_time),
        ("--fit-time", args.fit_time),
    ] {
        if !(v.is_finite() && v > 0.0) {
            return Err(bad(format!(
                "{flag} {}: must be a finite number > 0",
                Number(v)
            )));
        }
    }
    // The force the cylinder can exert both ways between the supply and tank pressures.
    let sensed = resolved.build()?.plant().sense();
    let c = &resolved.scenario.cylinder;
    let (ps, pt) = (sensed.supply_pressure, sensed.tank_pressure);
    let reach = (ps * c.area_a() - pt * c.area_b()).min(ps * c.area_b() - pt * c.area_a());
    if amplitude > reach {
        return Err(bad(format!(
            "--amplitude {}: the force reference must stay within what the cylinder can exert \
             both ways between the supply and tank pressures, {} N",
            Number(amplitude),
            sig(reach, 4)
        )));
    }
    Ok(FrequencyResponseConfig {
        amplitude,
        omegas,
        settle_time: args.settle_time,
        fit_time: args.fit_time,
        bisection_steps: args.bisection_steps,
        ..FrequencyResponseConfig::default()
    })
}

/// Runs `dh bode`.
pub fn run(args: BodeArgs, ui: &Ui) -> anyhow::Result<()> {
    let sets = args.overrides.assignments()?;
    let resolved = Resolved::load(&args.scenario, &sets)?;
    let config = config_of(&args, &resolved)?;
    config
        .validate()
        .map_err(|e| dh_error("frequency response settings", e))?;
    config.check_work(&resolved.scenario).map_err(|e| {
        dh_error(
            "frequency response settings (--omega, --settle-time, --fit-time, --bisection-steps)",
            e,
        )
    })?;
    let out = OutputDir::begin(&args.out)?;
    let bar = ui.bar(config.omegas.len() as u64, "frequencies");
    let done = bode(resolved, config, ui, &bar);
    bar.finish_and_clear();
    let done = done?;
    out.finish(&done.outputs()?, ui, done.table())?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn omega_grids() {
        let w = parse_omega("10:1000:3").unwrap();
        assert_eq!(w.len(), 3);
        assert!((w[1] - 100.0).abs() < 1e-9);
        assert_eq!(parse_omega("5:5:1").unwrap(), vec![5.0]);
        for bad in [
            "10:1000",
            "0:10:3",
            "10:5:3",
            "10:100:0",
            "a:100:3",
            "10:100:2.5",
            "nan:1:2",
            "10:600:1",
        ] {
            assert!(parse_omega(bad).is_err(), "{bad}");
        }
    }
}
