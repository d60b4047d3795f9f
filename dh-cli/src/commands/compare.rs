//! `dh compare`: two or more scenarios side by side: their metrics, their plug-ins'
//! diagnostics and the time the force controller takes per control sample.
//!
//! The variants run one at a time, in this process and thread, never in parallel, so that
//! they do not compete for the cores they are timed on. Every run times its steps with a
//! [`StepTimer`] ([`crate::timing`]: a monotonic clock read just before and just after each
//! force-controller step, into a buffer allocated before the run).
//!
//! ```
//! use dh_cli::commands::compare::{compare, variants};
//!
//! let sets = dh_cli::scenario::parse_sets(&["run.duration=0.05"]).unwrap();
//! let v = variants(&["binary-4x4-ncand", "binary-4x4-exhaustive"], &sets).unwrap();
//! let c = compare(v).unwrap();
//! assert_eq!(c.variants.len(), 2);
//! // 0.05 s at the paper's 4 ms sample time: 13 control samples (t = 0 included).
//! assert_eq!(c.variants[0].step_times.samples, 13);
//! assert!(c.variants[1].step_times.median_us > 0.0);
//! ```

use std::time::Instant;

use serde::Serialize;

use dh_core::{Metrics, Simulation};

use crate::cli::CompareArgs;
use crate::diagnostics::Report;
use crate::error::{bad, InputError};
use crate::keys::Assignment;
use crate::output::Outputs;
use crate::plot::{Figure, Legend, Panel, Series};
use crate::scenario::Resolved;
use crate::ui::{sig, Ui};

use super::simulate::{simulate_built, RunInfo, Simulated};
pub use crate::timing::{control_samples, StepTimer, StepTimes, PREEMPTED_NOTE};

/// One scenario to compare.
#[derive(Debug, Clone)]
pub struct Variant {
    /// How it was given: the built-in name or the path.
    pub source: String,
    /// The scenario, overrides applied, validated; its `name` names the variant.
    pub resolved: Resolved,
    /// The simulation the validation built, not run: [`compare`] runs it (`None`: it
    /// builds `resolved` when it comes to it). Every variant is built before the first
    /// runs, so that a bad one is refused before any run; each is built once.
    pub built: Option<Simulation>,
}

/// Loads and validates every scenario of `sources` (built-in names or paths) with `sets`
/// applied to each. Bad input, before anything runs: fewer than two scenarios, a scenario
/// that does not load, or two that share a name (a variant is named by its scenario's
/// `name`, else the built-in name or file stem).
pub fn variants<S: AsRef<str>>(sources: &[S], sets: &[Assignment]) -> anyhow::Result<Vec<Variant>> {
    if sources.len() < 2 {
        return Err(bad(format!(
            "dh compare needs at least 2 scenarios to compare, got {}{}",
            sources.len(),
            sources
                .first()
                .map(|s| format!(" (`{}`)", s.as_ref()))
                .unwrap_or_default()
        )));
    }
    let mut out: Vec<Variant> = Vec::with_capacity(sources.len());
    for source in sources {
        let source = source.as_ref();
        let (resolved, sim) = Resolved::load_built(source, sets).map_err(|e| {
            match e.downcast_ref::<InputError>() {
                // Which variant it is, where the same `--set` suits the others.
                Some(InputError(m)) if !sets.is_empty() && sources.len() > 1 => {
                    bad(format!("variant `{source}`: {m}"))
                }
                _ => e,
            }
        })?;
        if let Some(other) = out.iter().find(|v| v.resolved.name == resolved.name) {
            let how = if other.source == source {
                format!("`{source}` is given twice")
            } else {
                format!(
                    "`{}` and `{source}` are both named `{}`",
                    other.source, resolved.name
                )
            };
            return Err(bad(format!(
                "dh compare: {how}; each variant is named by its scenario's `name` and the \
                 names must differ (edit the `name` in a copy of one file)"
            )));
        }
        out.push(Variant {
            source: source.to_owned(),
            resolved,
            built: Some(sim),
        });
    }
    Ok(out)
}

/// One variant's run.
#[derive(Debug, Clone)]
pub struct Compared {
    /// How it was given: the built-in name or the path.
    pub source: String,
    /// The run: scenario, trace, metrics, diagnostics, timing.
    pub simulated: Simulated,
    /// The force controller's step times.
    pub step_times: StepTimes,
}

