//! Applying `--set` overrides to a document, each checked by deserialising it again.

use serde::de::DeserializeOwned;
use serde::Serialize;
use toml::Value;

use super::explain::{describe_set_error, describe_type_error, Context, Failure};
use super::path::join;
use super::{
    clean_message, complete_key, from_document, parse_key, to_document, Assignment, Segment,
};
use crate::error::bad;

/// A short key and the dotted keys it stands for.
pub type Alias = (&'static str, &'static [&'static str]);

/// Applies `sets` to `base` (serialised to a TOML document that holds every default) and
/// deserialises the result. `aliases` maps short keys to the keys they stand for. `what`
/// names the document in messages ("scenario `paper-250kg`").
///
/// Returns the value and the document (with the overrides, for `--set` display and
/// reports), serialised from the value: every default, each table in the order its fields
/// serialise (with toml's `preserve_order`).
pub fn apply_sets<T>(
    base: &T,
    what: &str,
    sets: &[Assignment],
    aliases: &[Alias],
) -> anyhow::Result<(T, Value)>
where
    T: Serialize + DeserializeOwned,
{
    let mut doc =
        to_document(base).map_err(|e| anyhow::anyhow!("{what}: cannot be written as TOML: {e}"))?;
    let mut out: Option<T> = None;
    for a in sets {
        let keys: Vec<String> = match aliases.iter().find(|(short, _)| *short == a.key) {
            Some((_, long)) => long.iter().map(|k| (*k).to_owned()).collect(),
            None => vec![a.key.clone()],
        };
        let short: Vec<String> = aliases.iter().map(|(s, _)| (*s).to_owned()).collect();
        for key in &keys {
            let path = parse_key(key).map_err(|e| bad(format!("--set {}: {e}", a.display())))?;
            let before = doc.clone();
            let done = set_path(&mut doc, &path, &a.value).map_err(|e| {
                let unknown = match &e {
                    SetError::Missing { path, key } => !is_field::<T>(&before, path, key),
                    _ => false,
                };
                bad(describe_set_error(
                    a,
                    key,
                    &e,
                    unknown,
                    &Context::new(&before, &short, what),
                ))
            })?;
            match from_document::<T>(doc.clone()) {
                Ok(t) => out = Some(t),
                Err(e) => {
                    let failed = Failure {
                        message: clean_message(&e.error),
                        at: complete_key::<T>(&doc, e.key),
                    };
                    return Err(bad(describe_type_error(
                        a,
                        key,
                        &done,
                        &failed,
                        &Context::new(&before, &short, what),
                    )));
                }
            }
        }
    }
    let value = match out {
        // The document as the value serialises: a key an override added (`run.duration`)
        // takes its place among the fields and the type the field has (`2` reads `2.0`).
        Some(t) => {
            doc = to_document(&t).unwrap_or(doc);
            t
        }
        None => from_document::<T>(doc.clone())
            .map_err(|e| anyhow::anyhow!("{what}: does not read back: {}", e.error))?,
    };
    Ok((value, doc))
}

/// What went wrong while applying one override to a document.
#[derive(Debug, Clone, PartialEq)]
pub(super) enum SetError {
    /// `path` (the part walked so far) has no key `key`.
    Missing { path: String, key: String },
    /// `path` is not a table or array, so it has no children.
    NotContainer { path: String, kind: &'static str },
    /// An index past the end of an array.
    Index {
        path: String,
        index: usize,
        len: usize,
    },
}

fn kind(v: &Value) -> &'static str {
    match v {
        Value::String(_) => "a string",
        Value::Integer(_) => "an integer",
        Value::Float(_) => "a number",
        Value::Boolean(_) => "a boolean",
        Value::Datetime(_) => "a date",
        Value::Array(_) => "an array",
        Value::Table(_) => "a table",
    }
}

/// Converts `new` to the type of the value it replaces where that is lossless: an integer
/// replacing a float becomes a float, an integral float replacing an integer an integer.
fn coerce(old: Option<&Value>, new: Value) -> Value {
    match (old, new) {
        (Some(Value::Float(_)), Value::Integer(i)) => Value::Float(i as f64),
        (Some(Value::Integer(_)), Value::Float(f)) if f.fract() == 0.0 && f.abs() < 9e15 => {
            Value::Integer(f as i64)
        }
        (_, new) => new,
    }
}

/// Sets `path` in `root` to `value`; returns the concrete keys it set. The last key may be
/// absent from its table (it is inserted); every earlier one must exist.
/// Whether `key`, missing from the table `path` of `doc`, is a field `T` knows there (a
/// table the document leaves out, such as a force scenario's `outer_loop`), not an unknown
/// key: with an empty table put there, the document must not fail on `key` as unknown.
fn is_field<T: DeserializeOwned>(doc: &Value, path: &str, key: &str) -> bool {
    let mut probe = doc.clone();
    let Ok(segments) = parse_key(&join(path, key)) else {
        return false;
    };
    if set_path(&mut probe, &segments, &Value::Table(Default::default())).is_err() {
        return false;
    }
    match from_document::<T>(probe) {
        Ok(_) => true,
        Err(e) => !e.error.contains(&format!("unknown field `{key}`")),
    }
}

fn set_path(root: &mut Value, path: &[Segment], value: &Value) -> Result<Vec<String>, SetError> {
    fn walk(
        v: &mut Value,
        path: &[Segment],
        here: &str,
        value: &Value,
        done: &mut Vec<String>,
    ) -> Result<(), SetError> {
        let Some((first, rest)) = path.split_first() else {
            let old = std::mem::replace(v, Value::Boolean(false));
            *v = coerce(Some(&old), value.clone());
            done.push(here.to_owned());
            return Ok(());
        };
        match (first, v) {
            (Segment::Key(k), Value::Table(t)) => {
                let p = join(here, k);
                if let Some(child) = t.get_mut(k) {
                    walk(child, rest, &p, value, done)
                } else if rest == [Segment::Append] {
                    t.insert(k.clone(), Value::Array(vec![value.clone()]));
                    done.push(format!("{p}[0]"));
                    Ok(())
                } else if rest.is_empty() {
                    t.insert(k.clone(), value.clone());
                    done.push(p);
                    Ok(())
                } else {
                    Err(SetError::Missing {
                        path: here.to_owned(),
                        key: k.clone(),
                    })
                }
            }
            (Segment::Any, Value::Table(t)) => {
                for (k, child) in t.iter_mut() {
                    if rest.is_empty() || child.is_table() || child.is_array() {
                        walk(child, rest, &join(here, k), value, done)?;
                    }
                }
                Ok(())
            }
            (Segment::Index(i), Value::Array(a)) => {
                let len = a.len();
                let p = format!("{here}[{i}]");
                match a.get_mut(*i) {
                    Some(child) => walk(child, rest, &p, value, done),
                    None => Err(SetError::Index {
                        path: here.to_owned(),
                        index: *i,
                        len,
                    }),
                }
            }
            (Segment::Append, Value::Array(a)) if rest.is_empty() => {
                done.push(format!("{here}[{}]", a.len()));
                a.push(value.clone());
                Ok(())
            }
            (Segment::Any, Value::Array(a)) => {
                for (i, child) in a.iter_mut().enumerate() {
                    walk(child, rest, &format!("{here}[{i}]"), value, done)?;
                }
                Ok(())
            }
            (Segment::Key(k), v) => Err(if v.is_array() {
                SetError::Missing {
                    path: here.to_owned(),
                    key: k.clone(),
                }
            } else {
                SetError::NotContainer {
                    path: here.to_owned(),
                    kind: kind(v),
                }
            }),
            (_, v) => Err(SetError::NotContainer {
                path: here.to_owned(),
                kind: kind(v),
            }),
        }
    }
    let mut done = Vec::new();
    walk(root, path, "", value, &mut done)?;
    Ok(done)
}
