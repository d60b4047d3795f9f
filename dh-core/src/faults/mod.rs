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

use std::fmt::Debug;

use serde::{Deserialize, Serialize};

use crate::control::{Diagnostics, Measurements};
use crate::error::{check_range, DhError, Result};
use crate::geometry::CylinderGeometry;
use crate::valve::{DfcuTable, FourWayValve, Path, PerPath, ValveCommand, MAX_VALVES};

mod run;

pub(crate) use run::FaultRun;
pub use run::{FaultOutcome, FaultReport, Wear};

/// The default `flow_factor` of a `degraded` fault: half the nominal flow.
pub const DEFAULT_FLOW_FACTOR: f64 = 0.5;
/// The default `delay_factor` of a `slow` fault: three times the nominal delay.
pub const DEFAULT_DELAY_FACTOR: f64 = 3.0;

/// What is wrong with a faulty valve.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum FaultKind {
    /// Never opens.
    StuckClosed,
    /// Never closes.
    StuckOpen,
    /// Passes `flow_factor` times its nominal flow when open.
    Degraded,
    /// Waits `delay_factor` times its delay before moving.
    Slow,
}

impl FaultKind {
    /// Every kind, in the order of the documentation.
    pub const ALL: [FaultKind; 4] = [
        FaultKind::StuckClosed,
        FaultKind::StuckOpen,
        FaultKind::Degraded,
        FaultKind::Slow,
    ];

    /// The name used in scenario files (`stuck_closed`).
    pub fn name(self) -> &'static str {
        match self {
            FaultKind::StuckClosed => "stuck_closed",
            FaultKind::StuckOpen => "stuck_open",
            FaultKind::Degraded => "degraded",
            FaultKind::Slow => "slow",
        }
    }

    /// The kind called `name` (`stuck_closed`, ...).
    pub fn from_name(name: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|k| k.name() == name)
    }

    /// What a controller that knows of a fault of this kind knows of the valve:
    /// `degraded_open_flow` is the open flow relative to nominal of a `degraded` valve (the
    /// fault's flow factor, or an identifier's estimate); the other kinds ignore it. A
    /// stuck valve is not commanded, a degraded one enters the predictions with that flow,
    /// and a slow one is treated as unavailable: never commanded, so it never moves.
    pub fn condition(self, degraded_open_flow: f64) -> ValveCondition {
        match self {
            FaultKind::StuckClosed => ValveCondition {
                open_flow: 0.0,
                closed_flow: 0.0,
                usable: false,
            },
            FaultKind::StuckOpen => ValveCondition {
                open_flow: 1.0,
                closed_flow: 1.0,
                usable: false,
            },
            FaultKind::Degraded => ValveCondition {
                open_flow: degraded_open_flow,
                closed_flow: 0.0,
                usable: true,
            },
            FaultKind::Slow => ValveCondition {
                open_flow: 1.0,
                closed_flow: 0.0,
                usable: false,
            },
        }
    }
}

/// Splits `text` at the first `sep` into what stands before it and the number after it
/// (`None` without `sep`); `not_a_number` words the error from the text after `sep`.
fn split_number(
    text: &str,
    sep: char,
    not_a_number: impl FnOnce(&str) -> String,
) -> std::result::Result<(&str, Option<f64>), String> {
    match text.split_once(sep) {
        Some((before, number)) => match number.trim().parse() {
            Ok(n) => Ok((before, Some(n))),
            Err(_) => Err(not_a_number(number)),
        },
        None => Ok((text, None)),
    }
}

/// A path by its scenario-file name (`pa`), for serde.
mod path_name {
    use super::Path;
    use serde::{Deserialize, Deserializer, Serializer};

