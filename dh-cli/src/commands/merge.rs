//! `dh merge`: joins the shards of a sweep (`dh sweep --shard K/N`) into the files of the
//! whole sweep.
//!
//! The runs are copied, not recomputed: each run of `sweep.json` as the JSON text its shard
//! wrote, each row of `sweep.csv` as its shard's fields, put in the order of their index.
//! So the merged files have the rows, order and numbers of the sweep run whole; only the
//! sweep-level `jobs` and `wall_s` (the shards' sums) and each run's own wall time differ.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde::Deserialize;
use serde_json::value::RawValue;

use dh_core::Metrics;

use crate::cli::MergeArgs;
use crate::error::bad;
use crate::output::Outputs;
use crate::output_dir::resolve_path;
use crate::ui::{count, counted, grouped, sig, Ui};

use super::sweep::{failed_runs, Shard, ShardFile, SweepFile, MAX_RUNS};
use super::sweep_plot::{self, check_metric, Layout};

/// The largest `sweep.json` or `sweep.csv` a merge reads: 1 GiB (the `sweep.json` of
/// 100,000 runs of the paper's 4 x 16 valves is about 243 MB, of 4 x 64 valves about
/// 530 MB; docs/cli.md).
pub const MAX_SHARD_FILE_BYTES: u64 = 1 << 30;

/// `sweep.json` as a merge reads it: the varied keys and the runs as their JSON text.
type ShardJson = SweepFile<Box<RawValue>, Box<RawValue>, Box<RawValue>>;

/// One shard read from its directory.
struct ShardDir {
    dir: PathBuf,
    json: ShardJson,
    shard: ShardFile,
    header: csv::StringRecord,
    rows: Vec<csv::StringRecord>,
}

/// The index of a run, as a shard wrote it.
#[derive(Deserialize)]
struct RunIndex {
    index: usize,
}

/// A grid key as `sweep.json` lists it.
#[derive(Deserialize)]
struct GridKey {
    key: String,
    values: Vec<serde_json::Value>,
}

/// A random key as `sweep.json` lists it.
#[derive(Deserialize)]
struct RandomKey {
    key: String,
}

/// A merged sweep: its files and the failures among its runs.
#[derive(Debug, Clone)]
pub struct Merged {
    /// `sweep.csv`, `sweep.json` and (if there is something to draw) `sweep.svg` and
    /// `sweep-switches.svg`, as the whole sweep writes them.
    pub outputs: Outputs,
    /// Runs of the sweep.
    pub runs: usize,
    /// Shards joined.
    pub shards: usize,
    /// The sweep's identity.
    pub sweep_id: String,
    /// Runs that failed.
    pub failed: usize,
    /// The error of the first run that failed.
    pub first_error: Option<String>,
    /// `wall_s` of the merged `sweep.json`: the sum of the shards' wall-clock times (s).
    pub wall_s: f64,
}

impl Merged {
    /// The human summary: the shards, runs and failures, and the shards' time as
    /// `sweep.json` has it (`wall_s`, their sum).
    pub fn table(&self) -> String {
        format!(
            "merged {} of sweep {}: {}, {} failed; the shards ran {} s in all (wall_s)",
            counted(self.shards, "shard", "shards"),
            self.sweep_id,
            counted(self.runs, "run", "runs"),
            count(self.failed),
            sig(self.wall_s, 3)
        )
    }
}

/// Reads a file of a shard, refusing (as bad input) a missing one, anything that is not a
/// regular file and files over [`MAX_SHARD_FILE_BYTES`].
fn read(dir: &Path, name: &str) -> anyhow::Result<String> {
    let path = dir.join(name);
    let meta = std::fs::metadata(&path)
        .map_err(|e| bad(format!("`{}` is not a sweep shard: {e}", path.display())))?;
    if !meta.is_file() || meta.len() > MAX_SHARD_FILE_BYTES {
        return Err(bad(format!(
            "`{}`: not a regular file of at most {} bytes (1 GiB)",
            path.display(),
            grouped(u128::from(MAX_SHARD_FILE_BYTES))
        )));
    }
    std::fs::read_to_string(&path)
        .map_err(|e| bad(format!("cannot read `{}`: {e}", path.display())))
}

