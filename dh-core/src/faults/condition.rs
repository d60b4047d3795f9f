//! What a controller knows of each valve: its condition, per DFCU and per four-way valve.

use super::ValveFault;
use crate::valve::{PerPath, MAX_VALVES};

/// What a controller knows of one valve: the flows it passes commanded open and commanded
/// closed, relative to its nominal flow, and whether it may be commanded.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ValveCondition {
    /// Flow when commanded open, relative to nominal (1 healthy, 0 stuck closed).
    pub open_flow: f64,
    /// Flow when commanded closed, relative to nominal (0 healthy, 1 stuck open).
    pub closed_flow: f64,
    /// Whether the controller may command the valve (false: it never does).
    pub usable: bool,
}

impl ValveCondition {
    /// A healthy valve.
    pub const HEALTHY: ValveCondition = ValveCondition {
        open_flow: 1.0,
        closed_flow: 0.0,
        usable: true,
    };

    /// Whether the valve is healthy.
    pub fn is_healthy(&self) -> bool {
        *self == Self::HEALTHY
    }
}

impl Default for ValveCondition {
    fn default() -> Self {
        Self::HEALTHY
    }
}

/// The condition of each valve of one DFCU (valve `i` at index `i`; at most
/// [`MAX_VALVES`]). Plain data, no allocation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DfcuConditions {
    /// Per valve.
    pub valves: [ValveCondition; MAX_VALVES],
}

impl Default for DfcuConditions {
    fn default() -> Self {
        Self {
            valves: [ValveCondition::HEALTHY; MAX_VALVES],
        }
    }
}

impl DfcuConditions {
    /// Whether every valve is healthy.
    pub fn is_healthy(&self) -> bool {
        self.valves.iter().all(ValveCondition::is_healthy)
    }
}

/// The condition of every valve of a four-way valve.
pub type ValveConditions = PerPath<DfcuConditions>;

/// Every valve healthy.
pub fn healthy_conditions() -> ValveConditions {
    PerPath::default()
}

/// The conditions of `faults` (each as [`ValveFault::condition`]); later faults of the
/// same valve override earlier ones.
pub fn conditions_of(faults: &[ValveFault]) -> ValveConditions {
    let mut c = healthy_conditions();
    for f in faults {
        c.get_mut(f.path).valves[f.valve] = f.condition();
    }
    c
}