    pub fn serialize<S: Serializer>(p: &Path, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(p.name())
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Path, D::Error> {
        let name = String::deserialize(d)?;
        super::path_from_name(&name).ok_or_else(|| {
            serde::de::Error::custom(format!(
                "unknown path `{name}`, expected one of `pa`, `at`, `pb`, `bt`"
            ))
        })
    }
}

/// The path called `name` (`pa`, `at`, `pb`, `bt`; upper case accepted).
pub fn path_from_name(name: &str) -> Option<Path> {
    Path::ALL
        .into_iter()
        .find(|p| p.name().eq_ignore_ascii_case(name))
}

/// One valve fault of a scenario (a `[[faults]]` table):
///
/// ```toml
/// [[faults]]
/// path = "pa"            # pa | at | pb | bt
/// valve = 3              # 0-based, as the valve description lists its elements
/// kind = "stuck_closed"  # stuck_closed | stuck_open | degraded | slow
/// at = 1.0               # onset (s), default 0
/// ```
///
/// `flow_factor` (degraded only, in [0, 1), default 0.5) and `delay_factor` (slow only,
/// >= 1, default 3) may be given with their kind.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ValveFault {
    /// The flow path of the faulty valve's DFCU.
    #[serde(with = "path_name")]
    pub path: Path,
    /// The valve's 0-based index in its DFCU (bit `valve` of an opening code).
    pub valve: usize,
    /// What is wrong.
    pub kind: FaultKind,
    /// Onset (s), >= 0. Default 0: faulty from the start.
    #[serde(default)]
    pub at: f64,
    /// Flow when open relative to nominal, in [0, 1), for `degraded`. Default 0.5.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub flow_factor: Option<f64>,
    /// Delay relative to nominal, >= 1, for `slow`. Default 3.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub delay_factor: Option<f64>,
}

impl ValveFault {
    /// A fault of `kind` on valve `valve` of `path` from `at` (s), default factors.
    pub fn new(path: Path, valve: usize, kind: FaultKind, at: f64) -> Self {
        Self {
            path,
            valve,
            kind,
            at,
            flow_factor: None,
            delay_factor: None,
        }
    }

    /// Parses the command-line form `PATH:VALVE:KIND[=FACTOR][@AT]`, e.g.
    /// `pa:3:stuck_closed@1.0` or `bt:0:degraded=0.3@0.5` (the factor is the kind's
    /// `flow_factor` or `delay_factor`). Checks the syntax only; [`validate`](Self::validate)
    /// checks the values against the valve.
    pub fn parse(text: &str) -> std::result::Result<Self, String> {
        let form = "expected PATH:VALVE:KIND[=FACTOR][@AT], e.g. `pa:3:stuck_closed@1.0`";
        let (body, at) = split_number(text, '@', |a| {
            format!("`{text}`: the onset `{a}` is not a number; {form}")
        })?;
        let at = at.unwrap_or(0.0);
        let parts: Vec<&str> = body.split(':').map(str::trim).collect();
        let [path, valve, kind] = parts[..] else {
            return Err(format!("`{text}`: {form}"));
        };
        let path = path_from_name(path).ok_or_else(|| {
            format!("`{text}`: unknown path `{path}`, expected one of pa, at, pb, bt")
        })?;
        let valve: usize = valve
            .parse()
            .map_err(|_| format!("`{text}`: the valve `{valve}` is not a 0-based index; {form}"))?;
        let (kind, factor) = split_number(kind, '=', |f| {
            format!("`{text}`: the factor `{f}` is not a number")
        })?;
        let kind = kind.trim();
        let kind = FaultKind::from_name(kind).ok_or_else(|| {
            format!(
                "`{text}`: unknown kind `{kind}`, expected one of stuck_closed, stuck_open, \
                 degraded, slow"
            )
        })?;
        let mut fault = Self::new(path, valve, kind, at);
        match (kind, factor) {
            (_, None) => {}
            (FaultKind::Degraded, f) => fault.flow_factor = f,
            (FaultKind::Slow, f) => fault.delay_factor = f,
            (k, Some(_)) => {
                return Err(format!(
                    "`{text}`: a `{}` fault takes no factor (only degraded=FLOW_FACTOR and \
                     slow=DELAY_FACTOR do)",
                    k.name()
                ))
            }
        }
        Ok(fault)
    }

    /// The flow factor of a `degraded` fault (1 for the other kinds).
    pub fn flow_factor(&self) -> f64 {
        match self.kind {
            FaultKind::Degraded => self.flow_factor.unwrap_or(DEFAULT_FLOW_FACTOR),
            _ => 1.0,
        }
    }

