//! `dh sweep`: a scenario over the full grid of varied values, or over Monte Carlo samples,
//! in parallel; the whole sweep or one shard of it (`--shard K/N`, joined by `dh merge`).
//!
//! ## Where the code is
//!
//! | file | what |
//! |---|---|
//! | `sweep/mod.rs` | `dh sweep` itself (parse, plan, run, write), what it varies ([`SweepSpec`]) and what it made ([`Sweep`]) |
//! | `sweep/vary.rs` | the grid keys (`--vary`) and their combinations |
//! | `sweep/shard.rs` | one slice of a sweep (`--shard K/N`) |
//! | `sweep/plan.rs` | the plan: the size, keys and values checked, the sweep's identity, this shard's runs |
//! | `sweep/run.rs` | running the plan on the worker pool; the summary table |
//! | `sweep/files.rs` | `sweep.csv`, `sweep.json`, the figures |

use crate::cli::SweepArgs;
use crate::error::panic_note;
use crate::keys::Assignment;
use crate::montecarlo::RandomVary;
use crate::scenario::Source;
use crate::ui::{count, counted, eprint_line, Ui};

use super::sweep_plot::check_metric;

mod files;
mod plan;
mod run;
mod shard;
mod vary;

pub use files::SweepFile;
pub use plan::{check_values, PlannedRun, SweepPlan};
pub use run::{sweep, SweepRun};
pub use shard::{Shard, ShardFile};
pub use vary::{grid, json_value, parse_varies, run_count, Vary};

/// The most runs one sweep may have.
pub const MAX_RUNS: usize = 100_000;

/// Why a count given as text ([`parse_count`]) was refused.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum BadCount {
    /// A whole number above the limit, as the message shows it (its thousands grouped).
    TooLarge(String),
    /// A whole number within the limit, not written in digits (`1e3`): it, in digits.
    NotDigits(usize),
    /// Not a whole number.
    NotWhole,
}

/// Reads a count of `--samples`, `--shard K/N` or `START:STOP:N`: a whole number in digits
/// of at most `max`. A larger one, in digits of any length or as a number such as `1e30`,
/// is [`BadCount::TooLarge`], not "not a whole number".
pub fn parse_count(text: &str, max: usize) -> Result<usize, BadCount> {
    let t = text.trim();
    if !t.is_empty() && t.bytes().all(|b| b.is_ascii_digit()) {
        return match t.parse::<usize>() {
            Ok(n) if n <= max => Ok(n),
            _ => Err(BadCount::TooLarge(crate::ui::group_digits(
                t.trim_start_matches('0'),
            ))),
        };
    }
    match t.parse::<f64>() {
        Ok(x) if x.is_finite() && x.fract() == 0.0 && x >= 0.0 => {
            if x > max as f64 {
                Err(BadCount::TooLarge(t.to_owned()))
            } else {
                Err(BadCount::NotDigits(x as usize))
            }
        }
        // `1e400`: a whole number too large for a float.
        Ok(x) if x == f64::INFINITY && t.bytes().any(|b| b.is_ascii_digit()) => {
            Err(BadCount::TooLarge(t.to_owned()))
        }
        _ => Err(BadCount::NotWhole),
    }
}

/// `--samples N`: a count of at most [`MAX_RUNS`] ([`parse_count`]); 0 is refused when
/// the sweep is planned, with the other Monte Carlo flags.
pub fn parse_samples(text: &str) -> Result<usize, String> {
    if text.trim().starts_with('-') {
        return Err(format!(
            "a Monte Carlo sweep needs at least 1 sample (1 to {})",
            count(MAX_RUNS)
        ));
    }
    parse_count(text, MAX_RUNS).map_err(|e| match e {
        BadCount::TooLarge(n) => format!(
            "{n} samples are more than the {} runs a sweep may have (grid combinations x \
             samples)",
            count(MAX_RUNS)
        ),
        BadCount::NotDigits(n) => format!("write the whole number in digits: {n}"),
        BadCount::NotWhole => "not a whole number".to_owned(),
    })
}

/// `--seed S`: a whole number from 0 to 2^64 - 1, in digits; a larger one is refused as
/// too large, naming the largest.
pub fn parse_seed(text: &str) -> Result<u64, String> {
    let t = text.trim();
    if !t.is_empty() && t.bytes().all(|b| b.is_ascii_digit()) {
        return t
            .parse()
            .map_err(|_| format!("{t} is more than the largest seed, {} (2^64 - 1)", u64::MAX));
    }
    Err("not a whole number from 0 to 2^64 - 1 in digits".to_owned())
}

/// The dh version written in `sweep.json`.
pub const VERSION: &str = env!("CARGO_PKG_VERSION");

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
    /// How many runs panicked (each one's error says so); only the first printed its panic
    /// ([`crate::error::RunPanics`]).
    pub panicked: usize,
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
    out.finish(&done.outputs_with(!args.no_plots)?, ui, done.table())?;
    if let Some(note) = panic_note(done.panicked, "the error column of sweep.csv") {
        eprint_line(&note);
    }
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
            "{} of {} failed (see the error column of sweep.csv); the first: {}",
            count(failed),
            counted(runs, "run", "runs"),
            first.unwrap_or_default()
        );
    }
    Ok(())
}
