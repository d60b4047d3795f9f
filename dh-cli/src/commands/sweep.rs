//! `dh sweep`: a scenario over the full grid of varied values, in parallel.

use std::time::Instant;

use rayon::prelude::*;
use serde::Serialize;
use toml::Value;

use dh_core::trace::number;
use dh_core::Metrics;

use crate::cli::SweepArgs;
use crate::error::bad;
use crate::keys::{is_finite, parse_key, parse_value, Assignment};
use crate::output::{csv_header, Outputs};
use crate::plot::{Figure, Panel, Series};
use crate::scenario::{Resolved, Source};
use crate::ui::{sig, Ui};

use super::simulate::{simulate, RunInfo};

/// The most runs one sweep may have.
pub const MAX_RUNS: usize = 100_000;

/// One varied key and its values.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Vary {
    /// The dotted key.
    pub key: String,
    /// The values, as TOML values.
    #[serde(serialize_with = "serialize_values")]
    pub values: Vec<Value>,
    /// The values as written (for the CSV).
    #[serde(skip)]
    pub raw: Vec<String>,
}

fn serialize_values<S: serde::Serializer>(v: &[Value], s: S) -> Result<S::Ok, S::Error> {
    s.collect_seq(v.iter().map(json_value))
}

/// A TOML value as JSON.
pub fn json_value(v: &Value) -> serde_json::Value {
    serde_json::to_value(v).unwrap_or(serde_json::Value::Null)
}

impl Vary {
    /// Parses `KEY=V1,V2,...` or `KEY=START:STOP:N`.
    pub fn parse(text: &str) -> anyhow::Result<Self> {
        let Some((key, list)) = text.split_once('=') else {
            return Err(bad(format!(
                "--vary `{text}`: expected KEY=V1,V2,... or KEY=START:STOP:N"
            )));
        };
        let (key, list) = (key.trim(), list.trim());
        parse_key(key).map_err(|e| bad(format!("--vary `{text}`: {e}")))?;
        let raw: Vec<String> = if list.matches(':').count() == 2 && !list.contains(',') {
            let p: Vec<&str> = list.split(':').collect();
            let err = |why: &str| bad(format!("--vary {key}={list}: {why} (START:STOP:N)"));
            let a: f64 = p[0]
                .trim()
                .parse()
                .map_err(|_| err("START is not a number"))?;
            let b: f64 = p[1]
                .trim()
                .parse()
                .map_err(|_| err("STOP is not a number"))?;
            let n: usize = p[2]
                .trim()
                .parse()
                .map_err(|_| err("N is not a whole number"))?;
            if !(a.is_finite() && b.is_finite()) {
                return Err(err("START and STOP must be finite"));
            }
            if n == 0 {
                return Err(err("N must be at least 1"));
            }
            // Refused before the values are built: a range alone may not exceed the cap on
            // the runs of the whole sweep.
            if n > MAX_RUNS {
                return Err(err(&format!(
                    "N = {n} is more than the {MAX_RUNS} runs a sweep may have"
                )));
            }
            (0..n)
                .map(|i| {
                    // Exact values: the ends are START and STOP as given, the points
                    // between them unrounded (1e-10:4e-10:4 is 1e-10, 2e-10, 3e-10, 4e-10).
                    let x = if n == 1 || i == 0 {
                        a
                    } else if i == n - 1 {
                        b
                    } else {
                        a + (b - a) * i as f64 / (n - 1) as f64
                    };
                    // Whole numbers as integers (counts), others in their shortest exact text.
                    if x.fract() == 0.0 && x.abs() < 1e15 {
                        format!("{}", x as i64)
                    } else {
                        format!("{x}")
                    }
                })
                .collect()
        } else {
            list.split(',').map(|s| s.trim().to_owned()).collect()
        };
        if raw.iter().any(String::is_empty) {
            return Err(bad(format!("--vary {key}={list}: an empty value")));
        }
        let values: Vec<Value> = raw.iter().map(|r| parse_value(r)).collect();
        if let Some(i) = values.iter().position(|v| !is_finite(v)) {
            return Err(bad(format!(
                "--vary {key}={list}: `{}` is not a finite number",
                raw[i]
            )));
        }
        Ok(Self {
            key: key.to_owned(),
            values,
            raw,
        })
    }
}

