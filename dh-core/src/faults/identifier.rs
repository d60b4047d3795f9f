//! The online fault identifier's traits and what it reports: identified faults, the
//! consistent set of an unresolved detection, a list that never allocates.

use std::fmt::Debug;

use serde::{Deserialize, Serialize};

use super::fault::path_name;
use super::{FaultKind, ValveCondition};
use crate::control::{Diagnostics, Measurements};
use crate::error::Result;
use crate::geometry::CylinderGeometry;
use crate::valve::{FourWayValve, Path, ValveCommand, MAX_VALVES};

/// What an identifier is built against.
#[derive(Debug, Clone, Copy)]
pub struct IdentifierContext<'a> {
    /// The cylinder.
    pub geometry: &'a CylinderGeometry,
    /// The four-way valve description.
    pub valve: &'a FourWayValve,
    /// Controller sampling period (s): commands change only at its multiples.
    pub sample_time: f64,
    /// Sensor sampling period (s): the identifier observes at every sensor sample.
    pub sensor_period: f64,
    /// Whether the circulating assignment is on (`fault_handling.wear_levelling`): without
    /// it, valves the commands never tell apart stay indistinguishable, and an identifier
    /// may report the set of valves consistent with the data
    /// ([`IdentifiedFault::consistent_with`]).
    pub wear_levelling: bool,
}

/// The description of an online fault identifier (`[fault_handling.identifier]`, named by
/// its `type`), used under `fault_handling.mode = "identify"`.
#[typetag::serde(tag = "type")]
pub trait FaultIdentifierConfig: dyn_clone::DynClone + Send + Sync + Debug {
    /// Validates the description and builds the identifier.
    fn build(&self, ctx: &IdentifierContext<'_>) -> Result<Box<dyn FaultIdentifier>>;
}

dyn_clone::clone_trait_object!(FaultIdentifierConfig);

/// A valve an identifier found faulty.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct IdentifiedFault {
    /// The valve's path.
    #[serde(with = "path_name")]
    pub path: Path,
    /// The valve's index in its DFCU.
    pub valve: usize,
    /// What the identifier found.
    pub kind: FaultKind,
    /// When it found it (s).
    pub time_s: f64,
    /// The flow relative to nominal it estimated when commanded open (0 stuck closed).
    pub open_flow: f64,
    /// The flow relative to nominal it estimated when commanded closed (1 stuck open).
    pub closed_flow: f64,
    /// Empty when the data single this valve out. Otherwise the detection is unresolved:
    /// the smallest set of valves (with the fault each would have) that explain the data
    /// as well as this one, this one first; the controller is then told this valve's
    /// condition and not to command the others ([`IdentifiedFault::member_condition`]).
    #[serde(default)]
    pub consistent_with: ConsistentSet,
}

/// A valve and a fault it may have: a member of a [`ConsistentSet`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct Suspect {
    /// The valve's path.
    #[serde(with = "path_name")]
    pub path: Path,
    /// The valve's index in its DFCU.
    pub valve: usize,
    /// The fault it would have.
    pub kind: FaultKind,
}

/// The most members a [`ConsistentSet`] lists.
pub const MAX_CONSISTENT: usize = 16;

/// The valves an unresolved detection cannot tell apart: up to [`MAX_CONSISTENT`]
/// [`Suspect`]s in a fixed array (copying or filling it never allocates); serialized as a
/// list.
#[derive(Clone, Copy)]
pub struct ConsistentSet {
    len: usize,
    members: [Suspect; MAX_CONSISTENT],
}

impl ConsistentSet {
    /// The empty set (a resolved detection).
    pub const EMPTY: ConsistentSet = ConsistentSet {
        len: 0,
        members: [Suspect {
            path: Path::PA,
            valve: 0,
            kind: FaultKind::StuckClosed,
        }; MAX_CONSISTENT],
    };

    /// Appends `s` unless its valve is already listed; returns `false` if it was not
    /// added (listed, or the set full).
    pub fn push(&mut self, s: Suspect) -> bool {
        if self.len >= MAX_CONSISTENT || self.contains(s.path, s.valve) {
            return false;
        }
        self.members[self.len] = s;
        self.len += 1;
        true
    }

    /// Whether the valve `valve` of `path` is listed (with any kind).
    pub fn contains(&self, path: Path, valve: usize) -> bool {
        self.as_slice()
            .iter()
            .any(|m| m.path == path && m.valve == valve)
    }

