//! The command line, as clap derive types.

use std::num::NonZeroUsize;
use std::path::PathBuf;

use clap::{Args, Parser, Subcommand};

const ABOUT: &str = "Simulate, analyse and benchmark digital hydraulic control";

const LONG_ABOUT: &str = "\
Simulate, analyse and benchmark the control of a hydraulic cylinder driven by a digital \
hydraulic valve (Linjama, Huova, Huhtala 2016).

A scenario (a TOML or JSON file, or a built-in name) describes the plant, the valve, the \
controllers, the trajectory and the run settings; `--set KEY=VALUE` overrides any field \
by its dotted key. All values are SI units (kg, m, s, Pa, N). Results go to an output \
directory as JSON, CSV and SVG files.";

const EXAMPLES: &str = "\
Examples:
  dh reproduce                                   every experiment of the paper, with a report
  dh simulate                                    paper-250kg: tracking with the paper's controller
  dh simulate paper-500kg --set plant.bulk_modulus=7e8 --out out/soft-oil
  dh bode paper-force-700mpa --omega 20:600:30   force frequency response and -90 deg bandwidth
  dh robust --set mass_max=600                   linear robust analysis, heavier load range
  dh sweep paper-250kg --vary plant.mass=250,375,500 --vary controller.n_cand=2,6 -j 2
  dh sweep paper-250kg --vary plant.mass=uniform:200:600 --samples 500 --shard 1/4
  dh merge out/shard-1 out/shard-2 out/shard-3 out/shard-4 --out out/sweep
  dh compare binary-4x4-ncand binary-4x4-exhaustive   metrics and controller step times
  dh simulate --fault pa:3:stuck_closed@0.5 --set fault_handling.mode=known
  dh faults paper-250kg --kind stuck_closed --handling none,known   fault-tolerance map
  dh scenario list                               the built-in scenarios
  dh scenario show paper-250kg > my.toml         a scenario to copy and edit
  dh scenario keys paper-250kg                   every settable key with its value

Exit status: 0 success, 1 a run failed (simulation diverged, cannot write), 2 bad input.
Documentation: docs/cli.md and docs/scenarios.md in the dh source tree; `dh scenario keys`
and `dh COMMAND --help` work without it.";

/// The `dh` command line.
#[derive(Debug, Parser)]
#[command(
    name = "dh",
    version,
    about = ABOUT,
    long_about = LONG_ABOUT,
    after_help = EXAMPLES,
    propagate_version = true
)]
pub struct Cli {
    /// Print nothing but errors and warnings: no tables, no progress bars.
    #[arg(short, long, global = true)]
    pub quiet: bool,

    /// Never show progress bars (they are shown only when stderr is a terminal).
    #[arg(long, global = true)]
    pub no_progress: bool,

    /// Worker threads for the parallel commands (bode, sweep, robust, reproduce, faults).
    /// Default: every core.
    #[arg(short, long, global = true, value_name = "N")]
    pub jobs: Option<NonZeroUsize>,

    /// The command.
    #[command(subcommand)]
    pub command: Command,
}

/// The commands.
#[derive(Debug, Subcommand)]
pub enum Command {
    /// Run one closed-loop simulation; write summary.json, trace.csv and plots.
    #[command(after_help = "\
Examples:
  dh simulate
  dh simulate paper-500kg --out out/500kg
  dh simulate my-scenario.toml --set run.duration=2 --set controller.n_cand=10

Writes to DIR: summary.json (metrics, SI units), trace.csv (every signal, units in the
header), position.svg, error.svg, pressures.svg, force.svg, valves.svg, scenario.toml
(the scenario as run, every default included; scenario.json for a scenario with an opening
code of 2^63 or more, which TOML cannot write).")]
    Simulate(SimulateArgs),

    /// Force-control frequency response (sine fits) and its -90 degree bandwidth.
    #[command(after_help = "\
Examples:
  dh bode
  dh bode paper-force-700mpa
  dh bode paper-force-1200mpa --omega 50:400:15 --bisection-steps 4 -j 2

The outer loop is removed and the force reference is a cosine of the scenario's sine
amplitude (2 kN in the paper scenarios) at each frequency of the grid; the simulated
force is fitted by least squares. Writes bode.json, bode.csv, bode.svg.")]
    Bode(BodeArgs),

