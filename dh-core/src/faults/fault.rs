//! One valve fault of a scenario: its kind, its `[[faults]]` table and command-line form,
//! and their validation against the valve tables.

use serde::{Deserialize, Serialize};

use super::ValveCondition;
use crate::error::{check_range, DhError, Result};
use crate::valve::{DfcuTable, Path, PerPath};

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
pub(super) mod path_name {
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
        let (kind, factor) = Self::parse_kind(kind).map_err(|e| format!("`{text}`: {e}"))?;
        Ok(Self::new(path, valve, kind, at).with_factor(factor))
    }

    /// Parses the `KIND[=FACTOR]` part of the command-line form (`stuck_closed`,
    /// `degraded=0.3`, `slow=5`): the kind and the factor given, if any (a `degraded`
    /// fault's `flow_factor`, a `slow` one's `delay_factor`; another kind takes none).
    /// Checks the syntax only, as [`parse`](Self::parse).
    pub fn parse_kind(text: &str) -> std::result::Result<(FaultKind, Option<f64>), String> {
        let (kind, factor) =
            split_number(text, '=', |f| format!("the factor `{f}` is not a number"))?;
        let kind = kind.trim();
        let kind = FaultKind::from_name(kind).ok_or_else(|| {
            format!(
                "unknown kind `{kind}`, expected one of stuck_closed, stuck_open, degraded, slow"
            )
        })?;
        match (kind, factor) {
            (FaultKind::Degraded | FaultKind::Slow, _) | (_, None) => Ok((kind, factor)),
            (k, Some(_)) => Err(format!(
                "a `{}` fault takes no factor (only degraded=FLOW_FACTOR and \
                 slow=DELAY_FACTOR do)",
                k.name()
            )),
        }
    }

    /// This fault with `factor` as its kind's factor (`flow_factor` of a `degraded` fault,
    /// `delay_factor` of a `slow` one; ignored for the other kinds, which have none).
    pub fn with_factor(mut self, factor: Option<f64>) -> Self {
        match self.kind {
            FaultKind::Degraded => self.flow_factor = factor,
            FaultKind::Slow => self.delay_factor = factor,
            FaultKind::StuckClosed | FaultKind::StuckOpen => {}
        }
        self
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
