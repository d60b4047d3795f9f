//! `dh sweep`: a scenario over the full grid of varied values, or over Monte Carlo samples,
//! in parallel; the whole sweep or one shard of it (`--shard K/N`, joined by `dh merge`).

use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::Instant;

use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};
use toml::Value;

use dh_core::trace::number;
use dh_core::Metrics;

use crate::cli::SweepArgs;
use crate::error::bad;
use crate::keys::{is_finite, parse_value, split_key, Assignment};
use crate::montecarlo::RandomVary;
use crate::output::{csv_header, Outputs};
use crate::scenario::{Resolved, Source};
use crate::ui::{sig, Ui};

use super::simulate::{simulate_untraced, RunInfo};
use super::sweep_plot::{self, check_metric, Layout, DEFAULT_METRIC};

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
        let (key, list) = split_key("--vary", text, "KEY=V1,V2,... or KEY=START:STOP:N")?;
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
                        // `1e300`, which TOML reads as a float (`{x}` would be 301 digits,
                        // too large an integer for TOML).
                        dh_core::error::Number(x).to_string()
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

/// The K-th of N deterministic slices of a sweep (`--shard K/N`): the runs whose index `i`
/// has `i mod N = K - 1`, so that every slice gets a share of every part of the grid.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct Shard {
    /// K, from 1.
    pub index: usize,
    /// N, at least 1.
    pub count: usize,
}

impl std::str::FromStr for Shard {
    type Err = String;

    /// Parses `K/N` with 1 <= K <= N <= [`MAX_RUNS`].
    fn from_str(text: &str) -> Result<Self, String> {
        let form = "expected K/N, the K-th of N shards, 1 <= K <= N";
        let (k, n) = text.split_once('/').ok_or_else(|| form.to_owned())?;
        let whole = |t: &str, what: &str| -> Result<usize, String> {
            t.trim()
                .parse::<usize>()
                .map_err(|_| format!("{what} `{}` is not a whole number ({form})", t.trim()))
        };
        let (index, count) = (whole(k, "K")?, whole(n, "N")?);
        if index == 0 || count == 0 {
            return Err(format!("K and N start at 1 ({form})"));
        }
        if index > count {
            return Err(format!("K = {index} is more than N = {count} ({form})"));
        }
        if count > MAX_RUNS {
            return Err(format!(
                "N = {count} is more than the {MAX_RUNS} runs a sweep may have"
            ));
        }
        Ok(Self { index, count })
    }
}

impl Shard {
    /// Whether run `run` belongs to this shard.
    pub fn holds(&self, run: usize) -> bool {
        run % self.count == self.index - 1
    }

    /// The runs of this shard in a sweep of `total` runs, in order.
    pub fn runs(&self, total: usize) -> impl Iterator<Item = usize> {
        (self.index - 1..total).step_by(self.count)
    }
}

impl std::fmt::Display for Shard {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}/{}", self.index, self.count)
    }
}

/// What a sweep varies and which part of it runs here.
#[derive(Debug, Clone, Default)]
pub struct SweepSpec {
    /// The grid keys (every combination runs).
    pub vary: Vec<Vary>,
    /// The random keys (Monte Carlo).
    pub random: Vec<RandomVary>,
    /// Samples per grid combination; required with random keys, refused without.
    pub samples: Option<usize>,
    /// The seed of the samples (default 0).
    pub seed: Option<u64>,
    /// The slice to run; `None`: the whole sweep.
    pub shard: Option<Shard>,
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
    /// Why the run failed, `null` if it did not.
    pub error: Option<String>,
    /// The varied values as written in `sweep.csv`: the grid keys', then the random keys'.
    #[serde(skip)]
    pub columns: Vec<String>,
}

/// A shard's part of `sweep.json`: K, N and the runs it holds.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct ShardFile {
    /// K, from 1.
    pub index: usize,
    /// N.
    pub count: usize,
    /// The indices of its runs, in order.
    pub runs: Vec<usize>,
}

