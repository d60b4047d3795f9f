//! `dh_cli`: the `dh` command line of the dh digital hydraulics framework, as a library.
//!
//! The `dh` binary is [`run()`]; a crate of one's own whose `main` calls it, and which links
//! its own plug-in crates, is a complete `dh` (every command, the built-in scenarios) that
//! also accepts that crate's plug-in `type` tags:
//!
//! ```no_run
//! // use my_plugins as _; // link the crate, so that typetag registers its tags
//! fn main() -> std::process::ExitCode {
//!     dh_cli::run()
//! }
//! ```
//!
//! Nothing here knows the built-in tags: scenarios are parsed by typetag's registry, the keys
//! of `--set` and `dh scenario keys` are those of the parsed document, and the "expected one
//! of" list of an unknown `type` is the registry's. This crate links dh's own plug-in crates
//! (`dh-valves`, `dh-plants`, `dh-controllers`), so their tags are always registered.
//!
//! | command | what it does | main outputs | library function |
//! |---|---|---|---|
//! | `dh simulate [SCENARIO]` | one closed-loop simulation | `summary.json`, `trace.csv`, plots | [`commands::simulate::simulate`] |
//! | `dh bode [SCENARIO]` | force-control frequency response, -90 degree bandwidth | `bode.json`, `bode.svg` | [`commands::bode::bode`] |
//! | `dh robust [SCENARIO]` | linear robust analysis of the outer loops | `robust.json`, plots | [`commands::robust::robust`] |
//! | `dh sweep SCENARIO --vary KEY=V1,V2` | a parameter grid or Monte Carlo samples, in parallel, whole or one shard | `sweep.csv`, `sweep.json`, `sweep.svg` | [`commands::sweep::sweep`] |
//! | `dh merge DIR... --out DIR` | the shards of a sweep joined | `sweep.csv`, `sweep.json`, `sweep.svg` | [`commands::merge::merge`] |
//! | `dh compare A B [C ...]` | scenarios side by side, with the controller's step times | `compare.json`, `compare.svg` | [`commands::compare::compare`] |
//! | `dh faults [SCENARIO]` | every single-valve fault under each fault-handling mode | `faults.json`, heat maps | [`commands::faults::fault_map`] |
//! | `dh reproduce` | every experiment of the paper, with a report | `report.html`, `report.md`, `results.json` | [`commands::reproduce::reproduce`] |
//! | `dh scenario list/show/keys/check` | the built-in scenarios and their keys | (stdout) | [`scenario`] |
//!
//! A scenario is a TOML or JSON document (built-ins are embedded from `dh-cli/scenarios/`)
//! that names each plug-in by its typetag `type`; `--set KEY=VALUE` overrides any field by
//! its dotted key, defaults included ([`scenario::load`], [`keys::apply_sets`]). Every
//! number is in SI units. Each experiment's result renders its files as [`output::Outputs`],
//! written once everything is computed into a temporary directory that replaces the output
//! directory as a whole ([`output_dir`]: marker, lock, exchange-rename, cleanup on signals).
//!
//! Exit status: 0 on success, 1 when a run fails (a simulation diverges, an output cannot
//! be written), 2 on bad input (command line, scenario, `--set`, a value that fails
//! validation, work beyond a documented limit, an output directory dh may not replace or
//! that another run is writing, a plug-in tag registered twice); bad input writes nothing;
//! 128 + the signal on SIGINT, SIGTERM or SIGHUP. See `docs/cli.md` and `docs/scenarios.md`.
//!
//! # Example
//!
//! ```
//! use std::process::ExitCode;
//!
//! // The command line, in-process.
//! assert_eq!(dh_cli::run_from(["dh", "scenario", "list"]), ExitCode::SUCCESS);
//! assert_eq!(dh_cli::run_from(["dh", "simulate", "no-such-scenario"]), ExitCode::from(2));
//!
//! // The same steps as library calls: load a built-in with an override, run it.
//! let resolved = dh_cli::scenario::load("paper-250kg", &["run.duration=0.05"]).unwrap();
//! let done = dh_cli::commands::simulate::simulate(resolved).unwrap();
//! assert_eq!(done.run.simulated_s, 0.05);
//! assert_eq!(done.summary().diagnostics.unwrap().controller.tag, "n_cand_search");
//! ```