/// A finished comparison.
#[derive(Debug, Clone)]
pub struct Comparison {
    /// The variants, in the order given.
    pub variants: Vec<Compared>,
    /// Wall-clock time of all runs (s).
    pub wall_s: f64,
}

/// Runs every variant, one after another in this thread, timing each force-controller
/// step: what `dh compare` computes before it writes its files ([`Comparison::outputs`]).
/// A run that fails (a diverging simulation) fails the comparison, naming the scenario.
pub fn compare(variants: Vec<Variant>) -> anyhow::Result<Comparison> {
    let t0 = Instant::now();
    let mut out = Vec::with_capacity(variants.len());
    for v in variants {
        // The trace is not wanted: only the metrics and the step times (every run times
        // its steps).
        let sim = match v.built {
            Some(sim) => sim,
            None => v.resolved.build()?,
        };
        let simulated = simulate_built(
            v.resolved,
            sim,
            &mut crate::timing::Unobserved,
            &mut dh_core::trace::Discard,
        )?;
        out.push(Compared {
            source: v.source,
            step_times: simulated.step_times,
            simulated,
        });
    }
    Ok(Comparison {
        variants: out,
        wall_s: t0.elapsed().as_secs_f64(),
    })
}

/// One variant in `compare.json`.
#[derive(Debug, Clone, Serialize)]
pub struct VariantResult<'a> {
    /// The scenario's name.
    pub name: &'a str,
    /// The built-in name or the path it was given as.
    pub source: &'a str,
    /// The metrics, as in `summary.json`.
    pub metrics: &'a Metrics,
    /// The force controller's step times (us).
    pub step_time_us: StepTimes,
    /// What each plug-in reported, as in `summary.json`.
    pub diagnostics: Report,
    /// Simulated and wall-clock time of the run.
    pub run: RunInfo,
}

/// The content of `compare.json`.
#[derive(Debug, Clone, Serialize)]
pub struct CompareFile<'a> {
    /// The variants, in the order given.
    pub variants: Vec<VariantResult<'a>>,
    /// The `--set` overrides applied to every variant.
    pub overrides: Vec<String>,
    /// How the variants ran: `sequential` (one at a time, in one thread).
    pub execution: &'static str,
    /// Whether this `dh` is a debug build (its step times are not representative).
    pub debug_build: bool,
    /// Wall-clock time of all runs (s).
    pub wall_s: f64,
}

