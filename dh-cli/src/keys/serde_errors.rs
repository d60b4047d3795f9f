//! serde's errors made readable: the dotted key of the field at fault (tracked with
//! `serde_path_to_error`, completed past typetag's buffering) and a cleaned message.

use serde::de::{Deserialize, DeserializeOwned, Deserializer};
use serde_path_to_error::Segment as PathSegment;
use toml::Value;

use super::path::join;
use super::value_at;

/// A deserialisation error and the dotted key of the field at fault.
#[derive(Debug)]
pub struct FieldError<E> {
    /// The deserialiser's error.
    pub error: E,
    /// The dotted key (`valve.pa.valves[0].size`); empty for the document itself.
    pub key: String,
}

/// Deserialises a `T` from `d`, tracking (with `serde_path_to_error`) the key being read,
/// so that an error names the field at fault.
pub fn deserialize_tracked<'de, T, D>(d: D) -> Result<T, FieldError<D::Error>>
where
    T: Deserialize<'de>,
    D: Deserializer<'de>,
{
    serde_path_to_error::deserialize(d).map_err(|e| FieldError {
        key: dotted(e.path()),
        error: e.into_inner(),
    })
}

/// The dotted key of a tracked path, in the syntax of [`parse_key`].
fn dotted(path: &serde_path_to_error::Path) -> String {
    let mut key = String::new();
    for segment in path {
        match segment {
            PathSegment::Seq { index } => key.push_str(&format!("[{index}]")),
            PathSegment::Map { key: k } | PathSegment::Enum { variant: k } => {
                key = join(&key, k);
            }
            PathSegment::Unknown => {}
        }
    }
    key
}

/// Completes `key`, the tracked key of an error that deserialising `doc` (the same
/// document as a [`Value`]) as a `T` gave.
///
/// typetag reads a plug-in table whose `type` is not its first key into a buffer before it
/// knows the type, and deserialises the buffer past the tracking, so the tracked key stops
/// at the table: `controller` for `[controller]` `n_cand = -1` `type = "n_cand_search"`.
/// When `key` names such a table, the document is read once more with every `type` first,
/// where the tracking reaches the field (`controller.n_cand`); that key is taken if it is
/// inside `key`'s table.
pub fn complete_key<T: DeserializeOwned>(doc: &Value, key: String) -> String {
    let buffered = value_at(doc, &key)
        .and_then(Value::as_table)
        .is_some_and(|t| t.contains_key("type") && t.keys().next().is_some_and(|k| k != "type"));
    if !buffered {
        return key;
    }
    let mut doc = doc.clone();
    type_keys_first(&mut doc);
    match super::from_document::<T>(doc) {
        Err(e)
            if e.key
                .strip_prefix(&key)
                .is_some_and(|rest| rest.starts_with(['.', '['])) =>
        {
            e.key
        }
        _ => key,
    }
}

/// Moves the `type` key of every table of `v` to the front.
fn type_keys_first(v: &mut Value) {
    match v {
        Value::Table(t) => {
            if t.keys().next().is_some_and(|k| k != "type") {
                if let Some(tag) = t.remove("type") {
                    let rest = std::mem::take(t);
                    t.insert("type".to_owned(), tag);
                    t.extend(rest);
                }
            }
            t.iter_mut().for_each(|(_, x)| type_keys_first(x));
        }
        Value::Array(a) => a.iter_mut().for_each(type_keys_first),
        _ => {}
    }
}

/// Cleans a serde message: drops toml's "in `key`" context lines and blank lines, which
/// typetag copies into the message of an error inside a plug-in. The key of the field at
/// fault comes from [`deserialize_tracked`] instead.
///
/// typetag names a plug-in slot by its Rust trait ("invalid type: integer `5`, expected dyn
/// ForceControllerConfig"), which is no key: that becomes what the slot takes, a table with
/// a `type` and the registered tags ("expected a `controller` table with a `type`, one of
/// `exhaustive_search`, `n_cand_search`"). A huge number serde quotes in full becomes
/// `1e300`.
pub fn clean_message(msg: &str) -> String {
    let joined = msg
        .lines()
        .map(str::trim)
        .filter(|l| {
            let context = l.starts_with("in `") && l.ends_with('`');
            !l.is_empty() && !context
        })
        .collect::<Vec<_>>()
        .join(" ");
    // The toml crate reports a number or a boolean given for a name (an enum such as
    // `fault_handling.mode`) as if a unit variant had been found: say what is expected.
    let joined = joined.replace(
        "invalid type: unit variant, expected string only",
        "invalid type: expected a name (a string)",
    );
    short_numbers(&plugin_slots(&joined))
}

/// What to add to the error `message` at the dotted `key`: where the value of a plug-in's
/// `type` names no registered plug-in, how a plug-in of another crate gets registered
/// (empty for any other error).
pub fn plugin_hint(message: &str, key: &str) -> &'static str {
    let is_type = key == "type" || key.ends_with(".type");
    if is_type && message.starts_with("unknown variant") {
        "; a plug-in of your own crate needs a `dh` binary that links it (docs/plugins.md, \
         \"Your own `dh`\")"
    } else {
        ""
    }
}

/// Rewrites every quoted number of a serde message that runs to more than 20 characters
/// (serde prints the float 1e300 as 301 digits, "invalid type: floating point `1000...0.0`")
/// in the text of [`dh_core::error::Number`] (`1e300`).
fn short_numbers(msg: &str) -> String {
    let mut parts: Vec<String> = msg.split('`').map(str::to_owned).collect();
    for part in parts.iter_mut().skip(1).step_by(2) {
        if part.len() > 20 {
            if let Ok(x) = part.parse::<f64>() {
                *part = dh_core::error::Number(x).to_string();
            }
        }
    }
    parts.join("`")
}

/// Replaces typetag's "expected dyn TRAIT" by the plug-in slot and its registered tags.
fn plugin_slots(msg: &str) -> String {
    const MARK: &str = "expected dyn ";
    let Some(i) = msg.find(MARK) else {
        return msg.to_owned();
    };
    let rest = &msg[i + MARK.len()..];
    let end = rest
        .find(|c: char| !(c.is_alphanumeric() || c == '_'))
        .unwrap_or(rest.len());
    let what = match dh_core::registry::tags_of_trait(&rest[..end]) {
        Some(k) if !k.tags.is_empty() => {
            let tags: Vec<String> = k.tags.iter().map(|t| format!("`{t}`")).collect();
            format!(
                "expected a `{}` table with a `type`, one of {}",
                k.kind,
                tags.join(", ")
            )
        }
        Some(k) => format!("expected a `{}` table with a `type`", k.kind),
        None => "expected a plug-in table with a `type`".to_owned(),
    };
    format!("{}{what}{}", &msg[..i], &rest[end..])
}

/// The field names listed in a serde "unknown field `x`, expected one of `a`, `b`" message.
pub fn expected_fields(msg: &str) -> Vec<String> {
    let Some(i) = msg.find("expected") else {
        return Vec::new();
    };
    msg[i..]
        .split('`')
        .skip(1)
        .step_by(2)
        .map(str::to_owned)
        .collect()
}

/// The unknown field named by a serde "unknown field `x`" message.
pub(super) fn unknown_field(msg: &str) -> Option<String> {
    let rest = msg.split("unknown field `").nth(1)?;
    Some(rest.split('`').next()?.to_owned())
}