    /// The delay factor of a `slow` fault (1 for the other kinds).
    pub fn delay_factor(&self) -> f64 {
        match self.kind {
            FaultKind::Slow => self.delay_factor.unwrap_or(DEFAULT_DELAY_FACTOR),
            _ => 1.0,
        }
    }

    /// Checks the fault against the valve's `tables`: the valve exists, the onset is finite
    /// and >= 0, a factor is given only with its kind and lies in its range. Errors name
    /// the field (`valve`, `flow_factor`); the caller adds the place (`faults[0]`).
    pub fn validate(&self, tables: &PerPath<DfcuTable>) -> Result<()> {
        let n = tables.get(self.path).elements.len();
        if self.valve >= n {
            return Err(DhError::InvalidParameter {
                field: "valve".to_owned(),
                value: self.valve as f64,
                reason: format!(
                    "the DFCU of path {} has {n} valves, numbered 0 to {}",
                    self.path.name(),
                    n - 1
                ),
            });
        }
        if !(self.at.is_finite() && self.at >= 0.0) {
            return Err(DhError::InvalidParameter {
                field: "at".to_owned(),
                value: self.at,
                reason: "the onset must be finite and >= 0 s".to_owned(),
            });
        }
        self.check_factor("flow_factor", self.flow_factor, FaultKind::Degraded, |f| {
            check_range("flow_factor", f, 0.0, 1.0, false)
        })?;
        self.check_factor("delay_factor", self.delay_factor, FaultKind::Slow, |d| {
            if d.is_finite() && d >= 1.0 {
                Ok(())
            } else {
                Err(DhError::InvalidParameter {
                    field: "delay_factor".to_owned(),
                    value: d,
                    reason: "must be finite and >= 1".to_owned(),
                })
            }
        })
    }

    /// Checks the factor `field` (`flow_factor`), which only a fault of kind `owner` may
    /// give: refused on another kind, checked by `check` on `owner`.
    fn check_factor(
        &self,
        field: &str,
        factor: Option<f64>,
        owner: FaultKind,
        check: impl FnOnce(f64) -> Result<()>,
    ) -> Result<()> {
        match factor {
            None => Ok(()),
            Some(f) if self.kind == owner => check(f),
            Some(_) => Err(DhError::InvalidConfig {
                field: field.to_owned(),
                reason: format!(
                    "only a `{}` fault has a {}, not a `{}` one",
                    owner.name(),
                    field.replace('_', " "),
                    self.kind.name()
                ),
            }),
        }
    }

    /// What a controller told of this fault knows of the valve.
    pub fn condition(&self) -> ValveCondition {
        self.kind.condition(self.flow_factor())
    }

    /// The fault as `PATH:VALVE:KIND[=FACTOR]@AT`, the command-line form.
    pub fn display(&self) -> String {
        let factor = match (self.kind, self.flow_factor, self.delay_factor) {
            (FaultKind::Degraded, Some(f), _) | (FaultKind::Slow, _, Some(f)) => format!("={f}"),
            _ => String::new(),
        };
        format!(
            "{}:{}:{}{factor}@{}",
            self.path.name(),
            self.valve,
            self.kind.name(),
            self.at
        )
    }
}

/// Checks every fault of a scenario against its valve tables; errors name the fault
/// (`faults[1].valve`).
pub fn validate_faults(faults: &[ValveFault], tables: &PerPath<DfcuTable>) -> Result<()> {
    for (i, f) in faults.iter().enumerate() {
        f.validate(tables)
            .map_err(|e| e.within(&format!("faults[{i}]")))?;
        if let Some(j) = faults[..i]
            .iter()
            .position(|g| g.path == f.path && g.valve == f.valve)
        {
            return Err(DhError::InvalidConfig {
                field: format!("faults[{i}]"),
                reason: format!(
                    "valve {} of path {} already has a fault (faults[{j}]); one fault per valve",
                    f.valve,
                    f.path.name()
                ),
            });
        }
    }
    Ok(())
}

/// How the controller learns of valve faults (`fault_handling.mode`).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum FaultMode {
    /// It does not: the controller assumes every valve healthy (the paper's controller).
    #[default]
    None,
    /// It is told each fault at its onset.
    Known,
    /// An identifier estimates the valves' condition from the measurements and tells the
    /// controller the faults it finds.
    Identify,
}