/// Every combination of the values (the first key varies slowest), as indices.
pub fn grid(vary: &[Vary]) -> anyhow::Result<Vec<Vec<usize>>> {
    let count = vary
        .iter()
        .try_fold(1usize, |n, v| n.checked_mul(v.values.len()))
        .filter(|&n| n <= MAX_RUNS)
        .ok_or_else(|| bad(format!("the sweep would need more than {MAX_RUNS} runs")))?;
    let mut out = Vec::with_capacity(count);
    for mut i in 0..count {
        let mut idx = vec![0; vary.len()];
        for (k, v) in vary.iter().enumerate().rev() {
            idx[k] = i % v.values.len();
            i /= v.values.len();
        }
        out.push(idx);
    }
    Ok(out)
}

/// One run of a sweep.
#[derive(Debug, Clone, Serialize)]
pub struct SweepRun {
    /// Index of the run (0-based, grid order).
    pub index: usize,
    /// The varied keys and their values in this run.
    pub values: serde_json::Map<String, serde_json::Value>,
    /// The metrics, `null` if the run failed.
    pub metrics: Option<Metrics>,
    /// Simulated and wall time, `null` if the run failed.
    pub run: Option<RunInfo>,
    /// Why the run failed, `null` if it did not.
    pub error: Option<String>,
}

/// The content of `sweep.json`.
#[derive(Debug, Clone, Serialize)]
pub struct SweepFile<'a> {
    /// The scenario.
    pub scenario: &'a str,
    /// The varied keys and their values.
    pub vary: &'a [Vary],
    /// The overrides applied to every run.
    pub overrides: Vec<String>,
    /// Worker threads.
    pub jobs: usize,
    /// Wall-clock time of the whole sweep (s).
    pub wall_s: f64,
    /// The runs, in grid order.
    pub runs: &'a [SweepRun],
}

/// The columns of `sweep.csv` after the run index and the varied values: the metrics and
/// times of one run (empty if it failed) and why it failed (empty if it did not).
#[derive(Debug, Default, Serialize)]
struct SweepColumns<'a> {
    #[serde(serialize_with = "number::serialize_option")]
    max_position_error_m: Option<f64>,
    #[serde(serialize_with = "number::serialize_option")]
    rms_position_error_m: Option<f64>,
    #[serde(serialize_with = "number::serialize_option")]
    peak_velocity_m_per_s: Option<f64>,
    #[serde(serialize_with = "number::serialize_option")]
    reference_peak_velocity_m_per_s: Option<f64>,
    #[serde(serialize_with = "number::serialize_option")]
    performance_index_s: Option<f64>,
    #[serde(serialize_with = "number::serialize_option")]
    performance_index_simulated_peak_s: Option<f64>,
    #[serde(serialize_with = "number::serialize_option")]
    max_force_error_n: Option<f64>,
    valve_switches: Option<u64>,
    valve_switches_pa: Option<u64>,
    valve_switches_at: Option<u64>,
    valve_switches_pb: Option<u64>,
    valve_switches_bt: Option<u64>,
    #[serde(serialize_with = "number::serialize_option")]
    simulated_s: Option<f64>,
    #[serde(serialize_with = "number::serialize_option")]
    wall_s: Option<f64>,
    error: &'a str,
}

impl<'a> SweepColumns<'a> {
    fn of(r: &'a SweepRun) -> Self {
        let error = r.error.as_deref().unwrap_or("");
        let (Some(m), Some(run)) = (&r.metrics, &r.run) else {
            return Self {
                error,
                ..Self::default()
            };
        };
        let w = &m.valve_switches;
        Self {
            max_position_error_m: m.max_position_error_m,
            rms_position_error_m: m.rms_position_error_m,
            peak_velocity_m_per_s: Some(m.peak_velocity_m_per_s),
            reference_peak_velocity_m_per_s: m.reference_peak_velocity_m_per_s,
            performance_index_s: m.performance_index_s,
            performance_index_simulated_peak_s: m.performance_index_simulated_peak_s,
            max_force_error_n: Some(m.max_force_error_n),
            valve_switches: Some(m.total_switches()),
            valve_switches_pa: Some(w.pa),
            valve_switches_at: Some(w.at),
            valve_switches_pb: Some(w.pb),
            valve_switches_bt: Some(w.bt),
            simulated_s: Some(run.simulated_s),
            wall_s: Some(run.wall_s),
            error,
        }
    }
}

