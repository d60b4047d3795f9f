//! Valve codings of the dh framework: equal-size (PNM), binary-coded (PCM) and custom digital
//! flow control units, and four-way valve presets. Each coding implements
//! [`dh_core::Valve`] and is registered for scenario files by its `type` tag
//! (`equal_size`, `binary`, `custom`).
//!
//! ```
//! use dh_core::DfcuTable;
//! use dh_valves::{Binary, EqualSize};
//!
//! let equal = DfcuTable::build(&EqualSize::paper()).unwrap();
//! assert_eq!(equal.len(), 17); // 0 ... 16 open valves
//! let binary = DfcuTable::build(&Binary::paper_4bit()).unwrap();
//! assert_eq!(binary.len(), 16); // codes 0 ... 15
//! // Binary code 5 passes five unit valves' flow.
//! let q1 = equal.flow(1, 10e6, 5e6);
//! assert!((binary.flow(5, 10e6, 5e6) - 5.0 * q1).abs() < 1e-15);
//! ```

pub mod codings;
pub mod dynamics;
pub mod four_way;

pub use codings::{Binary, Custom, CustomValve, EqualSize, ValveSpec};
pub use dynamics::ValveDynamics;
pub use four_way::{binary_4x4, paper_equal_4x16};