/// The content of `sweep.json`, generic over how the varied keys and the runs are held (as
/// values when a sweep writes it, as their JSON text when `dh merge` copies them).
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct SweepFile<V, W, R> {
    /// The scenario's name.
    pub scenario: String,
    /// The grid keys and their values.
    pub vary: V,
    /// The random keys and their distributions.
    pub random: W,
    /// The overrides applied to every run.
    pub overrides: Vec<String>,
    /// Samples per grid combination, `null` without Monte Carlo.
    pub samples: Option<usize>,
    /// The seed of the samples, `null` without Monte Carlo.
    pub seed: Option<u64>,
    /// The metric of `sweep.svg`.
    pub metric: String,
    /// The sweep's identity: a hash of the scenario, the varied keys, the overrides, the
    /// samples and the seed, the same in every shard.
    pub sweep_id: String,
    /// The dh version that ran it.
    pub dh_version: String,
    /// Runs of the whole sweep (of every shard).
    pub total_runs: usize,
    /// Which slice this is, `null` for a whole sweep (also a merged one).
    pub shard: Option<ShardFile>,
    /// Worker threads (for a merge: the sum over the shards).
    pub jobs: usize,
    /// Wall-clock time (s) of the sweep (for a merge: the sum over the shards).
    pub wall_s: f64,
    /// The runs, in order of their index.
    pub runs: Vec<R>,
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
    max_valve_switching_frequency_hz: Option<f64>,
    #[serde(serialize_with = "number::serialize_option")]
    supply_j: Option<f64>,
    #[serde(serialize_with = "number::serialize_option")]
    throttling_loss_j: Option<f64>,
    #[serde(serialize_with = "number::serialize_option")]
    mechanical_work_j: Option<f64>,
    #[serde(serialize_with = "number::serialize_option")]
    stored_change_j: Option<f64>,
    #[serde(serialize_with = "number::serialize_option")]
    efficiency: Option<f64>,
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
        let e = m.energy.as_ref();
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
            max_valve_switching_frequency_hz: Some(m.max_valve_switching_frequency_hz),
            supply_j: e.map(|e| e.supply_j),
            throttling_loss_j: e.map(|e| {
                let t = &e.throttling_loss_j;
                t.pa + t.at + t.pb + t.bt
            }),
            mechanical_work_j: e.map(|e| e.mechanical_work_j),
            stored_change_j: e.map(|e| e.stored_change_j),
            efficiency: e.and_then(|e| e.efficiency),
            simulated_s: Some(run.simulated_s),
            wall_s: Some(run.wall_s),
            error,
        }
    }
}

/// `sweep.csv`: the run index, the sample index (Monte Carlo only), one column per grid key
/// then per random key (the value as written), then [`SweepColumns`]. The varied keys are
/// known only at run time, so the header is written field by field: the keys, then the
/// names of the derived columns.
fn sweep_csv(vary: &[Vary], random: &[RandomVary], runs: &[SweepRun]) -> anyhow::Result<Vec<u8>> {
    let mut w = csv::WriterBuilder::new()
        .has_headers(false)
        .from_writer(Vec::new());
    w.write_field("run")?;
    if !random.is_empty() {
        w.write_field("sample")?;
    }
    for k in vary
        .iter()
        .map(|v| &v.key)
        .chain(random.iter().map(|r| &r.key))
    {
        w.write_field(k)?;
    }
    w.write_record(&csv_header(&SweepColumns::default())?)?;
    for r in runs {
        w.write_field(r.index.to_string())?;
        if let Some(s) = r.sample {
            w.write_field(s.to_string())?;
        }
        for c in &r.columns {
            w.write_field(c)?;
        }
        w.serialize(SweepColumns::of(r))?;
    }
    w.into_inner().map_err(|e| e.into_error().into())
}

/// One run of a plan: where it sits in the sweep, and its scenario if it was resolved (and
/// validated) while planning.
#[derive(Debug, Clone)]
pub struct PlannedRun {
    /// Index in the whole sweep.
    pub index: usize,
    /// Index of its grid combination ([`SweepPlan::grid`]).
    pub combo: usize,
    /// Its sample index (Monte Carlo).
    pub sample: Option<usize>,
    /// The scenario of a grid run; a Monte Carlo run is resolved when it runs, so that a
    /// sample that fails validation is a row with its error.
    pub scenario: Option<Resolved>,
}