/// `sweep.csv`: the run index, one column per varied key (the value as written), then
/// [`SweepColumns`]. The varied keys are known only at run time, so the header is written
/// field by field: the keys, then the names of the derived columns.
fn sweep_csv(vary: &[Vary], runs: &[SweepRun], grid: &[Vec<usize>]) -> anyhow::Result<Vec<u8>> {
    let mut w = csv::WriterBuilder::new()
        .has_headers(false)
        .from_writer(Vec::new());
    w.write_field("run")?;
    for v in vary {
        w.write_field(&v.key)?;
    }
    w.write_record(&csv_header(&SweepColumns::default())?)?;
    for (r, idx) in runs.iter().zip(grid) {
        w.write_field(r.index.to_string())?;
        for (v, &i) in vary.iter().zip(idx) {
            w.write_field(&v.raw[i])?;
        }
        w.serialize(SweepColumns::of(r))?;
    }
    w.into_inner().map_err(|e| e.into_error().into())
}

/// A sweep made ready to run: every combination resolved and validated.
#[derive(Debug, Clone)]
pub struct SweepPlan {
    /// The scenario without the varied values (its name names the sweep).
    pub base: Resolved,
    /// The varied keys and their values.
    pub vary: Vec<Vary>,
    /// The overrides applied to every run.
    pub sets: Vec<Assignment>,
    /// The value indices of each run, in grid order ([`grid`]).
    pub grid: Vec<Vec<usize>>,
    /// Each run's scenario, in grid order.
    pub runs: Vec<Resolved>,
}

impl SweepPlan {
    /// Resolves and validates every combination of `vary` on the scenario `src` with
    /// `sets`: bad input (a key varied twice, a value that does not fit) is an error
    /// before anything runs.
    pub fn new(src: &Source, sets: &[Assignment], vary: Vec<Vary>) -> anyhow::Result<Self> {
        for (i, v) in vary.iter().enumerate() {
            if vary[..i].iter().any(|w| w.key == v.key) {
                return Err(bad(format!("--vary {}: the key is varied twice", v.key)));
            }
        }
        let base = Resolved::from_source(src, sets)?;
        let grid = grid(&vary)?;
        let mut runs = Vec::with_capacity(grid.len());
        for idx in &grid {
            let mut all = sets.to_vec();
            for (v, &i) in vary.iter().zip(idx) {
                all.push(Assignment {
                    key: v.key.clone(),
                    raw: v.raw[i].clone(),
                    value: v.values[i].clone(),
                });
            }
            let r = Resolved::from_source(src, &all).map_err(|e| {
                let combo: Vec<String> = vary
                    .iter()
                    .zip(idx)
                    .map(|(v, &i)| format!("{}={}", v.key, v.raw[i]))
                    .collect();
                e.context(format!("sweep run {}", combo.join(" ")))
            })?;
            runs.push(r);
        }
        Ok(Self {
            base,
            vary,
            sets: sets.to_vec(),
            grid,
            runs,
        })
    }
}

/// A finished sweep.
#[derive(Debug, Clone)]
pub struct Sweep {
    /// The scenario's name.
    pub name: String,
    /// The varied keys and their values.
    pub vary: Vec<Vary>,
    /// The overrides applied to every run.
    pub sets: Vec<Assignment>,
    /// The value indices of each run, in grid order.
    pub grid: Vec<Vec<usize>>,
    /// The runs, in grid order; a run that failed holds its error.
    pub runs: Vec<SweepRun>,
    /// Worker threads.
    pub jobs: usize,
    /// Wall-clock time of the whole sweep (s).
    pub wall_s: f64,
}

/// Runs every run of `plan` on the worker pool of `ui` (in parallel, with a progress bar):
/// what `dh sweep` computes before it writes its files ([`Sweep::outputs`]). A run that
/// fails while running is recorded with its error ([`Sweep::failures`]).
pub fn sweep(plan: SweepPlan, ui: &Ui) -> anyhow::Result<Sweep> {
    let SweepPlan {
        base,
        vary,
        sets,
        grid,
        runs: resolved,
    } = plan;
    let pool = ui.pool()?;
    let bar = ui.bar(grid.len() as u64, "runs");
    let t0 = Instant::now();
    let runs: Vec<SweepRun> = pool.install(|| {
        resolved
            .into_par_iter()
            .enumerate()
            .map(|(index, r)| {
                let values = vary
                    .iter()
                    .zip(&grid[index])
                    .map(|(v, &i)| (v.key.clone(), json_value(&v.values[i])))
                    .collect();
                let out = match simulate(r) {
                    Ok(done) => SweepRun {
                        index,
                        values,
                        metrics: Some(done.result.metrics),
                        run: Some(done.run),
                        error: None,
                    },
                    Err(e) => SweepRun {
                        index,
                        values,
                        metrics: None,
                        run: None,
                        error: Some(format!("{e:#}")),
                    },
                };
                bar.inc(1);
                out
            })
            .collect()
    });
    bar.finish_and_clear();
    Ok(Sweep {
        name: base.name,
        vary,
        sets,
        grid,
        runs,
        jobs: ui.jobs,
        wall_s: t0.elapsed().as_secs_f64(),
    })
}