fn load(dir: &Path) -> anyhow::Result<ShardDir> {
    let d = dir.display();
    let text = read(dir, "sweep.json")?;
    let json: ShardJson = serde_json::from_str(&text).map_err(|e| {
        bad(format!(
            "`{d}/sweep.json` is not a sweep file of this dh: {e}"
        ))
    })?;
    let Some(shard) = json.shard.clone() else {
        return Err(bad(format!(
            "`{d}` is a whole sweep, not a shard (made without --shard K/N)"
        )));
    };
    let corrupt = |why: String| {
        bad(format!(
            "`{d}` is not an intact shard {}/{}: {why}",
            shard.index, shard.count
        ))
    };
    if shard.index == 0 || shard.index > shard.count {
        return Err(corrupt("K is not in 1..=N".into()));
    }
    // Before the slice is built: a corrupt count would be held in memory (1e14 runs, or
    // the list of 2^64 - 1 missing shards).
    if json.total_runs > MAX_RUNS {
        return Err(corrupt(format!(
            "its total_runs {} is more than the {} runs a sweep may have",
            count(json.total_runs),
            count(MAX_RUNS)
        )));
    }
    if shard.count > MAX_RUNS {
        return Err(corrupt(format!(
            "N = {} is more than the {} runs a sweep may have (as --shard refuses)",
            count(shard.count),
            count(MAX_RUNS)
        )));
    }
    let expected: Vec<usize> = Shard {
        index: shard.index,
        count: shard.count,
    }
    .runs(json.total_runs)
    .collect();
    if shard.runs != expected {
        return Err(corrupt(
            "its list of runs is not its slice of the sweep".into(),
        ));
    }
    for (r, &want) in json.runs.iter().zip(&expected) {
        let RunIndex { index } = serde_json::from_str(r.get())
            .map_err(|e| corrupt(format!("a run without an index: {e}")))?;
        if index != want {
            return Err(corrupt(format!("run {index} where run {want} belongs")));
        }
    }
    if json.runs.len() != expected.len() {
        return Err(corrupt(format!(
            "{} in sweep.json, {} in its slice",
            counted(json.runs.len(), "run", "runs"),
            count(expected.len())
        )));
    }
    let csv_text = read(dir, "sweep.csv")?;
    let mut reader = csv::ReaderBuilder::new()
        .has_headers(false)
        .from_reader(csv_text.as_bytes());
    let mut records = reader.records();
    let header = records
        .next()
        .transpose()
        .map_err(|e| corrupt(format!("sweep.csv: {e}")))?
        .ok_or_else(|| corrupt("sweep.csv is empty".into()))?;
    let rows: Vec<csv::StringRecord> = records
        .collect::<Result<_, _>>()
        .map_err(|e| corrupt(format!("sweep.csv: {e}")))?;
    let indices: Vec<Option<usize>> = rows
        .iter()
        .map(|r| r.get(0).and_then(|i| i.parse().ok()))
        .collect();
    if indices != expected.iter().map(|&i| Some(i)).collect::<Vec<_>>() {
        return Err(corrupt(
            "the rows of sweep.csv are not the runs of sweep.json".into(),
        ));
    }
    Ok(ShardDir {
        dir: dir.to_owned(),
        json,
        shard,
        header,
        rows,
    })
}

