//! Four-way valve presets: one DFCU per path PA, AT, PB, BT.

use dh_core::{FourWayValve, PerPath};

use crate::codings::{Binary, EqualSize};

/// The paper's valve system: 4 x 16 equal miniature valves (1.3 l/min at 3.5 MPa each).
pub fn paper_equal_4x16() -> FourWayValve {
    PerPath::from_fn(|_| Box::new(EqualSize::paper()) as Box<dyn dh_core::Valve>)
}

/// The benchmark valve system: every DFCU binary-coded with 4 valves [1, 2, 4, 8] x the paper
/// valve: 2^16 four-way combinations, about the capacity of 16 equal valves.
pub fn binary_4x4() -> FourWayValve {
    PerPath::from_fn(|_| Box::new(Binary::paper_4bit()) as Box<dyn dh_core::Valve>)
}