impl FaultMode {
    /// Every mode.
    pub const ALL: [FaultMode; 3] = [FaultMode::None, FaultMode::Known, FaultMode::Identify];

    /// The name used in scenario files (`known`).
    pub fn name(self) -> &'static str {
        match self {
            FaultMode::None => "none",
            FaultMode::Known => "known",
            FaultMode::Identify => "identify",
        }
    }

    /// The mode called `name`.
    pub fn from_name(name: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|m| m.name() == name)
    }
}

/// What the controller does about valve faults, and how its valves are assigned (the
/// scenario's `[fault_handling]` table):
///
/// ```toml
/// [fault_handling]
/// mode = "known"          # none | known | identify
/// wear_levelling = true   # circulate equal valves (default: on for identify, else off)
/// ```
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct FaultHandling {
    /// How the controller learns of faults. Default `none`.
    pub mode: FaultMode,
    /// The circulating assignment of identical valves (first opened, first closed). Default
    /// (absent): on under `identify`, which needs every valve exercised, else off.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub wear_levelling: Option<bool>,
    /// The identifier of `identify`. Default (absent): the built-in `flow_balance`
    /// identifier of `dh-controllers` with its defaults.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub identifier: Option<Box<dyn FaultIdentifierConfig>>,
}

/// The tag of the identifier `identify` uses when the scenario names none.
pub const DEFAULT_IDENTIFIER: &str = "flow_balance";

impl FaultHandling {
    /// Whether the circulating assignment is on.
    pub fn wear_levelling(&self) -> bool {
        self.wear_levelling
            .unwrap_or(self.mode == FaultMode::Identify)
    }

    /// Whether everything is at its default (nothing about faults asked for).
    pub fn is_default(&self) -> bool {
        self.mode == FaultMode::None && self.wear_levelling.is_none() && self.identifier.is_none()
    }

    /// The identifier's description: the scenario's, else [`DEFAULT_IDENTIFIER`] with its
    /// defaults, from the registry (an error naming `identifier` if it is not linked).
    pub fn identifier_config(&self) -> Result<Box<dyn FaultIdentifierConfig>> {
        if let Some(c) = &self.identifier {
            return Ok(c.clone());
        }
        serde_json::from_value(serde_json::json!({ "type": DEFAULT_IDENTIFIER })).map_err(|e| {
            DhError::InvalidConfig {
                field: "identifier".to_owned(),
                reason: format!(
                    "`identify` needs an identifier; none is given and the built-in \
                     `{DEFAULT_IDENTIFIER}` is not available ({e})"
                ),
            }
        })
    }
}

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

    /// Named numbers about its work so far, reported under `diagnostics.identifier`.
    fn diagnostics(&self) -> Diagnostics {
        Diagnostics::new()
    }
}

dyn_clone::clone_trait_object!(FaultIdentifier);

/// The size `b^T u` given to an opening that the valves realise exactly as an earlier
/// opening of the table (its code is the same once faulty valves are replaced): so large
/// that no search keeps or chooses it (1e6 valves: 1e10 Pa in eq 7 and 2e6 N in eq 8 at
/// the paper's weights), finite so that the searches' bounds stay usable.
pub const DUPLICATE_SIZE: f64 = 1e6;

/// One set of interchangeable valves under the circulating assignment: its members are
/// `members[offset..offset + len]`; the open ones are the `open` members from `start` on,
/// cyclically.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Ring {
    offset: usize,
    len: usize,
    start: usize,
    open: usize,
    mask: u64,
}

/// How the openings of one DFCU are realised by its physical valves: the paper assignment
/// re-coded around the known faults, optionally circulating (see the [module](self)).
///
/// Built once per DFCU ([`new`](Self::new), which allocates);
/// [`set_conditions`](Self::set_conditions) and [`realise`](Self::realise) do not allocate.
#[derive(Debug, Clone, PartialEq)]
pub struct DfcuRealisation {
    /// Nominal codes of the openings.
    codes: Vec<u64>,
    /// Realised code of each opening under the paper assignment with the present faults.
    realised: Vec<u64>,
    /// Scratch for finding openings realised alike: (realised code, opening).
    order: Reserved<(u64, usize)>,
    /// Valves with identical descriptions, as masks (one per valve: the mask of its set).
    identical: Vec<u64>,
    /// Flow class index of each valve in the table's classes.
    class_of: Vec<usize>,
    conditions: DfcuConditions,
    usable: u64,
    /// The circulating assignment: on, its rings, their members, and the mask of every
    /// valve in a ring.
    rotate: bool,
    rings: Reserved<Ring>,
    members: Reserved<usize>,
    ring_mask: u64,
    /// The last code realised (the valves commanded open now).
    last: u64,
}