/// Joins the shards in `dirs` (any order) into the files of the whole sweep, `sweep.svg` of
/// `metric` (default: the shards'). Refuses (as bad input) anything that is not one shard of
/// each slice of one sweep (the figures only if `plots`): a directory that is no shard, shards of different sweeps or dh
/// versions, a slice given twice or missing, a shard whose files disagree with its slice.
pub fn merge(dirs: &[PathBuf], metric: Option<&str>, plots: bool) -> anyhow::Result<Merged> {
    if let Some(m) = metric {
        check_metric(m)?;
    }
    let shards: Vec<ShardDir> = dirs
        .iter()
        .map(|d| load(d))
        .collect::<anyhow::Result<_>>()?;
    let Some(first) = shards.first() else {
        return Err(bad("dh merge: no shard directories"));
    };
    let name = |s: &ShardDir| s.dir.display().to_string();
    for s in &shards[1..] {
        if s.json.sweep_id != first.json.sweep_id {
            return Err(bad(format!(
                "`{}` and `{}` are shards of different sweeps (sweep_id {} and {}): the \
                 scenario, --vary, --set, --samples or --seed differ",
                name(first),
                name(s),
                first.json.sweep_id,
                s.json.sweep_id
            )));
        }
        if s.json.dh_version != first.json.dh_version {
            return Err(bad(format!(
                "`{}` and `{}` were made by different dh versions ({} and {})",
                name(first),
                name(s),
                first.json.dh_version,
                s.json.dh_version
            )));
        }
        if s.shard.count != first.shard.count || s.json.total_runs != first.json.total_runs {
            return Err(bad(format!(
                "`{}` is shard {}/{} and `{}` is shard {}/{}: one sweep cut into different \
                 numbers of shards",
                name(first),
                first.shard.index,
                first.shard.count,
                name(s),
                s.shard.index,
                s.shard.count
            )));
        }
        if s.header != first.header {
            return Err(bad(format!(
                "`{}/sweep.csv` and `{}/sweep.csv` have different columns",
                name(first),
                name(s)
            )));
        }
    }
    let count = first.shard.count;
    let mut by_index: BTreeMap<usize, &ShardDir> = BTreeMap::new();
    for s in &shards {
        if let Some(other) = by_index.insert(s.shard.index, s) {
            return Err(bad(format!(
                "shard {}/{count} is given twice: `{}` and `{}`",
                s.shard.index,
                name(other),
                name(s)
            )));
        }
    }
    let missing: Vec<usize> = (1..=count).filter(|k| !by_index.contains_key(k)).collect();
    if !missing.is_empty() {
        return Err(bad(format!(
            "missing shard{} {} of sweep {} (have {} of {})",
            if missing.len() == 1 { "" } else { "s" },
            shard_ranges(&missing, count),
            first.json.sweep_id,
            crate::ui::count(by_index.len()),
            crate::ui::count(count)
        )));
    }

    // The runs and rows, in the order of their index: run i is the (i / N)-th of shard
    // i mod N + 1.
    let total = first.json.total_runs;
    let ordered: Vec<&ShardDir> = by_index.into_values().collect();
    // The sweep's own fields from shard 1, whatever the order of the directories.
    let first = ordered[0];
    let mut runs: Vec<&RawValue> = Vec::with_capacity(total);
    let mut rows: Vec<&csv::StringRecord> = Vec::with_capacity(total);
    for i in 0..total {
        let s = ordered[i % count];
        runs.push(&s.json.runs[i / count]);
        rows.push(&s.rows[i / count]);
    }
    let mut w = csv::WriterBuilder::new()
        .has_headers(false)
        .from_writer(Vec::new());
    w.write_record(&first.header)?;
    for r in &rows {
        w.write_record(*r)?;
    }
    let csv = w.into_inner().map_err(|e| e.into_error())?;
    let error_col = first.header.iter().position(|h| h == "error");
    let errors: Vec<&str> = rows
        .iter()
        .filter_map(|r| r.get(error_col?))
        .filter(|e| !e.is_empty())
        .collect();

    let metric = metric.unwrap_or(&first.json.metric).to_owned();
    check_metric(&metric)?;
    let j = &first.json;
    let wall_s = shards.iter().map(|s| s.json.wall_s).sum();
    let file = SweepFile {
        scenario: j.scenario.clone(),
        vary: &*j.vary,
        random: &*j.random,
        overrides: j.overrides.clone(),
        samples: j.samples,
        seed: j.seed,
        metric: metric.clone(),
        sweep_id: j.sweep_id.clone(),
        dh_version: j.dh_version.clone(),
        total_runs: total,
        shard: None,
        jobs: shards.iter().map(|s| s.json.jobs).sum(),
        wall_s,
        runs,
    };
    let mut outputs = Outputs::new();
    let (svg, switches) = if plots {
        let (layout, along) = layout(first, &rows)?;
        (
            sweep_plot::svg(&layout, &csv, &metric)?,
            tradeoff(&layout, &along, &file.runs)?,
        )
    } else {
        (None, None)
    };
    outputs.add("sweep.csv", csv);
    outputs.add_json("sweep.json", &file)?;
    if let Some(svg) = svg {
        outputs.add("sweep.svg", svg);
    }
    if let Some(svg) = switches {
        outputs.add("sweep-switches.svg", svg);
    }
    Ok(Merged {
        outputs,
        runs: total,
        shards: count,
        sweep_id: j.sweep_id.clone(),
        failed: errors.len(),
        first_error: errors.first().map(|e| (*e).to_owned()),
        wall_s,
    })
}