    /// Linear robust analysis of the velocity and position loops (paper section 2.5-2.6).
    #[command(after_help = "\
Examples:
  dh robust
  dh robust --set mass_max=600 --set velocity_gain=15000
  dh robust --set uncertainty.delay.points=4 --set frequency.points=200
  dh robust my-scenario.toml                the controller of a scenario, the paper's grid

With SCENARIO the controller gains come from its outer loop's linear model (a
position_pid: K_Pvel = outer_loop.velocity.gain and kp, tau_p, ki, kd, tau_d; a
velocity_p: K_Pvel = outer_loop.gain; a plug-in loop: what it declares, see
docs/plugins.md); everything else comes from the configuration. --set keys address the
robust configuration (not the scenario) and apply after the scenario's gains.

Short keys: mass_min, mass_max, mass_points, tau_min, tau_max (both chambers), tau_points,
delay_min, delay_max, delay_points, m_min, d_min, k_pvel, delta_k, delta_tau, kp, tau_p,
ki, kd, tau_d. Every key of the configuration is settable by its dotted path; see
docs/cli.md. Writes robust.json, robust_config.toml and the plots of Fig. 3, 4, 5, 7, 8.")]
    Robust(RobustArgs),

    /// Run a scenario over the full grid of the varied values, or over Monte Carlo samples,
    /// in parallel; the whole sweep or one shard of it.
    #[command(after_help = "\
Examples:
  dh sweep paper-250kg --vary plant.mass=250,375,500
  dh sweep paper-250kg --vary plant.mass=250:500:6 --vary controller.n_cand=1,2,6 -j 2
  dh sweep paper-500kg --vary controller.bulk_modulus_estimate=1e9,1.5e9,2e9 --set run.duration=2
  dh sweep paper-250kg --vary plant.mass=normal:250:25 --samples 200 --seed 7
  dh sweep paper-250kg --vary plant.mass=250:500:11 --shard 2/4 --out out/shard-2

A value list is V1,V2,... (TOML values) or START:STOP:N (N evenly spaced numbers); a
distribution uniform:LO:HI, normal:MEAN:SD or loguniform:LO:HI draws --samples values
(reproducible for a --seed), for every grid combination. Every value of every grid key
is validated before the first run; a combination or sample that fails validation is a row
with its error. --shard K/N runs every N-th run from run K-1 and writes an ordinary sweep
directory without figures; `dh merge` joins the N shards and draws them. Writes sweep.csv
and sweep.json (one row per run: the varied values, the metrics and, with faults, their
outcome) and sweep.svg (a heat map for two grid keys; lines over the first key, at most 8;
scatter plots and a histogram for samples), unless --no-plots.")]
    Sweep(SweepArgs),

    /// Join the shards of a sweep (`dh sweep --shard K/N`) into the files of the whole sweep.
    #[command(after_help = "\