/// A sweep made ready to run: the whole grid validated, this shard's runs listed.
#[derive(Debug, Clone)]
pub struct SweepPlan {
    /// The scenario document.
    pub source: Source,
    /// The scenario without the varied values (its name names the sweep).
    pub base: Resolved,
    /// What the sweep varies and the slice that runs here, checked; the seed is set (0 by
    /// default) exactly when there are samples.
    pub spec: SweepSpec,
    /// The overrides applied to every run.
    pub sets: Vec<Assignment>,
    /// The value indices of each grid combination, in grid order ([`grid`]).
    pub grid: Vec<Vec<usize>>,
    /// Runs of the whole sweep.
    pub total: usize,
    /// The sweep's identity ([`SweepFile::sweep_id`]).
    pub id: String,
    /// The runs to do here, in order.
    pub runs: Vec<PlannedRun>,
}

/// What the sweep identity hashes.
#[derive(Serialize)]
struct Identity<'a> {
    algorithm: &'static str,
    scenario: &'a str,
    document: String,
    vary: &'a [Vary],
    random: &'a [RandomVary],
    overrides: Vec<String>,
    samples: Option<usize>,
    seed: Option<u64>,
}

impl SweepPlan {
    /// A whole grid sweep of `vary` on the scenario `src` with `sets` (see [`build`](Self::build)).
    pub fn new(src: &Source, sets: &[Assignment], vary: Vec<Vary>) -> anyhow::Result<Self> {
        Self::build(
            src,
            sets,
            SweepSpec {
                vary,
                ..SweepSpec::default()
            },
        )
    }

    /// Checks the whole sweep before anything runs, the same way in every shard: a key
    /// varied twice, random keys without `--samples` (or the reverse), more than
    /// [`MAX_RUNS`] runs in the whole sweep, a random key that does not take a real number,
    /// and every grid combination resolved and validated (a value that does not fit is
    /// bad input). Keeps the runs of `spec.shard`.
    pub fn build(src: &Source, sets: &[Assignment], spec: SweepSpec) -> anyhow::Result<Self> {
        let SweepSpec {
            vary,
            random,
            samples,
            seed,
            shard,
        } = spec;
        let keys: Vec<&str> = vary
            .iter()
            .map(|v| v.key.as_str())
            .chain(random.iter().map(|r| r.key.as_str()))
            .collect();
        for (i, k) in keys.iter().enumerate() {
            if keys[..i].contains(k) {
                return Err(bad(format!("--vary {k}: the key is varied twice")));
            }
        }
        match (random.first(), samples) {
            (Some(r), None) => {
                return Err(bad(format!(
                    "--vary {}: a random value needs --samples N (and --seed S)",
                    r.key
                )))
            }
            (None, Some(_)) => {
                return Err(bad(
                    "--samples: no --vary key has a distribution (uniform:LO:HI, \
                     normal:MEAN:SD or loguniform:LO:HI)",
                ))
            }
            (_, Some(0)) => return Err(bad("--samples 0: a Monte Carlo sweep needs at least 1")),
            _ => {}
        }
        if seed.is_some() && samples.is_none() {
            return Err(bad(
                "--seed: only a Monte Carlo sweep (--samples N) has a seed",
            ));
        }
        let seed = samples.map(|_| seed.unwrap_or(0));
        let base = Resolved::from_source(src, sets)?;
        let grid = grid(&vary)?;
        let per = samples.unwrap_or(1);
        let total = grid
            .len()
            .checked_mul(per)
            .filter(|&n| n <= MAX_RUNS)
            .ok_or_else(|| {
                bad(format!(
                    "the sweep would need {} grid combinations x {per} samples, more than the \
                     {MAX_RUNS} runs a sweep may have",
                    grid.len()
                ))
            })?;
        if !random.is_empty() {
            // Every random key must take a real number: checked once, at a value near the
            // centre that is not a whole number (which an integer key would take).
            let mut all = sets.to_vec();
            all.extend(random.iter().map(|r| {
                let c = r.distribution.centre();
                let x = if c.fract() == 0.0 { c + 0.5 } else { c };
                Assignment {
                    key: r.key.clone(),
                    raw: number::format(x),
                    value: Value::Float(x),
                }
            }));
            Resolved::unchecked(src, &all).map_err(|e| {
                let keys: Vec<&str> = random.iter().map(|r| r.key.as_str()).collect();
                e.context(format!(
                    "--vary {}: a random key must take a real number",
                    keys.join(", ")
                ))
            })?;
        }
        let mut kept: Vec<Option<Resolved>> = Vec::with_capacity(grid.len());
        for (c, idx) in grid.iter().enumerate() {
            let r = Resolved::from_source(src, &with_grid(sets, &vary, idx)).map_err(|e| {
                let combo: Vec<String> = vary
                    .iter()
                    .zip(idx)
                    .map(|(v, &i)| format!("{}={}", v.key, v.raw[i]))
                    .collect();
                e.context(format!("sweep run {}", combo.join(" ")))
            })?;
            kept.push((samples.is_none() && shard.map_or(true, |s| s.holds(c))).then_some(r));
        }
        let runs = match shard {
            Some(s) => s.runs(total).collect::<Vec<_>>(),
            None => (0..total).collect(),
        }
        .into_iter()
        .map(|index| PlannedRun {
            index,
            combo: index / per,
            sample: samples.map(|_| index % per),
            scenario: kept[index / per].take(),
        })
        .collect();
        let document = base.to_toml()?;
        let identity = Identity {
            algorithm: "dh-sweep-id-v1",
            scenario: &base.name,
            document,
            vary: &vary,
            random: &random,
            overrides: sets.iter().map(Assignment::display).collect(),
            samples,
            seed,
        };
        let digest = Sha256::digest(serde_json::to_vec(&identity)?);
        let id = digest[..8].iter().map(|b| format!("{b:02x}")).collect();
        Ok(Self {
            source: src.clone(),
            base,
            spec: SweepSpec {
                vary,
                random,
                samples,
                seed,
                shard,
            },
            sets: sets.to_vec(),
            grid,
            total,
            id,
            runs,
        })
    }
}

