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
use crate::keys::Assignment;
use crate::montecarlo::RandomVary;
use crate::scenario::Source;
use crate::ui::{count, counted, Ui};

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