impl DfcuRealisation {
    /// The realisation of `table`'s openings: every valve healthy, the paper assignment.
    pub fn new(table: &DfcuTable) -> Self {
        let n = table.elements.len();
        let identical = (0..n)
            .map(|i| {
                (0..n)
                    .filter(|&j| table.elements[j] == table.elements[i])
                    .fold(0u64, |m, j| m | 1 << j)
            })
            .collect();
        let class_of = table
            .elements
            .iter()
            .map(|e| {
                table
                    .classes
                    .iter()
                    .position(|c| *c == e.class)
                    .unwrap_or(0)
            })
            .collect();
        let mut r = Self {
            codes: table.codes.clone(),
            realised: table.codes.clone(),
            order: Reserved::with_capacity(table.codes.len()),
            identical,
            class_of,
            conditions: DfcuConditions::default(),
            usable: all_valves(n),
            rotate: false,
            rings: Reserved::with_capacity(n),
            members: Reserved::with_capacity(n),
            ring_mask: 0,
            last: 0,
        };
        r.build_rings();
        r
    }

    /// The present conditions.
    pub fn conditions(&self) -> &DfcuConditions {
        &self.conditions
    }

    /// Takes `conditions` and rewrites `table` (the table this realisation was built from,
    /// with its nominal codes) in place: each opening's summed coefficients and size are
    /// those of the valves that realise it, plus the flow of every valve that flows when
    /// closed. With every valve healthy the table is bit for bit the one
    /// [`DfcuTable::build`] made. Does not allocate.
    pub fn set_conditions(&mut self, table: &mut DfcuTable, conditions: &DfcuConditions) {
        let n = table.elements.len();
        self.conditions = *conditions;
        self.usable = (0..n)
            .filter(|&i| conditions.valves[i].usable)
            .fold(0u64, |m, i| m | 1 << i);
        let nc = table.classes.len();
        for j in 0..self.codes.len() {
            let code = self.paper_code(self.codes[j]);
            self.realised[j] = code;
            let row = &mut table.coefficients[j * nc..(j + 1) * nc];
            row.fill(0.0);
            let mut size = 0.0;
            for (i, e) in table.elements.iter().enumerate() {
                let c = &conditions.valves[i];
                if code >> i & 1 == 1 {
                    row[self.class_of[i]] += e.flow_coefficient * c.open_flow;
                    size += e.size;
                } else if c.closed_flow != 0.0 {
                    row[self.class_of[i]] += e.flow_coefficient * c.closed_flow;
                }
            }
            table.sizes[j] = size;
        }
        // An opening realised by the same valves as an earlier one is the same candidate
        // twice: it keeps its place in the table, with a size no search chooses.
        self.order.clear();
        self.order
            .extend(self.realised.iter().copied().zip(0..self.codes.len()));
        self.order.sort_unstable();
        for w in 1..self.order.len() {
            if self.order[w].0 == self.order[w - 1].0 {
                table.sizes[self.order[w].1] = DUPLICATE_SIZE;
            }
        }
        self.build_rings();
    }

    /// Turns the circulating assignment on or off (it starts from the valves open now).
    pub fn set_rotation(&mut self, on: bool) {
        self.rotate = on;
        self.build_rings();
    }

    /// Whether the circulating assignment is on.
    pub fn rotation(&self) -> bool {
        self.rotate
    }

    /// The code of opening `j` under the paper assignment with the present faults.
    pub fn paper(&self, j: usize) -> u64 {
        self.realised[j]
    }

