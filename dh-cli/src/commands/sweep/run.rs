//! Running a planned sweep on the worker pool, and the finished sweep's summary.

use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::Instant;

use rayon::prelude::*;
use serde::Serialize;
use toml::Value;

use dh_core::faults::FaultReport;
use dh_core::trace::{number, Discard};
use dh_core::{Metrics, Simulation};

use crate::commands::simulate::{simulate_built, RunInfo};
use crate::commands::sweep_plot::DEFAULT_METRIC;
use crate::error::{catch_panic, RunPanics};
use crate::keys::{is_finite, Assignment};
use crate::scenario::{Resolved, Source};
use crate::timing::Unobserved;
use crate::ui::{count, counted, sig, Ui};

use super::plan::with_grid;
use super::{json_value, Sweep, SweepPlan, Vary};

/// Runs every run of `plan` on the worker pool of `ui` (in parallel, with a progress bar of
/// runs done, failures and ETA): what `dh sweep` computes before it writes its files
/// ([`Sweep::outputs`]). A run that fails, while running or (a Monte Carlo sample) while
/// validating, is recorded with its error ([`Sweep::failures`]). The plot is of the
/// default metric; set [`Sweep::metric`] for another.
pub fn sweep(plan: SweepPlan, ui: &Ui) -> anyhow::Result<Sweep> {
    let SweepPlan {
        source,
        base,
        spec,
        sets,
        grid,
        total,
        id,
        runs: planned,
    } = plan;
    let (vary, random, seed) = (&spec.vary, &spec.random, spec.seed);
    let pool = ui.pool()?;
    let bar = ui.bar(planned.len() as u64, "runs");
    let failed = AtomicUsize::new(0);
    let panics = RunPanics::new();
    let t0 = Instant::now();
    let runs: Vec<SweepRun> = pool.install(|| {
        planned
            .into_par_iter()
            .map(|p| {
                let mut values = serde_json::Map::new();
                let mut columns = Vec::with_capacity(vary.len() + random.len());
                for (v, &i) in vary.iter().zip(&grid[p.combo]) {
                    values.insert(v.key.clone(), json_value(&v.values[i]));
                    columns.push(v.raw[i].clone());
                }
                let mut sampled = Vec::with_capacity(random.len());
                if let (Some(s), Some(seed)) = (p.sample, seed) {
                    for r in random {
                        let x = r.sample(seed, s as u64);
                        values.insert(r.key.clone(), serde_json::Value::from(x));
                        columns.push(number::format(x));
                        sampled.push(Assignment {
                            key: r.key.clone(),
                            raw: number::format(x),
                            value: Value::Float(x),
                        });
                    }
                }
                let done = catch_panic(&panics, || {
                    // Built once: the build that validates the run is the one that runs.
                    let (resolved, sim) =
                        resolve_run(&source, &sets, vary, &grid[p.combo], sampled)?;
                    simulate_built(resolved, sim, &mut Unobserved, &mut Discard)
                });
                let out = match done {
                    Ok(done) => SweepRun {
                        index: p.index,
                        sample: p.sample,
                        values,
                        metrics: Some(done.result.metrics),
                        run: Some(done.run),
                        faults: (!done.faults.is_empty()).then_some(done.faults),
                        error: None,
                        columns,
                    },
                    Err(e) => {
                        let n = failed.fetch_add(1, Ordering::Relaxed) + 1;
                        bar.set_message(format!("runs, {} failed", count(n)));
                        SweepRun {
                            index: p.index,
                            sample: p.sample,
                            values,
                            metrics: None,
                            run: None,
                            faults: None,
                            error: Some(format!("{e:#}")),
                            columns,
                        }
                    }
                };
                bar.inc(1);
                out
            })
            .collect()
    });
    bar.finish_and_clear();
    Ok(Sweep {
        name: base.name,
        spec,
        sets,
        total,
        id,
        metric: DEFAULT_METRIC.to_owned(),
        runs,
        jobs: ui.jobs,
        wall_s: t0.elapsed().as_secs_f64(),
        panicked: panics.count(),
    })
}

/// One run of a sweep.
#[derive(Debug, Clone, Serialize)]
pub struct SweepRun {
    /// Index of the run in the whole sweep (0-based; grid combination times samples plus
    /// sample).
    pub index: usize,
    /// The sample index of a Monte Carlo run (absent without samples).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub sample: Option<usize>,
    /// The varied keys and their values in this run.
    pub values: serde_json::Map<String, serde_json::Value>,
    /// The metrics, `null` if the run failed.
    pub metrics: Option<Metrics>,
    /// Simulated and wall time, `null` if the run failed.
    pub run: Option<RunInfo>,
    /// The run's valve faults and their handling, as `summary.json` of `dh simulate` has
    /// them (when each fault changed the flow, what the identifier found and when); left
    /// out when the run's scenario has no faults and leaves `fault_handling` at its
    /// defaults (and when the run failed), so sweeps without faults keep their files.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub faults: Option<FaultReport>,
    /// Why the run failed, `null` if it did not.
    pub error: Option<String>,
    /// The varied values as written in `sweep.csv`: the grid keys', then the random keys'.
    #[serde(skip)]
    pub columns: Vec<String>,
}