impl Sweep {
    /// `sweep.csv`, `sweep.json` and (if the first varied key is numeric) `sweep.svg`.
    pub fn outputs(&self) -> anyhow::Result<Outputs> {
        let mut outputs = Outputs::new();
        outputs.add("sweep.csv", sweep_csv(&self.vary, &self.runs, &self.grid)?);
        outputs.add_json(
            "sweep.json",
            &SweepFile {
                scenario: &self.name,
                vary: &self.vary,
                overrides: self.sets.iter().map(|s| s.display()).collect(),
                jobs: self.jobs,
                wall_s: self.wall_s,
                runs: &self.runs,
            },
        )?;
        if let Some(fig) = sweep_figure(&self.name, &self.vary, &self.runs, &self.grid) {
            outputs.add("sweep.svg", fig.to_svg()?);
        }
        Ok(outputs)
    }

    /// The human summary: one line per run.
    pub fn table(&self) -> String {
        table(
            &self.name,
            &self.vary,
            &self.runs,
            &self.grid,
            self.wall_s,
            self.jobs,
        )
    }

    /// The runs that failed while running.
    pub fn failures(&self) -> impl Iterator<Item = &SweepRun> {
        self.runs.iter().filter(|r| r.error.is_some())
    }
}

/// Runs `dh sweep`.
pub fn run(args: SweepArgs, ui: &Ui) -> anyhow::Result<()> {
    let sets = args.overrides.assignments()?;
    let vary: Vec<Vary> = args
        .vary
        .iter()
        .map(|v| Vary::parse(v))
        .collect::<anyhow::Result<_>>()?;
    let src = Source::load(&args.scenario)?;
    let plan = SweepPlan::new(&src, &sets, vary)?;
    let done = sweep(plan, ui)?;
    done.outputs()?
        .write_and_report(&args.out, ui, done.table())?;
    let failed = done.failures().count();
    if failed > 0 {
        let first = done
            .failures()
            .find_map(|r| r.error.clone())
            .unwrap_or_default();
        anyhow::bail!(
            "{failed} of {} runs failed (see the error column of sweep.csv); the first: {first}",
            done.runs.len()
        );
    }
    Ok(())
}

fn table(
    name: &str,
    vary: &[Vary],
    runs: &[SweepRun],
    grid: &[Vec<usize>],
    wall_s: f64,
    jobs: usize,
) -> String {
    let mut s = format!(
        "sweep of {name}: {} runs on {jobs} threads in {} s\n",
        runs.len(),
        sig(wall_s, 3)
    );
    let widths: Vec<usize> = vary
        .iter()
        .map(|v| {
            v.key
                .len()
                .max(v.raw.iter().map(String::len).max().unwrap_or(0))
        })
        .collect();
    s.push_str("  ");
    for (v, w) in vary.iter().zip(&widths) {
        s.push_str(&format!("{:<w$}  ", v.key));
    }
    s.push_str("max error (mm)  perf. index (s)  switches\n");
    for (r, idx) in runs.iter().zip(grid) {
        s.push_str("  ");
        for ((v, &i), w) in vary.iter().zip(idx).zip(&widths) {
            s.push_str(&format!("{:<w$}  ", v.raw[i]));
        }
        match &r.metrics {
            Some(m) => s.push_str(&format!(
                "{:<14}  {:<15}  {}\n",
                m.max_position_error_m
                    .map_or("-".to_owned(), |e| sig(e * 1e3, 3)),
                m.performance_index_s.map_or("-".to_owned(), |p| sig(p, 3)),
                m.total_switches()
            )),
            None => s.push_str("failed\n"),
        }
    }
    s.trim_end().to_owned()
}

fn number(v: &Value) -> Option<f64> {
    match v {
        Value::Float(f) => Some(*f),
        Value::Integer(i) => Some(*i as f64),
        _ => None,
    }
}