impl Comparison {
    /// The content of `compare.json`.
    pub fn file(&self) -> CompareFile<'_> {
        CompareFile {
            variants: self
                .variants
                .iter()
                .map(|c| VariantResult {
                    name: &c.simulated.resolved.name,
                    source: &c.source,
                    metrics: &c.simulated.result.metrics,
                    step_time_us: c.step_times,
                    diagnostics: c.simulated.diagnostics_report(),
                    run: c.simulated.run,
                })
                .collect(),
            overrides: self
                .variants
                .first()
                .map(|c| {
                    c.simulated
                        .resolved
                        .sets
                        .iter()
                        .map(|s| s.display())
                        .collect()
                })
                .unwrap_or_default(),
            execution: "sequential",
            debug_build: cfg!(debug_assertions),
            wall_s: self.wall_s,
        }
    }

    /// `compare.json` and (with `plots`) `compare.svg`.
    pub fn outputs(&self, plots: bool) -> anyhow::Result<Outputs> {
        let mut o = Outputs::new();
        o.add_json("compare.json", &self.file())?;
        if plots {
            o.add("compare.svg", self.figure().to_svg()?);
        }
        Ok(o)
    }

    /// The chart: the step times (median, p99, max) of each variant, then its max position
    /// error (its max force error if no variant tracks a position).
    pub fn figure(&self) -> Figure {
        let names: Vec<String> = self
            .variants
            .iter()
            .map(|c| c.simulated.resolved.name.clone())
            .collect();
        let at = |i: usize, offset: f64| i as f64 + offset;
        let stat = |label: &str, k: usize, offset: f64, f: fn(&StepTimes) -> f64| {
            let pts = self
                .variants
                .iter()
                .enumerate()
                .map(|(i, c)| (at(i, offset), f(&c.step_times)))
                .collect();
            Series::line(label, pts, k).bars(0.26)
        };
        let times = Panel {
            title: "force controller: time per control sample".into(),
            x_label: "variant".into(),
            y_label: "step time (us)".into(),
            series: vec![
                stat("median", 0, -0.28, |t| t.median_us),
                stat("p99", 1, 0.0, |t| t.p99_us),
                stat("max", 3, 0.28, |t| t.max_us),
            ],
            categories: names.clone(),
            legend: Legend::UpperLeft,
            ..Panel::default()
        };
        let tracking = self
            .variants
            .iter()
            .any(|c| c.simulated.result.metrics.max_position_error_m.is_some());
        let error_pts: Vec<(f64, f64)> = self
            .variants
            .iter()
            .enumerate()
            .filter_map(|(i, c)| {
                let m = &c.simulated.result.metrics;
                let v = if tracking {
                    m.max_position_error_m.map(|e| e * 1e3)
                } else {
                    Some(m.max_force_error_n * 1e-3)
                };
                v.map(|v| (at(i, 0.0), v))
            })
            .collect();
        let (title, y_label) = if tracking {
            ("max position error", "error (mm)")
        } else {
            ("max force error", "error (kN)")
        };
        let errors = Panel {
            title: title.into(),
            x_label: "variant".into(),
            y_label: y_label.into(),
            series: vec![Series::line("", error_pts, 2).bars(0.5)],
            categories: names,
            ..Panel::default()
        };
        Figure::stacked(vec![times, errors], 380)
    }

    /// The human summary: one line per variant.
    pub fn table(&self) -> String {
        let head = [
            "name",
            "max error (mm)",
            "max force error (N)",
            "switches",
            "max sw. freq. (Hz)",
            "supply (kJ)",
            "step median (us)",
            "p99 (us)",
            "max (us)",
        ];
        let rows: Vec<[String; 9]> = self
            .variants
            .iter()
            .map(|c| {
                let m = &c.simulated.result.metrics;
                let t = &c.step_times;
                [
                    c.simulated.resolved.name.clone(),
                    m.max_position_error_m
                        .map_or("-".to_owned(), |e| sig(e * 1e3, 3)),
                    sig(m.max_force_error_n, 3),
                    m.total_switches().to_string(),
                    sig(m.max_valve_switching_frequency_hz, 3),
                    m.energy
                        .as_ref()
                        .map_or("-".to_owned(), |e| sig(e.supply_j * 1e-3, 3)),
                    sig(t.median_us, 3),
                    sig(t.p99_us, 3),
                    sig(t.max_us, 3),
                ]
            })
            .collect();
        let widths: Vec<usize> = (0..head.len())
            .map(|k| {
                rows.iter()
                    .map(|r| r[k].chars().count())
                    .chain([head[k].len()])
                    .max()
                    .unwrap_or(0)
            })
            .collect();
        let line = |cells: Vec<&str>| {
            let mut s = String::from(" ");
            for (c, w) in cells.iter().zip(&widths) {
                s.push_str(&format!(" {c:<w$} "));
            }
            s.trim_end().to_owned()
        };
        let mut out = format!(
            "compare: {} variants, one at a time, in {} s{}\n",
            self.variants.len(),
            sig(self.wall_s, 3),
            if cfg!(debug_assertions) {
                " (a debug build: time a release build)"
            } else {
                ""
            }
        );
        out.push_str(&line(head.to_vec()));
        for r in &rows {
            out.push('\n');
            out.push_str(&line(r.iter().map(String::as_str).collect()));
        }
        for c in self.variants.iter().filter(|c| c.step_times.preempted()) {
            out.push_str(&format!(
                "\nnote: {}: max {} us is over 10 x its p99 ({} us) and over 1 ms: {PREEMPTED_NOTE}",
                c.simulated.resolved.name,
                sig(c.step_times.max_us, 3),
                sig(c.step_times.p99_us, 3)
            ));
        }
        out
    }
}

