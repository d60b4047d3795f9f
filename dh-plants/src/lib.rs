//! Plants of the dh framework: the asymmetric cylinder driven by a digital four-way valve
//! ([`CylinderConfig`] builds a [`Cylinder`], eq 1 of the reference, with valve dynamics, hard end stops, a cavitation
//! floor and an encoder), its friction models ([`PaperFriction`] = eq 25,
//! [`ViscousFriction`], [`NoFriction`]) and loads ([`ConstantLoad`], [`SpringLoad`]).
//!
//! Each is a plug-in registered for scenario files by its `type` tag: `cylinder` for
//! [`dh_core::PlantConfig`]; `paper`, `viscous`, `none` for [`dh_core::FrictionModel`];
//! `constant`, `spring` for [`dh_core::LoadModel`].
//!
//! The cylinder integrates eq 1 with fixed-step RK4 (25 us by default), splitting steps at
//! the instants the valves start or end a motion. See `docs/plant.md` for the equations,
//! the end-stop and cavitation models and the convergence study.
//!
//! ```
//! use dh_core::{CylinderGeometry, PerPath, Plant, PlantConfig, PlantContext};
//! use dh_plants::CylinderConfig;
//!
//! let geometry = CylinderGeometry::paper();
//! let valve = dh_valves::paper_equal_4x16();
//! // The description validates and builds the running plant.
//! let mut plant = CylinderConfig::paper(250.0)
//!     .build(&PlantContext { geometry: &geometry, valve: &valve })
//!     .unwrap();
//!
//! // Open 8 valves P -> A and 8 valves B -> T: the piston extends once the valves have
//! // passed their 2.5 ms delay and 1 ms ramp.
//! plant.command(&PerPath { pa: 0xff, at: 0, pb: 0, bt: 0xff });
//! for _ in 0..100 {
//!     plant.advance(1e-3).unwrap(); // 0.1 s in 1 ms steps
//! }
//! let state = plant.state();
//! assert!(state.position > 0.2 && state.velocity > 0.0);
//! assert!((state.opening.pa - 0.5).abs() < 1e-12);
//! let reading = plant.sense(); // encoder-quantised position, exact pressures
//! assert!((reading.position - state.position).abs() <= 0.5e-5 + 1e-12);
//! ```

pub mod cylinder;
pub mod friction;
pub mod load;

pub use cylinder::{
    Cylinder, CylinderConfig, State, DEFAULT_ENCODER_RESOLUTION, DEFAULT_INTEGRATION_STEP,
};
pub use friction::{NoFriction, PaperFriction, ViscousFriction};
pub use load::{ConstantLoad, SpringLoad};
