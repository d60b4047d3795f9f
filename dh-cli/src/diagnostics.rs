//! The `diagnostics` of `summary.json` and `compare.json`: what each plug-in of a run
//! reported ([`dh_core::RunDiagnostics`]), by slot, with the plug-in's scenario `type` tag.
//!
//! ```json
//! "diagnostics": {
//!   "plant": { "type": "cylinder", "...": 0.0 },
//!   "velocity_filter": { "type": "least_squares" },
//!   "controller": { "type": "n_cand_search", "steps": 1001.0 },
//!   "outer_loop": { "type": "position_pid" }
//! }
//! ```
//!
//! Each slot is an object: `type`, then the plug-in's named numbers in the order it reports
//! them. `outer_loop` is there only when the scenario has one. A number named `type`, or a
//! name reported twice, cannot be a key of its own and is left out (the first wins).

use serde::ser::{Serialize, SerializeMap, Serializer};

use dh_core::{RunDiagnostics, Scenario};

/// One plug-in's diagnostics.
#[derive(Debug, Clone, PartialEq)]
pub struct Slot {
    /// The plug-in's `type` tag in the scenario (`cylinder`, `n_cand_search`).
    pub tag: String,
    /// Its named numbers, in report order (no `type`, no name twice).
    pub values: Vec<(String, f64)>,
}

impl Slot {
    /// The slot of the plug-in described by `description` (a `Box<dyn ...Config>` or any
    /// serialisable description whose serialisation carries its `type`) that reported
    /// `values`.
    pub fn new<T: serde::Serialize + ?Sized>(description: &T, values: &[(String, f64)]) -> Self {
        let mut kept: Vec<(String, f64)> = Vec::with_capacity(values.len());
        for (name, value) in values {
            if name != "type" && !kept.iter().any(|(n, _)| n == name) {
                kept.push((name.clone(), *value));
            }
        }
        Self {
            tag: tag_of(description),
            values: kept,
        }
    }
}

impl Serialize for Slot {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        let mut map = s.serialize_map(Some(self.values.len() + 1))?;
        map.serialize_entry("type", &self.tag)?;
        for (name, value) in &self.values {
            map.serialize_entry(name, value)?;
        }
        map.end()
    }
}

/// The diagnostics of a run, by slot.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Report {
    /// The plant's.
    pub plant: Slot,
    /// The velocity filter's.
    pub velocity_filter: Slot,
    /// The force controller's.
    pub controller: Slot,
    /// The outer loop's, if the scenario has one.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub outer_loop: Option<Slot>,
}

impl Report {
    /// The report of a run of `scenario` whose plug-ins reported `run`.
    pub fn of(scenario: &Scenario, run: &RunDiagnostics) -> Self {
        Self {
            plant: Slot::new(&*scenario.plant, &run.plant),
            velocity_filter: Slot::new(&*scenario.velocity_filter, &run.velocity_filter),
            controller: Slot::new(&*scenario.controller, &run.controller),
            outer_loop: scenario
                .outer_loop
                .as_deref()
                .map(|o| Slot::new(o, &run.outer_loop)),
        }
    }
}

/// The `type` tag of a plug-in description: its serialisation's `type` field (typetag
/// writes it), or an empty string if it has none.
pub fn tag_of<T: serde::Serialize + ?Sized>(description: &T) -> String {
    serde_json::to_value(description)
        .ok()
        .and_then(|v| v.get("type").and_then(|t| t.as_str()).map(str::to_owned))
        .unwrap_or_default()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn slots_hold_the_tag_and_the_numbers_in_order() {
        let r = crate::scenario::load("paper-250kg", &["run.duration=0.01"]).unwrap();
        let run = RunDiagnostics {
            controller: vec![
                ("steps".into(), 3.0),
                ("type".into(), 1.0),
                ("exact".into(), 2.0),
                ("steps".into(), 9.0),
            ],
            ..RunDiagnostics::default()
        };
        let report = Report::of(&r.scenario, &run);
        assert_eq!(report.plant.tag, "cylinder");
        assert_eq!(report.controller.tag, "n_cand_search");
        assert_eq!(report.outer_loop.as_ref().unwrap().tag, "position_pid");
        let text = serde_json::to_string(&report.controller).unwrap();
        assert_eq!(text, r#"{"type":"n_cand_search","steps":3.0,"exact":2.0}"#);
        let force = crate::scenario::load("paper-force-700mpa", &[] as &[&str]).unwrap();
        let v = serde_json::to_value(Report::of(&force.scenario, &run)).unwrap();
        assert!(v.get("outer_loop").is_none(), "{v}");
        assert_eq!(v["velocity_filter"]["type"], "least_squares");
    }
}