/// `sets` and the grid values `idx` of `vary`, as overrides.
fn with_grid(sets: &[Assignment], vary: &[Vary], idx: &[usize]) -> Vec<Assignment> {
    let mut all = sets.to_vec();
    for (v, &i) in vary.iter().zip(idx) {
        all.push(Assignment {
            key: v.key.clone(),
            raw: v.raw[i].clone(),
            value: v.values[i].clone(),
        });
    }
    all
}

/// A finished sweep (or shard).
#[derive(Debug, Clone)]
pub struct Sweep {
    /// The scenario's name.
    pub name: String,
    /// What the sweep varied and the slice that ran ([`SweepPlan::spec`]).
    pub spec: SweepSpec,
    /// The overrides applied to every run.
    pub sets: Vec<Assignment>,
    /// Runs of the whole sweep.
    pub total: usize,
    /// The sweep's identity.
    pub id: String,
    /// The metric of `sweep.svg`.
    pub metric: String,
    /// The runs, in order; a run that failed holds its error.
    pub runs: Vec<SweepRun>,
    /// Worker threads.
    pub jobs: usize,
    /// Wall-clock time of the whole sweep (s).
    pub wall_s: f64,
}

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
                let scenario = match p.scenario {
                    Some(r) => Ok(r),
                    None => resolve_sample(&source, &sets, vary, &grid[p.combo], sampled),
                };
                let done = scenario.and_then(simulate_untraced);
                let out = match done {
                    Ok(done) => SweepRun {
                        index: p.index,
                        sample: p.sample,
                        values,
                        metrics: Some(done.result.metrics),
                        run: Some(done.run),
                        error: None,
                        columns,
                    },
                    Err(e) => {
                        let n = failed.fetch_add(1, Ordering::Relaxed) + 1;
                        bar.set_message(format!("runs, {n} failed"));
                        SweepRun {
                            index: p.index,
                            sample: p.sample,
                            values,
                            metrics: None,
                            run: None,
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
    })
}

/// The scenario of a Monte Carlo run: `sets`, the grid values and the sampled values,
/// validated; a sampled value that is not finite or does not validate is the run's error.
fn resolve_sample(
    src: &Source,
    sets: &[Assignment],
    vary: &[Vary],
    idx: &[usize],
    sampled: Vec<Assignment>,
) -> anyhow::Result<Resolved> {
    if let Some(a) = sampled.iter().find(|a| !is_finite(&a.value)) {
        anyhow::bail!("the sampled value of {} is not finite", a.key);
    }
    let mut all = with_grid(sets, vary, idx);
    all.extend(sampled);
    Resolved::from_source(src, &all)
}