/// Runs `dh compare`.
pub fn run(args: CompareArgs, ui: &Ui) -> anyhow::Result<()> {
    let sets = args.overrides.assignments()?;
    let variants = variants(&args.scenarios, &sets)?;
    let out = crate::output_dir::OutputDir::begin(&args.out)?;
    let done = compare(variants)?;
    out.finish(&done.outputs(!args.no_plots)?, ui, done.table())?;
    for v in &done.variants {
        if let Some(w) = v.simulated.real_time_warning() {
            crate::ui::eprint_line(&w);
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_median_step_longer_than_the_sample_time_is_warned_of() {
        let sets = crate::scenario::parse_sets(&["run.duration=0.02"]).unwrap();
        let v = variants(&["binary-4x4-ncand", "paper-250kg"], &sets).unwrap();
        let mut c = compare(v).unwrap();
        let s = &mut c.variants[0].simulated;
        // 4 ms sample time: a median of 3.9 ms keeps up, one of 4.1 ms does not.
        s.step_times = StepTimes::of(&[3_900_000; 5]);
        assert_eq!(s.real_time_warning(), None);
        s.step_times = StepTimes::of(&[4_100_000; 5]);
        let w = s.real_time_warning().unwrap();
        for needle in ["binary-4x4-ncand", "4.10 ms", "run.sample_time (4.00 ms)"] {
            assert!(w.contains(needle), "{needle} in {w}");
        }
        assert!(w.contains("median step"), "{w}");
        assert_eq!(s.preempted_note(), None);
        // A median that keeps up with a tail that does not: 98 steps of 3 ms and 2 of
        // 400 ms put the p99 (nearest rank 99) at 400 ms, as an exhaustive search on an
        // unequal layout measured (median 2.97 ms, p99 394 ms).
        let mut ns = vec![3_000_000u64; 98];
        ns.extend([400_000_000; 2]);
        s.step_times = StepTimes::of(&ns);
        let w = s.real_time_warning().unwrap();
        for needle in [
            "binary-4x4-ncand",
            "p99 step (400 ms)",
            "run.sample_time (4.00 ms)",
            "its median (3.00 ms)",
            "at least 1 % of the steps",
        ] {
            assert!(w.contains(needle), "{needle} in {w}");
        }
        // One such step in 100 leaves the p99 at 3 ms: no warning, the preemption note's.
        ns[98] = 3_000_000;
        s.step_times = StepTimes::of(&ns);
        assert_eq!(s.step_times.p99_us, 3000.0);
        assert_eq!(s.real_time_warning(), None);
        assert!(s.preempted_note().is_some());
        // One 8-ms step among 300 of 10 us: dh simulate says what it probably is.
        let mut ns = vec![10_000u64; 300];
        ns.push(8_000_000);
        s.step_times = StepTimes::of(&ns);
        let n = s.preempted_note().unwrap();
        for needle in [
            "binary-4x4-ncand",
            "(8.00 ms)",
            "p99 (10.0 us)",
            PREEMPTED_NOTE,
        ] {
            assert!(n.contains(needle), "{needle} in {n}");
        }
        // Every run is timed: one step per control sample, t = 0 included.
        assert_eq!(c.variants[1].simulated.step_times.samples, 6);
        let summary = serde_json::to_value(c.variants[1].simulated.summary()).unwrap();
        assert_eq!(summary["step_time_us"]["samples"], 6);
    }

    #[test]
    fn a_lone_long_step_is_called_preemption() {
        // 300 steps of 10 us and one of 8 ms (a scheduler slice): p99 stays 10 us.
        let mut ns = vec![10_000u64; 300];
        ns.push(8_000_000);
        assert!(StepTimes::of(&ns).preempted());
        // A slow controller whose every step is long is not.
        assert!(!StepTimes::of(&[8_000_000; 300]).preempted());
        // Nor a max of 500 us, above 10 x p99 but under a millisecond.
        ns[300] = 500_000;
        assert!(!StepTimes::of(&ns).preempted());
    }

    #[test]
    fn step_time_statistics() {
        let t = StepTimes::of(&[5_000, 1_000, 3_000]);
        assert_eq!(
            (t.median_us, t.p99_us, t.max_us, t.samples),
            (3.0, 5.0, 5.0, 3)
        );
        assert_eq!(StepTimes::of(&[1_000, 2_000]).median_us, 1.5);
        // 200 samples: the 99th percentile is the 198th smallest.
        let many: Vec<u64> = (1..=200).map(|i| i * 1_000).collect();
        let t = StepTimes::of(&many);
        assert_eq!((t.p99_us, t.max_us), (198.0, 200.0));
        let none = StepTimes::of(&[]);
        assert!(none.median_us.is_nan() && none.samples == 0);
        assert_eq!(
            serde_json::to_value(none).unwrap()["median"],
            serde_json::Value::Null
        );
    }

    #[test]
    fn fewer_than_two_and_duplicate_names_are_refused() {
        let e = variants(&["paper-250kg"], &[]).unwrap_err().to_string();
        assert!(e.contains("at least 2"), "{e}");
        let e = variants(&["paper-250kg", "paper-500kg", "paper-250kg"], &[])
            .unwrap_err()
            .to_string();
        assert!(e.contains("`paper-250kg` is given twice"), "{e}");
    }
}
