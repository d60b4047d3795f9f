//! `dh`: the command line of the dh digital hydraulics framework.
//!
//! It runs the framework's experiments on *scenarios* and writes their results as files:
//!
//! | command | what it does | main outputs |
//! |---|---|---|
//! | `dh simulate [SCENARIO]` | one closed-loop simulation | `summary.json`, `trace.csv`, plots |
//! | `dh bode [SCENARIO]` | force-control frequency response, -90 degree bandwidth | `bode.json`, `bode.svg` |
//! | `dh robust [SCENARIO]` | linear robust analysis of the outer loops | `robust.json`, plots |
//! | `dh sweep SCENARIO --vary KEY=V1,V2` | a parameter grid, in parallel | `sweep.csv`, `sweep.json` |
//! | `dh reproduce` | every experiment of the paper, with a report | `report.html`, `report.md`, `results.json` |
//! | `dh scenario list/show/keys/check` | the built-in scenarios and their keys | (stdout) |
//!
//! A scenario is a TOML or JSON document (built-ins are embedded from `dh-cli/scenarios/`)
//! that names each plug-in by its typetag `type`; `--set KEY=VALUE` overrides any field by
//! its dotted key, defaults included. Every number is in SI units.
//!
//! Exit status: 0 on success, 1 when a run fails (a simulation diverges, an output cannot
//! be written), 2 on bad input (command line, scenario, `--set`, a value that fails
//! validation); bad input writes nothing. See `docs/cli.md` and `docs/scenarios.md`.
//!
//! The binary links every plug-in crate so that their typetag registries are populated.

// Link the plug-in crates: their typetag registrations run only if they are linked.
use dh_controllers as _;
use dh_plants as _;
use dh_valves as _;

use std::process::ExitCode;

use clap::Parser;

pub mod cli;
pub mod commands;
pub mod error;
pub mod keys;
pub mod output;
pub mod plot;
pub mod report;
pub mod scenario;
pub mod ui;

fn main() -> ExitCode {
    let cli = cli::Cli::parse();
    let ui = ui::Ui::new(cli.quiet, cli.no_progress, cli.jobs.map(|j| j.get()));
    match commands::run(cli.command, &ui) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::from(error::exit_code(&e))
        }
    }
}