    /// The code that realises opening `j` now: the paper assignment's, circulated when the
    /// circulating assignment is on (then it also advances the rings). Does not allocate.
    #[inline]
    pub fn realise(&mut self, j: usize) -> u64 {
        let paper = self.realised[j];
        if !self.rotate || self.rings.is_empty() {
            self.last = paper;
            return paper;
        }
        let mut code = paper & !self.ring_mask;
        for ring in self.rings.iter_mut() {
            let m = (paper & ring.mask).count_ones() as usize;
            if m < ring.open {
                ring.start = (ring.start + ring.open - m) % ring.len;
            } else if ring.open == 0 && m > 0 {
                // Opening from all closed: one valve further on, so that the runs of open
                // valves do not keep the same boundaries (neighbours are told apart).
                ring.start = (ring.start + 1) % ring.len;
            }
            ring.open = m;
            for k in 0..m {
                code |= 1 << self.members[ring.offset + (ring.start + k) % ring.len];
            }
        }
        self.last = code;
        code
    }

    /// The paper code of nominal `code` under the present conditions.
    fn paper_code(&self, code: u64) -> u64 {
        let mut r = code & self.usable;
        let mut missing = code & !self.usable;
        while missing != 0 {
            let i = missing.trailing_zeros() as usize;
            missing &= missing - 1;
            let spare = self.identical[i] & self.usable & !code & !r;
            if spare != 0 {
                r |= 1 << spare.trailing_zeros();
            }
        }
        r
    }

    /// The rings of the circulating assignment: sets of at least two identical, usable
    /// valves in the same condition; the valves open now come first, so the rings start
    /// from the present state.
    fn build_rings(&mut self) {
        self.rings.clear();
        self.members.clear();
        self.ring_mask = 0;
        let n = self.identical.len();
        let mut seen = 0u64;
        for i in 0..n {
            if seen >> i & 1 == 1 || self.usable >> i & 1 == 0 {
                continue;
            }
            let cond = self.conditions.valves[i];
            let mask = (0..n)
                .filter(|&j| {
                    self.identical[i] >> j & 1 == 1
                        && self.usable >> j & 1 == 1
                        && self.conditions.valves[j] == cond
                })
                .fold(0u64, |m, j| m | 1 << j);
            seen |= mask;
            let len = mask.count_ones() as usize;
            if len < 2 {
                continue;
            }
            let offset = self.members.len();
            let open_now = mask & self.last;
            for j in 0..n {
                if open_now >> j & 1 == 1 {
                    self.members.push(j);
                }
            }
            for j in 0..n {
                if mask >> j & 1 == 1 && open_now >> j & 1 == 0 {
                    self.members.push(j);
                }
            }
            self.rings.push(Ring {
                offset,
                len,
                start: 0,
                open: open_now.count_ones() as usize,
                mask,
            });
            self.ring_mask |= mask;
        }
    }
}

/// A `Vec` whose clone keeps its capacity (a plain `Vec` clone has only its length), so
/// that a cloned realisation does not allocate where the original would not.
#[derive(Debug, PartialEq)]
struct Reserved<T>(Vec<T>);

impl<T> Reserved<T> {
    fn with_capacity(n: usize) -> Self {
        Self(Vec::with_capacity(n))
    }
}

impl<T: Clone> Clone for Reserved<T> {
    fn clone(&self) -> Self {
        let mut v = Vec::with_capacity(self.0.capacity());
        v.extend_from_slice(&self.0);
        Self(v)
    }
}

impl<T> std::ops::Deref for Reserved<T> {
    type Target = Vec<T>;
    fn deref(&self) -> &Vec<T> {
        &self.0
    }
}

impl<T> std::ops::DerefMut for Reserved<T> {
    fn deref_mut(&mut self) -> &mut Vec<T> {
        &mut self.0
    }
}