    /// The members, in the order added.
    pub fn as_slice(&self) -> &[Suspect] {
        &self.members[..self.len]
    }

    /// Whether nothing is listed.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// How many are listed.
    pub fn len(&self) -> usize {
        self.len
    }
}

impl std::fmt::Debug for ConsistentSet {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_list().entries(self.as_slice()).finish()
    }
}

impl Default for ConsistentSet {
    fn default() -> Self {
        Self::EMPTY
    }
}

impl PartialEq for ConsistentSet {
    fn eq(&self, other: &Self) -> bool {
        self.as_slice() == other.as_slice()
    }
}

impl Serialize for ConsistentSet {
    fn serialize<S: serde::Serializer>(&self, s: S) -> std::result::Result<S::Ok, S::Error> {
        s.collect_seq(self.as_slice())
    }
}

impl<'de> Deserialize<'de> for ConsistentSet {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> std::result::Result<Self, D::Error> {
        let list = Vec::<Suspect>::deserialize(d)?;
        if list.len() > MAX_CONSISTENT {
            return Err(serde::de::Error::custom(format!(
                "at most {MAX_CONSISTENT} valves in `consistent_with`"
            )));
        }
        let mut set = Self::EMPTY;
        for m in list {
            set.push(m);
        }
        Ok(set)
    }
}

impl IdentifiedFault {
    /// What a controller told of an unresolved detection knows of a valve of its set
    /// (`consistent_with`) other than the reported one: that it is not to be commanded
    /// (so that whichever member is faulty, the predictions stay right: the reported one
    /// carries the fault's flow, the others stay closed), with its nominal flow.
    pub fn member_condition() -> ValveCondition {
        ValveCondition {
            open_flow: 1.0,
            closed_flow: 0.0,
            usable: false,
        }
    }

    /// What a controller told of it knows of the valve: a valve found stuck is not
    /// commanded, one found degraded enters the predictions with its estimated flow.
    pub fn condition(&self) -> ValveCondition {
        self.kind.condition(self.open_flow)
    }
}

/// The most faults an identifier or a run records: one per valve of the four DFCUs.
pub const MAX_IDENTIFIED: usize = 4 * MAX_VALVES;

/// A list of identified faults with room for [`MAX_IDENTIFIED`], reserved once: pushing
/// never allocates, and a clone keeps the room (a plain `Vec` clone would not).
#[derive(Debug, PartialEq)]
pub struct IdentifiedList(Vec<IdentifiedFault>);

impl IdentifiedList {
    /// An empty list with room for [`MAX_IDENTIFIED`] faults.
    pub fn new() -> Self {
        Self(Vec::with_capacity(MAX_IDENTIFIED))
    }

    /// Appends `fault`; returns `false` (dropping it) if the list is full.
    pub fn push(&mut self, fault: IdentifiedFault) -> bool {
        if self.0.len() >= MAX_IDENTIFIED {
            return false;
        }
        self.0.push(fault);
        true
    }

    /// Forgets every fault, keeping the room.
    pub fn clear(&mut self) {
        self.0.clear();
    }

    /// The faults, in the order pushed.
    pub fn as_slice(&self) -> &[IdentifiedFault] {
        &self.0
    }
}

impl Default for IdentifiedList {
    fn default() -> Self {
        Self::new()
    }
}

impl Clone for IdentifiedList {
    fn clone(&self) -> Self {
        let mut v = Vec::with_capacity(MAX_IDENTIFIED.max(self.0.len()));
        v.extend_from_slice(&self.0);
        Self(v)
    }
}

/// Estimates the condition of the valves from what the controller sees (the runtime
/// built by a [`FaultIdentifierConfig`]).
pub trait FaultIdentifier: dyn_clone::DynClone + Send + Sync + Debug {
    /// Takes one sensor sample: the measurements (`m.time` is the sample time; the
    /// velocity is the filter's) and the command in force, issued at the last control
    /// sample at or before `m.time`. Must not allocate.
    fn observe(&mut self, m: &Measurements, command: &ValveCommand);

    /// The faults identified so far, in the order found; entries are only ever appended.
    fn identified(&self) -> &[IdentifiedFault];

    /// Named numbers about its work so far, reported under `faults.identifier` in `summary.json`.
    fn diagnostics(&self) -> Diagnostics {
        Diagnostics::new()
    }
}

dyn_clone::clone_trait_object!(FaultIdentifier);