Examples:
  dh merge out/shard-1 out/shard-2 out/shard-3 --out out/sweep
  dh merge out/shards/* --out out/sweep --metric performance_index_s

Every shard must be of the same sweep (sweep_id in sweep.json) and each of its N slices
must be there exactly once. Writes sweep.csv and sweep.json with the rows, order and
numbers the sweep run whole writes (its jobs and wall_s are the shards' sums), and
sweep.svg.")]
    Merge(MergeArgs),

    /// Run two or more scenarios one after another and compare their metrics and the force
    /// controller's step times.
    #[command(after_help = "\
Examples:
  dh compare binary-4x4-ncand binary-4x4-exhaustive --out out/search
  dh compare paper-250kg my-controller.toml --set run.duration=2

Each SCENARIO is a built-in name or a .toml / .json file; --set applies to every one. The
variants run one at a time in this process (never in parallel), and each force-controller
step is timed with a monotonic clock. Variants are named by their scenario's `name`, which
must differ. Writes compare.json (per variant: metrics, step times in microseconds,
diagnostics) and compare.svg; prints a table. Time a release build (cargo build --release).")]
    Compare(CompareArgs),

    /// Map fault tolerance: every single-valve fault under each fault-handling mode.
    #[command(after_help = "\
Examples:
  dh faults paper-250kg
  dh faults paper-250kg --kind stuck_closed --handling none,known -j 2
  dh faults binary-4x4-exhaustive --at 1.0 --set run.duration=2

Runs the scenario healthy under each mode, then with each single valve fault: every path
x every valve x each KIND, from the onset AT, under each MODE (none: the controller is not
told; known: told at the onset; identify: the online identifier finds it). In parallel,
with a progress bar. Writes faults.json (one row per run: path, valve, kind, handling,
metrics, the error relative to the healthy run, fault_effective_at_s and, for identify,
identified and identification_delay_s) and heatmap-KIND-MODE.svg (path x valve, colour =
max tracking error / the healthy run's).")]
    Faults(FaultsArgs),

    /// Reproduce every experiment of the paper (sections 2.5-2.6 and 3) and write a report.
    #[command(after_help = "\
Examples:
  dh reproduce
  dh reproduce --out out/paper --jobs 2
  dh reproduce --quick

Runs position tracking at 250 and 500 kg, the force-control frequency responses at
B = 700 and 1200 MPa and the robust analysis, then writes report.html (self-contained,
figures inline), report.md, results.json and each experiment's files in a subdirectory.")]
    Reproduce(ReproduceArgs),

    /// List, show and inspect scenarios.
    #[command(subcommand)]
    Scenario(ScenarioCommand),
}

/// A scenario and its overrides.
#[derive(Debug, Clone, Args)]
pub struct ScenarioArgs {
    /// Override a field by its dotted key (repeatable), e.g. `--set plant.mass=500`. VALUE
    /// is a TOML value (number, boolean, string; a bare word is a string). SI units.
    #[arg(short, long = "set", value_name = "KEY=VALUE")]
    pub set: Vec<String>,
    /// Make a valve faulty (repeatable): `PATH:VALVE:KIND[=FACTOR][@AT]`, e.g.
    /// `--fault pa:3:stuck_closed@1.0` (valve 3 of PA, 0-based, never opens from 1 s on).
    /// KIND: stuck_closed, stuck_open, degraded[=FLOW_FACTOR] (default 0.5) or
    /// slow[=DELAY_FACTOR] (default 3); AT defaults to 0. Appended to the scenario's
    /// `faults`, after the --set overrides.
    #[arg(long = "fault", value_name = "PATH:VALVE:KIND[=FACTOR][@AT]")]
    pub fault: Vec<String>,
}

/// `dh simulate`.
#[derive(Debug, Clone, Args)]
pub struct SimulateArgs {
    /// A built-in scenario name (`dh scenario list`) or a .toml / .json file.
    #[arg(default_value = "paper-250kg")]
    pub scenario: String,
    /// Overrides.
    #[command(flatten)]
    pub overrides: ScenarioArgs,
    /// Output directory.
    #[arg(short, long, value_name = "DIR", default_value = "out/simulate")]
    pub out: PathBuf,
    /// Do not write the SVG plots.
    #[arg(long)]
    pub no_plots: bool,
}

/// `dh bode`.
#[derive(Debug, Clone, Args)]
pub struct BodeArgs {
    /// A built-in scenario name or a .toml / .json file (its outer loop is ignored).
    #[arg(default_value = "paper-force-1200mpa")]
    pub scenario: String,
    /// Overrides.
    #[command(flatten)]
    pub overrides: ScenarioArgs,
    /// Frequency grid MIN:MAX:N in rad/s, N points evenly spaced in log frequency.
    #[arg(long, value_name = "MIN:MAX:N", default_value = "10:600:25")]
    pub omega: String,
    /// Force reference amplitude (N). Default: the scenario's sine amplitude, else 2000.
    #[arg(long, value_name = "N")]
    pub amplitude: Option<f64>,
    /// Bisection steps refining the -90 degree crossing (0: interpolate on the grid; at
    /// most 64, when any bracket is down to adjacent floats).
    #[arg(long, value_name = "N", default_value_t = 8)]
    pub bisection_steps: usize,
    /// Least settling time before each fit (s); at least two periods are skipped.
    #[arg(long, value_name = "S", default_value_t = 0.1)]
    pub settle_time: f64,
    /// Least fitted time (s), in whole periods (at least 4).
    #[arg(long, value_name = "S", default_value_t = 0.2)]
    pub fit_time: f64,
    /// Output directory.
    #[arg(short, long, value_name = "DIR", default_value = "out/bode")]
    pub out: PathBuf,
}

/// `dh robust`.
#[derive(Debug, Clone, Args)]
pub struct RobustArgs {
    /// A scenario (built-in name or .toml / .json file) whose controller to analyse: its
    /// outer loop's linear model, K_Pvel from its velocity loop and, for a `position_pid`
    /// (or a plug-in loop with a position PID), the PID gains. The grid, nominal model and
    /// bounds stay the configuration's. Default: the configuration's controller.
    #[arg(value_name = "SCENARIO")]
    pub scenario: Option<String>,
    /// A robust-analysis configuration (TOML) to start from instead of the paper's.
    #[arg(long, value_name = "FILE")]
    pub config: Option<PathBuf>,
    /// Overrides of the robust configuration, not of the scenario, e.g. `--set mass_max=600`
    /// (repeatable); applied after the scenario's gains.
    #[arg(short, long = "set", value_name = "KEY=VALUE")]
    pub set: Vec<String>,
    /// Output directory.
    #[arg(short, long, value_name = "DIR", default_value = "out/robust")]
    pub out: PathBuf,
}

/// `dh sweep`.
#[derive(Debug, Clone, Args)]
pub struct SweepArgs {
    /// A built-in scenario name or a .toml / .json file.
    pub scenario: String,
    /// A varied key and its values: KEY=V1,V2,... or KEY=START:STOP:N (a grid: the sweep
    /// runs every combination), or KEY=uniform:LO:HI, KEY=normal:MEAN:SD,
    /// KEY=loguniform:LO:HI (random: --samples values). Repeatable.
    #[arg(long, value_name = "KEY=VALUES", required = true)]
    pub vary: Vec<String>,
    /// Overrides applied to every run.
    #[command(flatten)]
    pub overrides: ScenarioArgs,
    /// Monte Carlo: samples of the random keys, for every grid combination (1 to 100,000,
    /// the runs a sweep may have).
    #[arg(long, value_name = "N", allow_negative_numbers = true, value_parser = crate::commands::sweep::parse_samples)]
    pub samples: Option<usize>,
    /// Monte Carlo: the seed of the samples (default 0); the values depend on the seed, the
    /// sample index and the key only.
    #[arg(long, value_name = "S", allow_negative_numbers = true, value_parser = crate::commands::sweep::parse_seed)]
    pub seed: Option<u64>,
    /// Run only the K-th of N slices of the sweep: the runs whose index i has
    /// i mod N = K - 1 (`dh merge` joins them); 1 <= K <= N <= 100,000.
    #[arg(long, value_name = "K/N")]
    pub shard: Option<crate::commands::sweep::Shard>,
    /// The metric of sweep.svg (a column of sweep.csv).
    #[arg(long, value_name = "NAME", default_value = crate::commands::sweep_plot::DEFAULT_METRIC)]
    pub metric: String,
    /// Output directory.
    #[arg(short, long, value_name = "DIR", default_value = "out/sweep")]
    pub out: PathBuf,
    /// Do not write the SVG plots (a shard, `--shard K/N`, never writes them: `dh merge`
    /// draws the whole sweep).
    #[arg(long)]
    pub no_plots: bool,
}

/// `dh merge`.
#[derive(Debug, Clone, Args)]
pub struct MergeArgs {
    /// The shards' output directories (each with sweep.json and sweep.csv), in any order.
    #[arg(value_name = "DIR", required = true)]
    pub dirs: Vec<PathBuf>,
    /// Output directory of the whole sweep (not one of the shards').
    #[arg(short, long, value_name = "DIR", required = true)]
    pub out: PathBuf,
    /// The metric of sweep.svg. Default: the shards'.
    #[arg(long, value_name = "NAME")]
    pub metric: Option<String>,
    /// Do not write the SVG plots.
    #[arg(long)]
    pub no_plots: bool,
}

/// `dh compare`.
#[derive(Debug, Clone, Args)]
pub struct CompareArgs {
    /// Two or more built-in scenario names or .toml / .json files, each with a distinct
    /// `name`.
    #[arg(value_name = "SCENARIO", required = true)]
    pub scenarios: Vec<String>,
    /// Overrides applied to every scenario.
    #[command(flatten)]
    pub overrides: ScenarioArgs,
    /// Output directory.
    #[arg(short, long, value_name = "DIR", default_value = "out/compare")]
    pub out: PathBuf,
    /// Do not write compare.svg.
    #[arg(long)]
    pub no_plots: bool,
}

/// `dh faults`.
#[derive(Debug, Clone, Args)]
pub struct FaultsArgs {
    /// A built-in scenario name or a .toml / .json file, without faults.
    #[arg(default_value = "paper-250kg")]
    pub scenario: String,
    /// The fault kinds, comma-separated: stuck_closed, stuck_open, degraded[=FLOW_FACTOR]
    /// (default 0.5), slow[=DELAY_FACTOR] (default 3); e.g. `degraded=0.2,degraded=0.7`
    /// maps two severities.
    #[arg(long, value_name = "KINDS", default_value = "stuck_closed,stuck_open")]
    pub kind: String,
    /// The handling modes, comma-separated: none, known, identify.
    #[arg(long, value_name = "MODES", default_value = "none,known,identify")]
    pub handling: String,
    /// The onset of every fault (s).
    #[arg(long, value_name = "S", default_value_t = 0.5)]
    pub at: f64,
    /// Overrides applied to every run.
    #[command(flatten)]
    pub overrides: ScenarioArgs,
    /// Output directory.
    #[arg(short, long, value_name = "DIR", default_value = "out/faults")]
    pub out: PathBuf,
}

/// `dh reproduce`.
#[derive(Debug, Clone, Args)]
pub struct ReproduceArgs {
    /// Output directory.
    #[arg(short, long, value_name = "DIR", default_value = "out/reproduce")]
    pub out: PathBuf,
    /// Coarse grids and short horizons, for tests: about 0.2 s of CPU instead of the full
    /// run's 7 s (release build); the report says so and its numbers are not the paper
    /// comparison.
    #[arg(long)]
    pub quick: bool,
}

/// `dh scenario ...`.
#[derive(Debug, Clone, Subcommand)]
pub enum ScenarioCommand {
    /// List the built-in scenarios.
    List,
    /// Print a scenario as TOML (a built-in's file as shipped, to copy and edit).
    #[command(after_help = "\
Examples:
  dh scenario show paper-250kg > my.toml
  dh scenario show paper-250kg --resolved --set plant.mass=300")]
    Show {
        /// A built-in scenario name or a .toml / .json file.
        scenario: String,
        /// Print the resolved scenario instead: every default filled in, overrides applied.
        #[arg(long)]
        resolved: bool,
        /// Overrides (imply --resolved).
        #[command(flatten)]
        overrides: ScenarioArgs,
    },
    /// List every key of a scenario (every default included) with its value.
    Keys {
        /// A built-in scenario name or a .toml / .json file.
        #[arg(default_value = "paper-250kg")]
        scenario: String,
        /// Overrides.
        #[command(flatten)]
        overrides: ScenarioArgs,
    },
    /// Check a scenario: parse it, apply the overrides and validate every plug-in.
    Check {
        /// A built-in scenario name or a .toml / .json file.
        scenario: String,
        /// Overrides.
        #[command(flatten)]
        overrides: ScenarioArgs,
    },
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::CommandFactory;

    #[test]
    fn the_command_line_is_consistent() {
        Cli::command().debug_assert();
    }
}
