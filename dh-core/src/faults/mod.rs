//! Valve faults: what a scenario lists ([`ValveFault`]), how the controller learns of them
//! ([`FaultHandling`]), what a controller knows about each valve ([`ValveCondition`]) and
//! how a DFCU's openings are realised by physical valves once some are faulty or when
//! the assignment circulates ([`DfcuRealisation`]).
//!
//! ## Faults in the plant
//!
//! A fault hits one valve of one DFCU (`path`, `valve`: 0-based, in the order the valve
//! description lists its elements: bit `i` of an opening code) at its onset `at` (s):
//!
//! | kind | the valve from the onset on |
//! |---|---|
//! | `stuck_closed` | stays closed whatever is commanded (an open valve closes over its ramp, from the onset) |
//! | `stuck_open` | stays open whatever is commanded (a closed valve opens over its ramp, from the onset) |
//! | `degraded` | passes `flow_factor` (in [0, 1), default 0.5) times its nominal flow when open |
//! | `slow` | waits `delay_factor` (>= 1, default 3) times its delay before each motion it has not started yet |
//!
//! The plant applies them ([`crate::Plant::apply_fault`]); the controller knows nothing of
//! them unless the scenario's [`FaultHandling`] tells it.
//!
//! ## What the controller knows
//!
//! A controller that takes faults into account ([`crate::ForceController::set_valve_conditions`])
//! is told the [`ValveCondition`] of every valve: the flow it passes when commanded open
//! and when commanded closed, relative to its nominal flow, and whether it may be
//! commanded at all. A stuck-closed valve passes nothing and a stuck-open one always
//! passes its flow (so it is in every prediction); neither is worth commanding. A slow
//! valve is treated as unavailable: it is never commanded (so it never moves), because
//! the one-step estimators do not model valve delays at all and a delay of 7.5 ms spans
//! two samples. A degraded valve stays available and enters every prediction with its
//! factor.
//!
//! ## Realising an opening
//!
//! A search chooses openings from the valve description's list (for the paper's
//! equal-size DFCU, opening `k` opens valves `0..k-1`: the paper's assignment). Valves
//! whose descriptions are identical are interchangeable, so [`DfcuRealisation`] realises
//! an opening as follows:
//!
//! * **paper assignment, with faults**: the commanded valves that may not be commanded are
//!   replaced by the lowest-numbered available valves identical to them that the opening
//!   does not already command; if there are none, they are dropped. With equal-size valves
//!   this re-codes which valves realise an opening (opening `k` with valve 3 stuck closed
//!   opens valves 0, 1, 2, 4, ..., k: still k valves), with binary valves the set of
//!   reachable flows shrinks. The opening's flow coefficient (per flow class) and its
//!   size `b^T u` (the valves commanded) are those of the realised valves, plus the flow of
//!   every stuck-open valve.
//! * **circulating assignment** (wear levelling, off by default): within every set of
//!   identical, available valves in the same condition, the number of valves the paper
//!   assignment opens is kept, but which ones circulates: first opened, first closed.
//!   The open valves of such a set are always a run of consecutive valves (cyclically) of
//!   the set: opening more extends the run at its end (the valves closed longest ago),
//!   closing fewer drops valves at its start (the valves opened longest ago); opening from
//!   all closed starts one valve past the last run's end (that valve waits one turn more),
//!   so that the runs do not keep the same boundaries and an identifier can tell
//!   neighbouring valves apart. The flow
//!   realised is the paper assignment's, and each sample switches exactly as many valves
//!   of the set as the paper assignment would (the difference of the counts), so the
//!   switches are spread over the set with none added.
//!
//! ## Where the code is
//!
//! | file | what |
//! |---|---|
//! | `faults/fault.rs` | a fault of the scenario ([`ValveFault`], [`FaultKind`]): its table, its command-line form, its validation |
//! | `faults/handling.rs` | `[fault_handling]`: how the controller learns of faults ([`FaultHandling`], [`FaultMode`]) |
//! | `faults/condition.rs` | what a controller knows of each valve ([`ValveCondition`], [`DfcuConditions`]) |
//! | `faults/identifier.rs` | the identifier's traits and its findings ([`FaultIdentifier`], [`IdentifiedFault`], [`ConsistentSet`]) |
//! | `faults/realise.rs` | realising an opening: re-coding around faults, the circulating assignment ([`DfcuRealisation`]) |
//! | `faults/run.rs` | a run's faults: onsets, `known` / `identify`, the report ([`FaultReport`]) |

mod condition;
mod fault;
mod handling;
mod identifier;
mod realise;
mod run;

pub use condition::{
    conditions_of, healthy_conditions, DfcuConditions, ValveCondition, ValveConditions,
};
pub use fault::{
    path_from_name, validate_faults, FaultKind, ValveFault, DEFAULT_DELAY_FACTOR,
    DEFAULT_FLOW_FACTOR,
};
pub use handling::{FaultHandling, FaultMode, DEFAULT_IDENTIFIER};
pub use identifier::{
    ConsistentSet, FaultIdentifier, FaultIdentifierConfig, IdentifiedFault, IdentifiedList,
    IdentifierContext, Suspect, MAX_CONSISTENT, MAX_IDENTIFIED,
};
pub use realise::{DfcuRealisation, DUPLICATE_SIZE};
pub(crate) use run::FaultRun;
pub use run::{FaultOutcome, FaultReport, Wear};

#[cfg(test)]
mod tests;
