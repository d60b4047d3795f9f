//! A third-party plug-in crate for dh, written against the public API only
//! (`dh::plugin`): one plug-in of each kind a controller designer writes.
//!
//! | kind | tag | type |
//! |---|---|---|
//! | valve (DFCU coding) | `fib_fibonacci` | [`Fibonacci`]: valves of 1, 2, 3, 5, 8, ... unit sizes |
//! | estimator | `fib_midpoint` | [`MidpointConfig`] builds [`Midpoint`] |
//! | force controller | `fib_switching_n_cand` | [`SwitchingNCandConfig`] builds [`SwitchingNCand`] |
//! | outer loop | `fib_pd_position` | [`PdPositionConfig`] builds [`PdPosition`] |
//!
//! Tags are prefixed with the crate's short name (`fib_`) so that they cannot clash with
//! dh's own or another crate's. The binary `dh-fib` is a complete `dh` that knows these
//! tags: its `main` calls [`link`] (so the linker keeps this crate and typetag sees its
//! registrations) and then `dh_cli::run()`.
//!
//! ```
//! use dh::plugin::*;
//!
//! dh_example_fibonacci::link();
//! let valve: Box<dyn Valve> = toml::from_str("type = \"fib_fibonacci\"\ncount = 5").unwrap();
//! let table = DfcuTable::build(valve.as_ref()).unwrap();
//! // 1 + 2 + 3 + 5 + 8 = 19 unit valves, every size 0..=19 reachable once.
//! assert_eq!(table.len(), 20);
//! ```

mod controller;
mod estimator;
mod outer;
mod valve;

pub use controller::{SwitchingNCand, SwitchingNCandConfig};
pub use estimator::{Midpoint, MidpointConfig};
pub use outer::{PdPosition, PdPositionConfig};
pub use valve::Fibonacci;

/// Call once (e.g. first thing in `main`) so that the linker keeps this crate: typetag
/// registers the plug-ins of every crate that is linked, and a crate nothing refers to is
/// not linked.
pub fn link() {}
