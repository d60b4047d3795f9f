//! Dotted keys and `--set KEY=VALUE` overrides on [`toml::Value`] documents.
//!
//! A key is a dotted path into the document: `plant.mass`, `valve.pa.unit.delay`,
//! `valve.pa.valves[0].size` (or `valve.pa.valves.0.size`). A `*` segment matches every key
//! of a table, so `valve.*.count=8` sets the count of all four DFCUs.
//!
//! [`apply_sets`] applies the overrides to any serde type: the value is serialised to a
//! TOML document (which includes every default), each override is applied and checked by
//! deserialising the document again, so a wrong key or a wrong type is reported with the
//! override that caused it; a key the document does not show (an optional field left out,
//! such as `run.duration`) is accepted if the type accepts it.
//!
//! [`deserialize_tracked`] deserialises with `serde_path_to_error`, so that an error names
//! the dotted key of the field at fault, in a scenario file as after an override;
//! [`complete_key`] covers the plug-in tables whose `type` is not their first key.
//!
//! ## Where the code is
//!
//! | file | what |
//! |---|---|
//! | `keys/path.rs` | dotted keys and walking a document by them |
//! | `keys/value.rs` | a `KEY=VALUE` override and TOML values |
//! | `keys/set.rs` | applying overrides ([`apply_sets`]) |
//! | `keys/explain.rs` | the message of an override that failed, "did you mean" |
//! | `keys/wide.rs` | whole numbers beyond TOML's integers (2^63 and above) in a document, and the document as JSON |
//! | `keys/serde_errors.rs` | the key at fault of a serde error ([`deserialize_tracked`], [`complete_key`]) and its cleaned message |

mod explain;
mod path;
mod serde_errors;
mod set;
mod value;
mod wide;

pub use explain::closest;
pub use path::{find_key, keys_overlap, leaves, parse_key, value_at, Segment};
pub use serde_errors::{
    clean_message, complete_key, deserialize_tracked, expected_fields, plugin_hint, FieldError,
};
pub use set::{apply_sets, Alias};
pub use value::{
    display_value, is_finite, malformed, out_of_range, parse_value, split_key, to_toml_pretty,
    Assignment,
};
pub use wide::{first_wide, from_document, has_wide, parse_json, to_document, wide, Json};

#[cfg(test)]
mod tests;