/// The max position error against the first varied key (one line per combination of the
/// others, at most 8), if that key is numeric and the runs track a motion reference.
fn sweep_figure(
    name: &str,
    vary: &[Vary],
    runs: &[SweepRun],
    grid: &[Vec<usize>],
) -> Option<Figure> {
    let first = vary.first()?;
    first
        .values
        .iter()
        .try_for_each(|v| number(v).map(|_| ()))?;
    let mut lines: Vec<(String, Vec<(f64, f64)>)> = Vec::new();
    for (r, idx) in runs.iter().zip(grid) {
        let e = r.metrics.as_ref()?.max_position_error_m?;
        let label: Vec<String> = vary[1..]
            .iter()
            .zip(&idx[1..])
            .map(|(v, &i)| format!("{}={}", v.key, v.raw[i]))
            .collect();
        let label = label.join(", ");
        let x = number(&first.values[idx[0]])?;
        match lines.iter_mut().find(|(l, _)| *l == label) {
            Some((_, pts)) => pts.push((x, e * 1e3)),
            None => lines.push((label, vec![(x, e * 1e3)])),
        }
    }
    let series = lines
        .into_iter()
        .take(8)
        .enumerate()
        .flat_map(|(i, (l, mut pts))| {
            pts.sort_by(|a, b| a.0.total_cmp(&b.0));
            let label = if l.is_empty() {
                "max error".to_owned()
            } else {
                l
            };
            [
                Series::line(label, pts.clone(), i),
                Series::line("", pts, i).points().width(0),
            ]
        })
        .collect();
    Some(Figure::single(Panel {
        title: format!("{name}: max position error over {}", first.key),
        x_label: first.key.clone(),
        y_label: "max position error (mm)".into(),
        series,
        ..Panel::default()
    }))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn vary_lists_and_ranges() {
        let v = Vary::parse("plant.mass=250, 375,500").unwrap();
        assert_eq!(v.raw, vec!["250", "375", "500"]);
        let v = Vary::parse("plant.mass=250:500:3").unwrap();
        assert_eq!(v.raw, vec!["250", "375", "500"]);
        assert_eq!(v.values[1], Value::Integer(375));
        let v = Vary::parse("x=0:1:3").unwrap();
        assert_eq!(v.values[1], Value::Float(0.5));
        for bad in ["x", "x=", "x=1,,2", "x=1:2:0", "x=a:2:3", "x=1,nan", "=1,2"] {
            assert!(Vary::parse(bad).is_err(), "{bad}");
        }
        let g = grid(&[
            Vary::parse("a=1,2").unwrap(),
            Vary::parse("b=1,2,3").unwrap(),
        ])
        .unwrap();
        assert_eq!(g.len(), 6);
        assert_eq!(g[0], vec![0, 0]);
        assert_eq!(g[1], vec![0, 1]);
        assert_eq!(g[5], vec![1, 2]);
    }

    #[test]
    fn failed_runs_keep_every_column() {
        let vary = [Vary::parse("plant.mass=1,2").unwrap()];
        let g = grid(&vary).unwrap();
        let mut ok = SweepRun {
            index: 0,
            values: serde_json::Map::new(),
            metrics: Some(Metrics::of(&dh_core::Trace::default())),
            run: Some(RunInfo {
                simulated_s: 16.0,
                wall_s: 1.2e9,
            }),
            error: None,
        };
        ok.metrics.as_mut().unwrap().max_position_error_m = Some(0.5);
        let failed = SweepRun {
            index: 1,
            values: serde_json::Map::new(),
            metrics: None,
            run: None,
            error: Some("it failed, \"badly\"".into()),
        };
        let text = String::from_utf8(sweep_csv(&vary, &[ok, failed], &g).unwrap()).unwrap();
        let lines: Vec<&str> = text.lines().collect();
        assert_eq!(
            lines[0],
            "run,plant.mass,max_position_error_m,rms_position_error_m,peak_velocity_m_per_s,\
             reference_peak_velocity_m_per_s,performance_index_s,\
             performance_index_simulated_peak_s,max_force_error_n,valve_switches,\
             valve_switches_pa,valve_switches_at,valve_switches_pb,valve_switches_bt,\
             simulated_s,wall_s,error"
        );
        assert!(lines[1].starts_with("0,1,0.5,"), "{}", lines[1]);
        assert!(lines[1].ends_with(",16,1.2e9,"), "{}", lines[1]);
        // The error stays in the error column: as many fields as the header.
        assert_eq!(lines[2], "1,2,,,,,,,,,,,,,,,\"it failed, \"\"badly\"\"\"");
        let mut r = csv::Reader::from_reader(text.as_bytes());
        let n = r.headers().unwrap().len();
        assert!(r.records().all(|rec| rec.unwrap().len() == n));
    }
}