impl Sweep {
    /// What the figure needs to know of the sweep besides the rows of `sweep.csv`.
    pub fn layout(&self) -> Layout {
        Layout {
            name: self.name.clone(),
            grid: self
                .spec
                .vary
                .iter()
                .map(|v| (v.key.clone(), v.raw.clone()))
                .collect(),
            random: self.spec.random.iter().map(|r| r.key.clone()).collect(),
            samples: self.spec.samples.unwrap_or(1),
        }
    }

    /// `sweep.csv`, `sweep.json`, (if there is something to draw of the metric)
    /// `sweep.svg` and (if the runs track a motion reference) `sweep-switches.svg`, the max
    /// position error against the valve switches ([`crate::energy::sweep_tradeoff`]).
    pub fn outputs(&self) -> anyhow::Result<Outputs> {
        let mut outputs = Outputs::new();
        let csv = sweep_csv(&self.spec.vary, &self.spec.random, &self.runs)?;
        let svg = sweep_plot::svg(&self.layout(), &csv, &self.metric)?;
        outputs.add("sweep.csv", csv);
        outputs.add_json(
            "sweep.json",
            &SweepFile {
                scenario: self.name.clone(),
                vary: &self.spec.vary,
                random: &self.spec.random,
                overrides: self.sets.iter().map(|s| s.display()).collect(),
                samples: self.spec.samples,
                seed: self.spec.seed,
                metric: self.metric.clone(),
                sweep_id: self.id.clone(),
                dh_version: VERSION.to_owned(),
                total_runs: self.total,
                shard: self.spec.shard.map(|s| ShardFile {
                    index: s.index,
                    count: s.count,
                    runs: self.runs.iter().map(|r| r.index).collect(),
                }),
                jobs: self.jobs,
                wall_s: self.wall_s,
                runs: self.runs.iter().collect::<Vec<_>>(),
            },
        )?;
        if let Some(svg) = svg {
            outputs.add("sweep.svg", svg);
        }
        // Each run's grid indices (a shard holds some of the runs; samples share a combination).
        let full = grid(&self.spec.vary)?;
        let per_run: Vec<Vec<usize>> = self
            .runs
            .iter()
            .map(|r| full[r.index / self.spec.samples.unwrap_or(1)].clone())
            .collect();
        if let Some(fig) =
            crate::energy::sweep_tradeoff(&self.name, &self.spec.vary, &self.runs, &per_run)
        {
            outputs.add("sweep-switches.svg", fig.to_svg()?);
        }
        Ok(outputs)
    }