/// A run's metrics, as its shard wrote them.
#[derive(Deserialize)]
struct RunMetrics {
    metrics: Option<Metrics>,
}

/// `sweep-switches.svg` of the merged runs, as the whole sweep draws it
/// ([`crate::energy::sweep_tradeoff`]); `None` when the sweep has nothing to draw.
fn tradeoff(layout: &Layout, along: &[f64], runs: &[&RawValue]) -> anyhow::Result<Option<String>> {
    if layout.grid.is_empty() {
        return Ok(None);
    }
    let metrics: Vec<Option<Metrics>> = runs
        .iter()
        .map(|r| serde_json::from_str::<RunMetrics>(r.get()).map(|m| m.metrics))
        .collect::<Result<_, _>>()
        .map_err(|e| bad(format!("a run of the shards has no readable metrics: {e}")))?;
    let sizes: Vec<usize> = layout.grid.iter().map(|(_, v)| v.len().max(1)).collect();
    let points: Vec<(Option<&Metrics>, Vec<usize>)> = metrics
        .iter()
        .enumerate()
        .map(|(i, m)| {
            // Run i is grid combination i / samples; the first key varies slowest.
            let mut c = i / layout.samples.max(1);
            let mut idx = vec![0; sizes.len()];
            for (k, n) in sizes.iter().enumerate().rev() {
                idx[k] = c % n;
                c /= n;
            }
            (m.as_ref(), idx)
        })
        .collect();
    crate::energy::sweep_tradeoff(&layout.name, &layout.grid, along, &points)
        .map(|f| f.to_svg())
        .transpose()
}

/// The figure's layout of the merged sweep: the keys from `sweep.json`, each grid value's
/// text from the first row that has it (every value has a row in a whole sweep); and the
/// position of each value of the first grid key along `sweep-switches.svg` (its number,
/// else its index).
fn layout(first: &ShardDir, rows: &[&csv::StringRecord]) -> anyhow::Result<(Layout, Vec<f64>)> {
    let corrupt = |e: serde_json::Error| {
        bad(format!(
            "`{}/sweep.json`: its varied keys do not read: {e}",
            first.dir.display()
        ))
    };
    let grid: Vec<GridKey> = serde_json::from_str(first.json.vary.get()).map_err(corrupt)?;
    let random: Vec<RandomKey> = serde_json::from_str(first.json.random.get()).map_err(corrupt)?;
    let samples = first.json.samples.unwrap_or(1);
    let first_key = 1 + usize::from(!random.is_empty());
    let sizes: Vec<usize> = grid.iter().map(|g| g.values.len()).collect();
    let mut labels: Vec<Vec<String>> = sizes.iter().map(|&n| vec![String::new(); n]).collect();
    for r in rows {
        let Some(run) = r.get(0).and_then(|t| t.parse::<usize>().ok()) else {
            continue;
        };
        let mut c = run / samples.max(1);
        for k in (0..sizes.len()).rev() {
            let n = sizes[k].max(1);
            if let (Some(slot), Some(text)) = (labels[k].get_mut(c % n), r.get(first_key + k)) {
                if slot.is_empty() {
                    *slot = text.to_owned();
                }
            }
            c /= n;
        }
    }
    let along = grid.first().map_or(Vec::new(), |g| {
        (g.values.iter().enumerate())
            .map(|(i, v)| v.as_f64().unwrap_or(i as f64))
            .collect()
    });
    let layout = Layout {
        name: first.json.scenario.clone(),
        grid: grid.into_iter().map(|g| g.key).zip(labels).collect(),
        random: random.into_iter().map(|r| r.key).collect(),
        samples,
    };
    Ok((layout, along))
}

