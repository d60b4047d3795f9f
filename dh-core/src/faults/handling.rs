//! How the controller learns of faults (`[fault_handling]`).

use serde::{Deserialize, Serialize};

use super::FaultIdentifierConfig;
use crate::error::{DhError, Result};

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