/// The scenario of a run: `sets`, the grid values and the sampled values (Monte Carlo),
/// validated, and the simulation the validation built (to run); a sampled value that is not
/// finite, or values that do not validate together, are the run's error.
fn resolve_run(
    src: &Source,
    sets: &[Assignment],
    vary: &[Vary],
    idx: &[usize],
    sampled: Vec<Assignment>,
) -> anyhow::Result<(Resolved, Simulation)> {
    if let Some(a) = sampled.iter().find(|a| !is_finite(&a.value)) {
        anyhow::bail!("the sampled value of {} is not finite", a.key);
    }
    let mut all = with_grid(sets, vary, idx);
    all.extend(sampled);
    Resolved::from_source_built(src, &all)
}

impl Sweep {
    /// The human summary: one line per run of a grid; the metric's spread for Monte Carlo.
    pub fn table(&self) -> String {
        let mut s = format!(
            "sweep of {}: {} on {} in {} s",
            self.name,
            counted(self.runs.len(), "run", "runs"),
            crate::ui::threads(self.jobs),
            sig(self.wall_s, 3)
        );
        if let Some(sh) = self.spec.shard {
            s.push_str(&format!(
                " (shard {sh} of sweep {}, {} in all)",
                self.id,
                counted(self.total, "run", "runs")
            ));
        }
        s.push('\n');
        if self.spec.random.is_empty() {
            s.push_str(&grid_table(&self.spec.vary, &self.metric, &self.runs));
        } else {
            s.push_str(&spread(
                self.spec.samples.unwrap_or(0),
                self.spec.seed.unwrap_or(0),
                &self.metric,
                &self.runs,
            ));
        }
        s.trim_end().to_owned()
    }

    /// The runs that failed.
    pub fn failures(&self) -> impl Iterator<Item = &SweepRun> {
        self.runs.iter().filter(|r| r.error.is_some())
    }
}

/// The metrics the grid table always shows.
const GRID_COLUMNS: [&str; 3] = [
    "max_position_error_m",
    "performance_index_s",
    "valve_switches",
];

fn grid_table(vary: &[Vary], metric: &str, runs: &[SweepRun]) -> String {
    // `--metric`, when it is not one of the columns already there, gets one of its own.
    let extra = (!GRID_COLUMNS.contains(&metric)).then_some(metric);
    let widths: Vec<usize> = vary
        .iter()
        .map(|v| {
            v.key
                .len()
                .max(v.raw.iter().map(String::len).max().unwrap_or(0))
        })
        .collect();
    let mut s = "  ".to_owned();
    for (v, w) in vary.iter().zip(&widths) {
        s.push_str(&format!("{:<w$}  ", v.key));
    }
    s.push_str("max error (mm)  perf. index (s)  switches");
    if let Some(m) = extra {
        s.push_str(&format!("  {m}"));
    }
    s.push('\n');
    for r in runs {
        s.push_str("  ");
        for (c, w) in r.columns.iter().zip(&widths) {
            s.push_str(&format!("{c:<w$}  "));
        }
        match &r.metrics {
            Some(m) => {
                s.push_str(&format!(
                    "{:<14}  {:<15}  {:<8}",
                    m.max_position_error_m
                        .map_or("-".to_owned(), |e| sig(e * 1e3, 3)),
                    m.performance_index_s.map_or("-".to_owned(), |p| sig(p, 3)),
                    m.total_switches()
                ));
                if let Some(k) = extra {
                    let v = metric_value(k, r).map_or("-".to_owned(), |x| sig(x, 4));
                    s.push_str(&format!("  {v}"));
                }
                s.truncate(s.trim_end().len());
                s.push('\n');
            }
            None => s.push_str("failed\n"),
        }
    }
    s
}

/// The value of `metric` (a `--metric` name, SI as its key says) in run `r`; `None` if the
/// run failed or has no finite value of it.
fn metric_value(metric: &str, r: &SweepRun) -> Option<f64> {
    // Every metric is a column of sweep.csv (a test keeps them alike), empty if it failed.
    super::files::column_value(metric, r).filter(|x| x.is_finite())
}

/// The Monte Carlo summary: samples, seed, failures and the metric's quantiles (SI units).
fn spread(samples: usize, seed: u64, metric: &str, runs: &[SweepRun]) -> String {
    let mut v: Vec<f64> = runs
        .iter()
        .filter_map(|r| metric_value(metric, r))
        .collect();
    v.sort_by(f64::total_cmp);
    let failed = runs.iter().filter(|r| r.error.is_some()).count();
    let mut s = format!(
        "  {} per grid combination, seed {seed}; {} failed\n",
        counted(samples, "sample", "samples"),
        count(failed)
    );
    if v.is_empty() {
        s.push_str(&format!("  {metric}: no run has it\n"));
        return s;
    }
    // Interpolated between the sorted values: the median of an even count is the mean of
    // the middle two (it was the upper one).
    let q = |p: f64| crate::stats::quantile(&v, p).unwrap_or(f64::NAN);
    // Counts (the switches) as whole numbers, not `336.0`; a quantile between two counts
    // keeps its fraction.
    let text = |x: f64| {
        if x.fract() == 0.0 && x.abs() < 1e15 {
            format!("{x:.0}")
        } else {
            sig(x, 4)
        }
    };
    s.push_str(&format!(
        "  {metric} over {}: min {}, 5 % {}, median {}, 95 % {}, max {}\n",
        counted(v.len(), "run", "runs"),
        text(q(0.0)),
        text(q(0.05)),
        text(q(0.5)),
        text(q(0.95)),
        text(q(1.0))
    ));
    s
}
