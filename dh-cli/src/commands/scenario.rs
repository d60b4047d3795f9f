//! `dh scenario list | show | keys | check`.

use crate::cli::ScenarioCommand;
use crate::keys::{display_value, leaves};
use crate::scenario::{builtin_description, Resolved, Source, BUILTINS};
use crate::ui::{print_line, print_text, Ui};

/// Runs a `dh scenario` command. These print to stdout even with `--quiet` (their output
/// is the point), except `check`, which then prints nothing on success.
pub fn run(cmd: ScenarioCommand, ui: &Ui) -> anyhow::Result<()> {
    match cmd {
        ScenarioCommand::List => {
            let w = BUILTINS.iter().map(|b| b.name.len()).max().unwrap_or(0);
            for b in BUILTINS {
                print_line(&format!("{:<w$}  {}", b.name, builtin_description(b)));
            }
        }
        ScenarioCommand::Show {
            scenario,
            resolved,
            overrides,
        } => {
            let sets = overrides.assignments()?;
            let src = Source::load(&scenario)?;
            if resolved || !sets.is_empty() {
                let r = Resolved::from_source(&src, &sets)?;
                print_text(&r.to_text()?);
            } else {
                // Parse it so that a broken file is reported, then print it as written.
                src.parse()?;
                print_text(&src.text);
                if !src.text.ends_with('\n') {
                    print_line("");
                }
            }
        }
        ScenarioCommand::Keys {
            scenario,
            overrides,
        } => {
            let sets = overrides.assignments()?;
            let r = Resolved::unchecked(&Source::load(&scenario)?, &sets)?;
            let all = leaves(&r.document);
            let w = all.iter().map(|(k, _)| k.len()).max().unwrap_or(0);
            for (k, v) in all {
                print_line(&format!("{k:<w$}  {}", display_value(&v)));
            }
        }
        ScenarioCommand::Check {
            scenario,
            overrides,
        } => {
            let sets = overrides.assignments()?;
            let (r, sim) = Resolved::load_built(&scenario, &sets)?;
            ui.say(format!(
                "scenario {} is valid: {} s to simulate",
                r.name,
                sim.duration()
            ));
        }
    }
    Ok(())
}
