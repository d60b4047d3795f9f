//! What the no-allocation tests step (`control_steps`, `fault_steps`): the paper's
//! cylinder, its equal-size 4 x 16 valve and the binary 4 x 4 one, and the two searches
//! built on them at the paper's 4 ms sample.

use dh::controllers::{ExhaustiveSearch, ExhaustiveSearchConfig, NCandSearch, NCandSearchConfig};
use dh::core::{ControlContext, CylinderGeometry, FourWayValve};
use dh::valves::{binary_4x4, paper_equal_4x16};

/// The paper's geometry and the two valves.
pub struct PaperSetup {
    /// The paper's cylinder.
    pub geometry: CylinderGeometry,
    /// Equal-size coding, 4 x 16 valves (the N_cand search's).
    pub equal: FourWayValve,
    /// Binary coding, 4 x 4 valves (the exhaustive search's).
    pub binary: FourWayValve,
}

impl PaperSetup {
    /// The paper's cylinder and both valves.
    pub fn new() -> Self {
        Self {
            geometry: CylinderGeometry::paper(),
            equal: paper_equal_4x16(),
            binary: binary_4x4(),
        }
    }

    /// The context of a controller on `valve` at the paper's 4 ms sample.
    pub fn ctx<'a>(&'a self, valve: &'a FourWayValve) -> ControlContext<'a> {
        ControlContext {
            geometry: &self.geometry,
            valve,
            sample_time: 4e-3,
        }
    }

    /// The N_cand = 6 search on the equal-size valve and the paper's exhaustive search on
    /// the binary one.
    pub fn searches(&self) -> (NCandSearch, ExhaustiveSearch) {
        let n_cand = NCandSearchConfig::new(6)
            .build_search(&self.ctx(&self.equal))
            .unwrap();
        let exhaustive = ExhaustiveSearchConfig::paper()
            .build_search(&self.ctx(&self.binary))
            .unwrap();
        (n_cand, exhaustive)
    }
}
