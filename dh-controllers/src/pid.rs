//! The modified PID of eq 24, the gains shared by the position loop of a simulation
//! ([`crate::PositionPidConfig`], which discretises it) and the linear robust analysis
//! ([`crate::linear`], which evaluates its frequency response, [`ModifiedPid::response`]).
//!
//! The type is [`dh_core::ModifiedPid`], re-exported here: dh-core defines it so that an
//! outer loop's linear model ([`dh_core::LinearOuterLoop`]) can hold it.
//!
//! ```
//! use dh_controllers::ModifiedPid;
//!
//! let pid = ModifiedPid::paper();
//! assert!(pid.validate().is_ok());
//! let e = ModifiedPid { kd: 0.4, tau_d: 0.0, ..pid }.validate().unwrap_err();
//! assert_eq!(e.field(), Some("tau_d"));
//! ```
//!
//! ## Reference
//! Linjama, Huova, Huhtala (2016), eq 24 and Example 3.

pub use dh_core::pid::ModifiedPid;
