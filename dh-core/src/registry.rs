//! What typetag has registered: the `type` tags each plug-in trait knows in this binary,
//! and a startup check for tags registered twice.
//!
//! typetag registers an implementation when its crate is linked into the binary; a crate
//! that no code references is not linked, and its tags are unknown (see `docs/plugins.md`
//! for the linking rule). Two implementations of one trait registering the same tag make
//! that tag unusable: typetag refuses it only when a file uses it. [`check`] finds such tags
//! at startup, for every plug-in trait, by asking typetag's own registry (through the
//! "expected one of" list of an unknown tag and the "non-unique tag" error of a duplicate).
//! typetag does not record which crates registered a tag; for dh's own tags the error names
//! the dh crate that registers it.
//!
//! ```
//! let tags = dh_core::registry::tags().unwrap();
//! let plants = tags.iter().find(|t| t.kind == "plant").unwrap();
//! // dh-core alone registers no plant; dh-plants registers `cylinder` when linked.
//! assert!(plants.tags.is_empty() || plants.tags.contains(&"cylinder".to_owned()));
//! assert!(dh_core::registry::check().is_ok());
//! ```

use serde::de::DeserializeOwned;

use crate::control::{
    EstimatorConfig, ForceControllerConfig, OuterLoopConfig, VelocityFilterConfig,
};
use crate::error::{DhError, Result};
use crate::faults::FaultIdentifierConfig;
use crate::plant::{FrictionModel, LoadModel, PlantConfig};
use crate::trajectory::Trajectory;
use crate::valve::Valve;

/// The tags one plug-in trait knows.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct KindTags {
    /// The plug-in kind, as the scenario key that holds it (`controller`, `valve`, ...).
    pub kind: &'static str,
    /// The registered tags, sorted.
    pub tags: Vec<String>,
    /// Tags registered more than once (unusable until one registration is removed).
    pub duplicates: Vec<String>,
}

/// dh's own tags and the crate that registers each, for the duplicate-tag message.
pub const BUILT_IN_TAGS: &[(&str, &str, &str)] = &[
    ("valve", "equal_size", "dh-valves"),
    ("valve", "binary", "dh-valves"),
    ("valve", "custom", "dh-valves"),
    ("plant", "cylinder", "dh-plants"),
    ("friction", "paper", "dh-plants"),
    ("friction", "viscous", "dh-plants"),
    ("friction", "none", "dh-plants"),
    ("load", "constant", "dh-plants"),
    ("load", "spring", "dh-plants"),
    ("estimator", "euler", "dh-controllers"),
    ("estimator", "heun", "dh-controllers"),
    ("estimator", "rk4", "dh-controllers"),
    ("controller", "n_cand_search", "dh-controllers"),
    ("controller", "exhaustive_search", "dh-controllers"),
    ("outer_loop", "velocity_p", "dh-controllers"),
    ("outer_loop", "position_pid", "dh-controllers"),
    ("velocity_filter", "least_squares", "dh-controllers"),
    ("velocity_filter", "backward_difference", "dh-controllers"),
    ("trajectory", "quintic_sequence", "dh-core"),
    ("trajectory", "sine", "dh-core"),
    ("trajectory", "step", "dh-core"),
    ("identifier", "flow_balance", "dh-controllers"),
];

/// A tag no plug-in uses: asking for it makes typetag list the tags it knows.
const PROBE: &str = "\u{1}dh-registry-probe";