/// The shard numbers `ks` (ascending) of `count` as `K/N` and runs of them as `K1-K2/N`, the
/// first 20 runs and how many shards the rest hold: one short line even when 99,999 of
/// 100,000 shards are missing.
fn shard_ranges(ks: &[usize], count: usize) -> String {
    let mut runs: Vec<(usize, usize)> = Vec::new();
    for &k in ks {
        match runs.last_mut() {
            Some((_, end)) if *end + 1 == k => *end = k,
            _ => runs.push((k, k)),
        }
    }
    const SHOWN: usize = 20;
    let mut parts: Vec<String> = runs
        .iter()
        .take(SHOWN)
        .map(|&(a, b)| {
            if a == b {
                format!("{a}/{count}")
            } else {
                format!("{a}-{b}/{count}")
            }
        })
        .collect();
    if runs.len() > SHOWN {
        let rest: usize = runs[SHOWN..].iter().map(|(a, b)| b - a + 1).sum();
        parts.push(format!("and {} more", crate::ui::count(rest)));
    }
    parts.join(", ")
}

/// Refuses (as bad input) an `out` that is one of the shards `dirs`, holds one or is inside
/// one, in any spelling (paths resolved, [`resolve_path`]): the merged sweep replaces `out`
/// as a whole, which deleted the shards of `dh merge P/shard-1 P/shard-2 --out P`.
fn check_out_apart(out: &Path, dirs: &[PathBuf]) -> anyhow::Result<()> {
    let cannot = |p: &Path, e: std::io::Error| bad(format!("cannot use `{}`: {e}", p.display()));
    let real_out = resolve_path(out).map_err(|e| cannot(out, e))?;
    for d in dirs {
        let real = resolve_path(d).map_err(|e| cannot(d, e))?;
        let how = if real == real_out {
            "is"
        } else if real.starts_with(&real_out) {
            "holds"
        } else if real_out.starts_with(&real) {
            "is inside"
        } else {
            continue;
        };
        return Err(bad(format!(
            "invalid value for `--out`: `{}` {how} the shard `{}`, and the merged sweep \
             replaces --out as a whole, which would delete the shard: write the merged sweep \
             elsewhere (e.g. beside the shards)",
            out.display(),
            d.display()
        )));
    }
    Ok(())
}

/// Runs `dh merge`.
pub fn run(args: MergeArgs, ui: &Ui) -> anyhow::Result<()> {
    check_out_apart(&args.out, &args.dirs)?;
    let t0 = std::time::Instant::now();
    // Before the shards are read: an --out that is not dh's, or that another dh writes, is
    // refused before any work (a bad shard then leaves nothing behind either).
    let out = crate::output_dir::OutputDir::begin(&args.out)?;
    let merged = merge(&args.dirs, args.metric.as_deref(), !args.no_plots)?;
    out.finish(
        &merged.outputs,
        ui,
        format!(
            "{}; the merge took {} s",
            merged.table(),
            sig(t0.elapsed().as_secs_f64(), 3)
        ),
    )?;
    failed_runs(merged.failed, merged.runs, merged.first_error.as_deref())
}

#[cfg(test)]
mod tests {
    use super::shard_ranges;

    #[test]
    fn missing_shards_are_named_in_runs_and_briefly() {
        assert_eq!(shard_ranges(&[3], 3), "3/3");
        assert_eq!(shard_ranges(&[1, 3], 3), "1/3, 3/3");
        assert_eq!(shard_ranges(&[1, 2, 3, 5, 7, 8], 9), "1-3/9, 5/9, 7-8/9");
        // 99,999 of 100,000 missing: one short line.
        let ks: Vec<usize> = (1..100_000).collect();
        assert_eq!(shard_ranges(&ks, 100_000), "1-99999/100000");
        // Every other shard of 100 missing: the first 20 runs, then a count.
        let ks: Vec<usize> = (1..=100).step_by(2).collect();
        let text = shard_ranges(&ks, 100);
        assert!(text.starts_with("1/100, 3/100"), "{text}");
        assert!(text.ends_with("39/100, and 30 more"), "{text}");
    }
}
