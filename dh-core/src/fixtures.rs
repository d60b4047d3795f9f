//! Small deterministic helpers for tests, benches and examples: a pseudo-random generator
//! that gives the same sequence on every machine, and the measurements of a typical sample.
//!
//! ```
//! use dh_core::fixtures::{measurements, Lcg};
//!
//! let mut r = Lcg(7);
//! let m = measurements(10e6 * r.unit(), 5e6, 0.2, r.range(-0.3, 0.3));
//! assert!((0.0..10e6).contains(&m.pressure_a) && m.supply_pressure == 10e6);
//! assert_eq!(Lcg(7).unit(), Lcg(7).unit());
//! ```

use crate::Measurements;

/// A 64-bit linear congruential generator (the multiplier and increment of Knuth's MMIX):
/// the same sequence on every machine, for test inputs that need no statistical quality.
/// The field is the state; the first value comes from the state after one step.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Lcg(pub u64);

impl Lcg {
    /// Advances the state and returns it.
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self
            .0
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        self.0
    }

    /// A value in `[0, 1)`, from the top 53 bits of the next state.
    pub fn unit(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }

    /// A value in `[lo, hi)`: `lo + (hi - lo) * unit()`.
    pub fn range(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.unit()
    }
}

/// The measurements of chamber pressures `pa`, `pb` (Pa), position `x` (m) and velocity
/// `v` (m/s) at time 0, with the paper's 10 MPa supply and the tank at 0.
pub fn measurements(pa: f64, pb: f64, x: f64, v: f64) -> Measurements {
    Measurements {
        time: 0.0,
        position: x,
        velocity: v,
        pressure_a: pa,
        pressure_b: pb,
        supply_pressure: 10e6,
        tank_pressure: 0.0,
    }
}