fn all_valves(n: usize) -> u64 {
    if n >= 64 {
        u64::MAX
    } else {
        (1u64 << n) - 1
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::flow::FlowClass;
    use crate::valve::{Valve, ValveElement};

    #[derive(Debug, Clone, Serialize, Deserialize)]
    struct Equal(usize);

    #[typetag::serde(name = "test_equal_faults")]
    impl Valve for Equal {
        fn elements(&self) -> Result<Vec<ValveElement>> {
            Ok(vec![element(1.0); self.0])
        }
        fn openings(&self) -> Result<Vec<u64>> {
            Ok((0..=self.0).map(|k| (1u64 << k) - 1).collect())
        }
    }

    #[derive(Debug, Clone, Serialize, Deserialize)]
    struct Binary4;

    #[typetag::serde(name = "test_binary_faults")]
    impl Valve for Binary4 {
        fn elements(&self) -> Result<Vec<ValveElement>> {
            Ok((0..4).map(|i| element(f64::from(1 << i))).collect())
        }
    }

    fn element(scale: f64) -> ValveElement {
        ValveElement {
            flow_coefficient: scale * 1e-8,
            class: FlowClass::PAPER,
            size: scale,
            delay: 2.5e-3,
            ramp: 1e-3,
        }
    }

    fn fault(kind: FaultKind, valve: usize) -> DfcuConditions {
        let mut c = DfcuConditions::default();
        c.valves[valve] = ValveFault::new(Path::PA, valve, kind, 0.0).condition();
        c
    }

    #[test]
    fn healthy_conditions_rewrite_the_table_bit_for_bit() {
        for valve in [&Equal(16) as &dyn Valve, &Binary4] {
            let mut t = DfcuTable::build(valve).unwrap();
            let built = t.clone();
            let mut r = DfcuRealisation::new(&t);
            r.set_conditions(&mut t, &DfcuConditions::default());
            assert_eq!(t, built);
            for j in 0..t.len() {
                assert_eq!(r.realise(j), t.codes[j]);
            }
        }
    }

    #[test]
    fn equal_valves_are_re_coded_around_a_stuck_valve() {
        let mut t = DfcuTable::build(&Equal(16)).unwrap();
        let mut r = DfcuRealisation::new(&t);
        let unit = t.elements[0].flow_coefficient;
        r.set_conditions(&mut t, &fault(FaultKind::StuckClosed, 3));
        for k in 0..=16usize {
            let code = r.paper(k);
            assert_eq!(code >> 3 & 1, 0, "valve 3 is never commanded");
            assert_eq!(code.count_ones() as usize, k.min(15));
            let size = if k == 16 { DUPLICATE_SIZE } else { k as f64 };
            assert_eq!(t.sizes[k], size, "opening 16 is opening 15 again");
            assert!((t.coefficients[k] - k.min(15) as f64 * unit).abs() < 1e-20);
        }
        // Opening 5: valves 0, 1, 2, 4, 5.
        assert_eq!(r.paper(5), 0b11_0111);
        // Stuck open: in every opening's flow, never commanded.
        r.set_conditions(&mut t, &fault(FaultKind::StuckOpen, 0));
        for k in 0..=16usize {
            assert_eq!(r.paper(k) & 1, 0);
            let size = if k == 16 { DUPLICATE_SIZE } else { k as f64 };
            assert_eq!(t.sizes[k], size, "opening 16 is opening 15 again");
            let flows = (k.min(15) + 1) as f64 * unit;
            assert!((t.coefficients[k] - flows).abs() < 1e-20);
        }
    }

    #[test]
    fn binary_valves_lose_reachable_flows() {
        let mut t = DfcuTable::build(&Binary4).unwrap();
        let mut r = DfcuRealisation::new(&t);
        let unit = t.elements[0].flow_coefficient;
        r.set_conditions(&mut t, &fault(FaultKind::StuckClosed, 3));
        for code in 0..16u64 {
            let j = code as usize;
            assert_eq!(r.paper(j), code & 0b0111);
            assert!((t.coefficients[j] - (code & 7) as f64 * unit).abs() < 1e-20);
            let size = if code < 8 {
                code as f64
            } else {
                DUPLICATE_SIZE
            };
            assert_eq!(t.sizes[j], size);
        }
        let mut c = DfcuConditions::default();
        c.valves[1] = ValveFault {
            flow_factor: Some(0.25),
            ..ValveFault::new(Path::PA, 1, FaultKind::Degraded, 0.0)
        }
        .condition();
        r.set_conditions(&mut t, &c);
        assert_eq!(r.paper(2), 2, "a degraded valve stays in use");
        assert!((t.coefficients[2] - 0.5 * unit).abs() < 1e-20);
        assert_eq!(t.sizes[2], 2.0, "the size counts the valves commanded");
    }

    #[test]
    fn circulating_assignment_is_first_opened_first_closed() {
        let mut t = DfcuTable::build(&Equal(4)).unwrap();
        let mut r = DfcuRealisation::new(&t);
        r.set_conditions(&mut t, &DfcuConditions::default());
        r.set_rotation(true);
        // Openings 2, 1, 2, 0, 3: the counts of the paper, the valves circulating.
        let codes: Vec<u64> = [2, 1, 2, 0, 3, 1].iter().map(|&k| r.realise(k)).collect();
        assert_eq!(codes, [0b0110, 0b0100, 0b1100, 0b0000, 0b1110, 0b1000]);
        for (c, k) in codes.iter().zip([2u32, 1, 2, 0, 3, 1]) {
            assert_eq!(c.count_ones(), k);
        }
        // As many switches as the paper assignment's.
        let switches = |c: &[u64]| {
            c.windows(2)
                .map(|w| (w[0] ^ w[1]).count_ones())
                .sum::<u32>()
        };
        let paper: Vec<u64> = [2, 1, 2, 0, 3, 1]
            .iter()
            .map(|&k| (1u64 << k) - 1)
            .collect();
        assert_eq!(switches(&codes), switches(&paper));
        // A stuck valve leaves the ring; the ring restarts from the valves open now.
        assert_eq!(r.realise(2), 0b1001);
        r.set_conditions(&mut t, &fault(FaultKind::StuckClosed, 3));
        assert_eq!(r.realise(2), 0b0011, "valve 0, open before, stays open");
        assert_eq!(r.realise(3), 0b0111);
        assert_eq!(r.realise(1), 0b0100, "valve 2 opened last");
    }

    #[test]
    fn faults_parse_and_validate() {
        let f = ValveFault::parse("pa:3:stuck_closed@1.0").unwrap();
        assert_eq!(f, ValveFault::new(Path::PA, 3, FaultKind::StuckClosed, 1.0));
        assert_eq!(f.display(), "pa:3:stuck_closed@1");
        let d = ValveFault::parse("BT:0:degraded=0.3").unwrap();
        assert_eq!((d.path, d.flow_factor(), d.at), (Path::BT, 0.3, 0.0));
        assert_eq!(ValveFault::parse("at:1:slow").unwrap().delay_factor(), 3.0);
        for bad in [
            "pa:3",
            "px:3:stuck_closed",
            "pa:x:slow",
            "pa:1:stuk",
            "pa:1:slow@x",
        ] {
            assert!(ValveFault::parse(bad).is_err(), "{bad}");
        }
        assert!(ValveFault::parse("pa:1:stuck_open=2").is_err());
        let valve = crate::valve::PerPath::from_fn(|_| Box::new(Equal(16)) as Box<dyn Valve>);
        let tables = crate::valve::build_tables(&valve).unwrap();
        // Each list is refused, the error naming the field.
        let with = |flow_factor, delay_factor, kind| ValveFault {
            flow_factor,
            delay_factor,
            ..ValveFault::new(Path::PA, 0, kind, 0.0)
        };
        let refused = [
            (
                vec![ValveFault::new(Path::PB, 16, FaultKind::Slow, 0.0)],
                "faults[0].valve",
            ),
            (
                vec![with(Some(1.0), None, FaultKind::Degraded)],
                "faults[0].flow_factor",
            ),
            (
                vec![with(None, Some(0.5), FaultKind::Slow)],
                "faults[0].delay_factor",
            ),
            (
                vec![with(Some(0.5), None, FaultKind::StuckOpen)],
                "faults[0].flow_factor",
            ),
            (
                vec![
                    ValveFault::new(Path::PA, 0, FaultKind::StuckOpen, 0.0),
                    ValveFault::new(Path::PA, 0, FaultKind::Slow, 1.0),
                ],
                "faults[1]",
            ),
            (
                vec![ValveFault::new(Path::PA, 0, FaultKind::StuckOpen, -1.0)],
                "faults[0].at",
            ),
        ];
        for (faults, field) in refused {
            let e = validate_faults(&faults, &tables).unwrap_err();
            assert_eq!(e.field(), Some(field), "{faults:?}");
        }
    }
}