/// The tags of the plug-in trait `T` (as `Box<dyn T>`), and those registered twice.
fn kind<T: ?Sized>(kind: &'static str) -> KindTags
where
    Box<T>: DeserializeOwned,
{
    let probe = serde_json::json!({ "type": PROBE });
    let tags = match serde_json::from_value::<Box<T>>(probe) {
        Ok(_) => Vec::new(),
        Err(e) => expected_tags(&e.to_string()),
    };
    let duplicates = tags
        .iter()
        .filter(|t| {
            let doc = serde_json::json!({ "type": t });
            matches!(serde_json::from_value::<Box<T>>(doc), Err(e) if e.to_string().contains("non-unique tag"))
        })
        .cloned()
        .collect();
    KindTags {
        kind,
        tags,
        duplicates,
    }
}

/// The tags of an "unknown variant `x`, expected one of `a`, `b`" message (serde's
/// wording; "there are no variants" when nothing is registered).
fn expected_tags(message: &str) -> Vec<String> {
    let Some(list) = message.split("expected one of ").nth(1).or_else(|| {
        message
            .split("expected ")
            .nth(1)
            .filter(|rest| rest.starts_with('`'))
    }) else {
        return Vec::new();
    };
    let mut tags: Vec<String> = list
        .split('`')
        .skip(1)
        .step_by(2)
        .map(str::to_owned)
        .collect();
    tags.sort();
    tags.dedup();
    tags
}

/// Every plug-in trait's registered tags in this binary.
pub fn tags() -> Result<Vec<KindTags>> {
    Ok(vec![
        kind::<dyn Valve>("valve"),
        kind::<dyn PlantConfig>("plant"),
        kind::<dyn FrictionModel>("friction"),
        kind::<dyn LoadModel>("load"),
        kind::<dyn EstimatorConfig>("estimator"),
        kind::<dyn ForceControllerConfig>("controller"),
        kind::<dyn OuterLoopConfig>("outer_loop"),
        kind::<dyn VelocityFilterConfig>("velocity_filter"),
        kind::<dyn Trajectory>("trajectory"),
        kind::<dyn FaultIdentifierConfig>("identifier"),
    ])
}

/// The kind and tags of the plug-in trait called `trait_name` in Rust
/// (`ForceControllerConfig`, as typetag's "expected dyn ForceControllerConfig" names it),
/// if it is one of dh's plug-in traits.
pub fn tags_of_trait(trait_name: &str) -> Option<KindTags> {
    Some(match trait_name {
        "Valve" => kind::<dyn Valve>("valve"),
        "PlantConfig" => kind::<dyn PlantConfig>("plant"),
        "FrictionModel" => kind::<dyn FrictionModel>("friction"),
        "LoadModel" => kind::<dyn LoadModel>("load"),
        "EstimatorConfig" => kind::<dyn EstimatorConfig>("estimator"),
        "ForceControllerConfig" => kind::<dyn ForceControllerConfig>("controller"),
        "OuterLoopConfig" => kind::<dyn OuterLoopConfig>("outer_loop"),
        "VelocityFilterConfig" => kind::<dyn VelocityFilterConfig>("velocity_filter"),
        "Trajectory" => kind::<dyn Trajectory>("trajectory"),
        _ => return None,
    })
}

/// Checks that no tag of any plug-in trait is registered twice. The error names the kind
/// and the tag, and for a dh tag the dh crate that registers it.
pub fn check() -> Result<()> {
    for k in tags()? {
        if let Some(tag) = k.duplicates.first() {
            let ours = BUILT_IN_TAGS
                .iter()
                .find(|(kind, t, _)| *kind == k.kind && t == tag)
                .map(|(_, _, krate)| format!("; one is dh's own, registered by {krate}"))
                .unwrap_or_default();
            return Err(DhError::InvalidConfig {
                field: k.kind.to_owned(),
                reason: format!(
                    "the plug-in tag `{tag}` is registered by two crates linked into this \
                     binary{ours}; rename one (tags are `#[typetag::serde(name = \"...\")]`)"
                ),
            });
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_expected_list_is_read_from_serdes_message() {
        let m = "unknown variant `x`, expected one of `sine`, `step`, `quintic_sequence` at line 1";
        assert_eq!(expected_tags(m), ["quintic_sequence", "sine", "step"]);
        assert_eq!(
            expected_tags("unknown variant `x`, expected `sine`"),
            ["sine"]
        );
        assert!(expected_tags("unknown variant `x`, there are no variants").is_empty());
    }

    #[test]
    fn dh_cores_own_trajectories_are_registered_once() {
        let t = tags().unwrap();
        let traj = t.iter().find(|k| k.kind == "trajectory").unwrap();
        for tag in ["quintic_sequence", "sine", "step"] {
            assert!(traj.tags.contains(&tag.to_owned()), "{traj:?}");
        }
        assert!(traj.duplicates.is_empty());
        check().unwrap();
    }
}