    /// The human summary: one line per run of a grid; the metric's spread for Monte Carlo.
    pub fn table(&self) -> String {
        let mut s = format!(
            "sweep of {}: {} runs on {} threads in {} s",
            self.name,
            self.runs.len(),
            self.jobs,
            sig(self.wall_s, 3)
        );
        if let Some(sh) = self.spec.shard {
            s.push_str(&format!(
                " (shard {sh} of sweep {}, {} runs in all)",
                self.id, self.total
            ));
        }
        s.push('\n');
        if self.spec.random.is_empty() {
            s.push_str(&grid_table(&self.spec.vary, &self.runs));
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

/// The dh version written in `sweep.json`.
pub const VERSION: &str = env!("CARGO_PKG_VERSION");

/// Reads `--vary` texts: distributions (`KEY=normal:...`) are random keys, the rest grid
/// keys, each in the order given.
pub fn parse_varies(texts: &[String]) -> anyhow::Result<(Vec<Vary>, Vec<RandomVary>)> {
    let (mut vary, mut random) = (Vec::new(), Vec::new());
    for t in texts {
        if RandomVary::is_random(t) {
            random.push(RandomVary::parse(t)?);
        } else {
            vary.push(Vary::parse(t)?);
        }
    }
    Ok((vary, random))
}

/// Runs `dh sweep`.
pub fn run(args: SweepArgs, ui: &Ui) -> anyhow::Result<()> {
    check_metric(&args.metric)?;
    let sets = args.overrides.assignments()?;
    let (vary, random) = parse_varies(&args.vary)?;
    let src = Source::load(&args.scenario)?;
    let spec = SweepSpec {
        vary,
        random,
        samples: args.samples,
        seed: args.seed,
        shard: args.shard,
    };
    let plan = SweepPlan::build(&src, &sets, spec)?;
    let out = crate::output_dir::OutputDir::begin(&args.out)?;
    let mut done = sweep(plan, ui)?;
    done.metric = args.metric;
    out.finish(&done.outputs()?, ui, done.table())?;
    let result = failed_runs(
        done.failures().count(),
        done.runs.len(),
        done.failures().find_map(|r| r.error.as_deref()),
    );
    result
}

/// The error of a sweep (or merge) some of whose runs failed, after its files are written.
pub fn failed_runs(failed: usize, runs: usize, first: Option<&str>) -> anyhow::Result<()> {
    if failed > 0 {
        anyhow::bail!(
            "{failed} of {runs} runs failed (see the error column of sweep.csv); the first: {}",
            first.unwrap_or_default()
        );
    }
    Ok(())
}

fn grid_table(vary: &[Vary], runs: &[SweepRun]) -> String {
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
    s.push_str("max error (mm)  perf. index (s)  switches\n");
    for r in runs {
        s.push_str("  ");
        for (c, w) in r.columns.iter().zip(&widths) {
            s.push_str(&format!("{c:<w$}  "));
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
    s
}

/// The Monte Carlo summary: samples, seed, failures and the metric's quantiles (SI units).
fn spread(samples: usize, seed: u64, metric: &str, runs: &[SweepRun]) -> String {
    let mut v: Vec<f64> = runs
        .iter()
        .filter_map(|r| {
            let m = serde_json::to_value(r.metrics.as_ref()?).ok()?;
            match metric {
                "valve_switches" => r.metrics.as_ref().map(|m| m.total_switches() as f64),
                "simulated_s" => r.run.map(|x| x.simulated_s),
                _ => match metric.strip_prefix("valve_switches_") {
                    Some(p) => m["valve_switches"][p].as_f64(),
                    None => m[metric].as_f64(),
                },
            }
        })
        .filter(|x| x.is_finite())
        .collect();
    v.sort_by(f64::total_cmp);
    let failed = runs.iter().filter(|r| r.error.is_some()).count();
    let mut s = format!("  {samples} samples per grid combination, seed {seed}; {failed} failed\n");
    if v.is_empty() {
        s.push_str(&format!("  {metric}: no run has it\n"));
        return s;
    }
    let q = |p: f64| v[((p * (v.len() - 1) as f64).round() as usize).min(v.len() - 1)];
    s.push_str(&format!(
        "  {metric} over {} runs: min {}, 5 % {}, median {}, 95 % {}, max {}\n",
        v.len(),
        sig(v[0], 4),
        sig(q(0.05), 4),
        sig(q(0.5), 4),
        sig(q(0.95), 4),
        sig(v[v.len() - 1], 4)
    ));
    s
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
        let mut ok = SweepRun {
            index: 0,
            sample: None,
            columns: vec!["1".into()],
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
            sample: None,
            columns: vec!["2".into()],
            values: serde_json::Map::new(),
            metrics: None,
            run: None,
            error: Some("it failed, \"badly\"".into()),
        };
        let text = String::from_utf8(sweep_csv(&vary, &[], &[ok, failed]).unwrap()).unwrap();
        let lines: Vec<&str> = text.lines().collect();
        assert_eq!(
            lines[0],
            "run,plant.mass,max_position_error_m,rms_position_error_m,peak_velocity_m_per_s,\
             reference_peak_velocity_m_per_s,performance_index_s,\
             performance_index_simulated_peak_s,max_force_error_n,valve_switches,\
             valve_switches_pa,valve_switches_at,valve_switches_pb,valve_switches_bt,\
             max_valve_switching_frequency_hz,supply_j,throttling_loss_j,mechanical_work_j,\
             stored_change_j,efficiency,simulated_s,wall_s,error"
        );
        assert!(lines[1].starts_with("0,1,0.5,"), "{}", lines[1]);
        assert!(lines[1].ends_with(",16,1.2e9,"), "{}", lines[1]);
        // The error stays in the error column: as many fields as the header.
        assert_eq!(
            lines[2],
            "1,2,,,,,,,,,,,,,,,,,,,,,\"it failed, \"\"badly\"\"\""
        );
        let mut r = csv::Reader::from_reader(text.as_bytes());
        let n = r.headers().unwrap().len();
        assert!(r.records().all(|rec| rec.unwrap().len() == n));
    }
}