// Link dh's plug-in crates: their typetag registrations run only if they are linked.
use dh_controllers as _;
use dh_plants as _;
use dh_valves as _;

use std::ffi::OsString;
use std::process::ExitCode;

use clap::Parser;

pub mod cli;
pub mod commands;
pub mod diagnostics;
pub mod energy;
pub mod error;
pub mod fuzzing;
pub mod keys;
pub mod montecarlo;
pub mod output;
pub mod output_dir;
pub mod plot;
pub mod report;
pub mod scenario;
pub mod stats;
pub mod timing;
pub mod ui;

/// Runs the `dh` command line from [`std::env::args_os`] and returns its exit status: what
/// the `dh` binary does. See [`run_from`]; in addition, SIGINT, SIGTERM and SIGHUP remove
/// the temporaries of an output being written and exit with 128 + the signal
/// ([`output_dir::install_signal_cleanup`]).
pub fn run() -> ExitCode {
    output_dir::install_signal_cleanup();
    run_from(std::env::args_os())
}

/// Runs the `dh` command line `args` (the first is the program name, as `argv[0]`): checks
/// the plug-in registry ([`dh_core::registry::check`]), parses the arguments, runs the
/// command and returns its exit status (0, 1 or [`error::EXIT_BAD_INPUT`]), printing the
/// summary to stdout and any error, as one line `error: ...`, to stderr. Never exits the
/// process; `--help` and `--version` print and return success.
pub fn run_from<I, T>(args: I) -> ExitCode
where
    I: IntoIterator<Item = T>,
    T: Into<OsString> + Clone,
{
    if let Err(e) = dh_core::registry::check() {
        ui::eprint_line(&format!("error: {e}"));
        return ExitCode::from(error::EXIT_BAD_INPUT);
    }
    let cli = match cli::Cli::try_parse_from(args) {
        Ok(cli) => cli,
        Err(e) => {
            // clap's own rendering and codes: help and version on stdout with 0, a usage
            // error on stderr with 2; help that could not be written, exit 1.
            if let Some(failed) = ui::print_clap(&e) {
                if e.exit_code() == 0 {
                    ui::eprint_line(&format!("error: {failed:#}"));
                    return ExitCode::FAILURE;
                }
            }
            return ExitCode::from(u8::try_from(e.exit_code()).unwrap_or(error::EXIT_BAD_INPUT));
        }
    };
    if let Some(jobs) = cli.jobs {
        let limit = ui::max_jobs();
        if jobs.get() > limit {
            ui::eprint_line(&format!(
                "error: invalid value for `--jobs`: {jobs} (at most {limit}: {} x the {} cores \
                 of this machine; more threads only contend)",
                ui::JOBS_PER_CORE,
                limit / ui::JOBS_PER_CORE
            ));
            return ExitCode::from(error::EXIT_BAD_INPUT);
        }
    }
    let ui = ui::Ui::new(cli.quiet, cli.no_progress, cli.jobs.map(|j| j.get()));
    // A failure of an earlier run in this process is not this one's.
    let _ = ui::take_stdout_error();
    let result = commands::run(cli.command, &ui);
    // Output that could not be written (`> /dev/full`) fails a command that succeeded.
    let result = match (result, ui::take_stdout_error()) {
        (Ok(()), Some(e)) => Err(e),
        (result, _) => result,
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            ui::eprint_line(&format!("error: {e:#}"));
            ExitCode::from(error::exit_code(&e))
        }
    }
}
