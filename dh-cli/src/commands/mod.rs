//! The commands: each parses its arguments, computes every result, renders every file and
//! only then writes them (so bad input leaves nothing behind) and prints a summary.

pub mod bode;
pub mod compare;
pub mod faults;
pub mod merge;
pub mod reproduce;
pub mod robust;
pub mod scenario;
pub mod simulate;
pub mod sweep;
pub mod sweep_plot;

use crate::cli::Command;
use crate::ui::Ui;

/// Runs `command`.
pub fn run(command: Command, ui: &Ui) -> anyhow::Result<()> {
    match command {
        Command::Simulate(a) => simulate::run(a, ui),
        Command::Bode(a) => bode::run(a, ui),
        Command::Robust(a) => robust::run(a, ui),
        Command::Sweep(a) => sweep::run(a, ui),
        Command::Merge(a) => merge::run(a, ui),
        Command::Compare(a) => compare::run(a, ui),
        Command::Faults(a) => faults::run(a, ui),
        Command::Reproduce(a) => reproduce::run(a, ui),
        Command::Scenario(c) => scenario::run(c, ui),
    }
}
