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

use serde::de::{Deserialize, DeserializeOwned, Deserializer};
use serde::Serialize;
use serde_path_to_error::Segment as PathSegment;
use toml::Value;

use crate::error::bad;

/// One segment of a dotted key.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Segment {
    /// A table key.
    Key(String),
    /// An array index.
    Index(usize),
    /// Every key of a table (`*`).
    Any,
    /// A new last element of an array (`[]`, last segment only): `faults[]={...}` appends
    /// a fault, creating the array if the document has none.
    Append,
}

/// A parsed `KEY=VALUE` override.
#[derive(Debug, Clone, PartialEq)]
pub struct Assignment {
    /// The key as written.
    pub key: String,
    /// The value as written.
    pub raw: String,
    /// The value parsed as a TOML value (a bare word that is not TOML is a string).
    pub value: Value,
}

/// Splits the `KEY=...` given to `flag` (`--set`, `--vary`) at its first `=`, both sides
/// trimmed, and checks that the key parses; an error says what was `expected`.
pub fn split_key<'a>(
    flag: &str,
    text: &'a str,
    expected: &str,
) -> anyhow::Result<(&'a str, &'a str)> {
    let Some((key, rest)) = text.split_once('=') else {
        return Err(bad(format!("{flag} `{text}`: expected {expected}")));
    };
    let key = key.trim();
    parse_key(key).map_err(|e| bad(format!("{flag} `{text}`: {e}")))?;
    Ok((key, rest.trim()))
}

impl Assignment {
    /// Parses `KEY=VALUE`. The value is a TOML value (`500`, `1.2e9`, `true`, `"text"`,
    /// `[1, 2]`); anything that does not parse as one is taken as a string, so
    /// `type=rk4` works without quotes. NaN and infinite numbers are refused.
    pub fn parse(text: &str) -> anyhow::Result<Self> {
        let (key, raw) = split_key("--set", text, "KEY=VALUE, e.g. `plant.mass=500`")?;
        let value = parse_value(raw);
        if !is_finite(&value) {
            return Err(bad(format!(
                "--set {key}={raw}: the value must be a finite number (NaN and infinity are \
                 refused)"
            )));
        }
        Ok(Self {
            key: key.to_owned(),
            raw: raw.to_owned(),
            value,
        })
    }

    /// `KEY=VALUE` as written.
    pub fn display(&self) -> String {
        format!("{}={}", self.key, self.raw)
    }
}

/// Parses a TOML value, falling back to a plain string.
pub fn parse_value(raw: &str) -> Value {
    toml::from_str::<toml::Table>(&format!("v = {raw}"))
        .ok()
        .and_then(|mut t| t.remove("v"))
        .unwrap_or_else(|| Value::String(raw.to_owned()))
}

/// Whether every number in `v` is finite.
pub fn is_finite(v: &Value) -> bool {
    match v {
        Value::Float(f) => f.is_finite(),
        Value::Array(a) => a.iter().all(is_finite),
        Value::Table(t) => t.values().all(is_finite),
        _ => true,
    }
}

/// `v` as text for messages and listings: TOML's text, except that a float much shorter in
/// scientific notation is written so (`1e308`, not 309 digits), which reads back to the
/// same number.
pub fn display_value(v: &Value) -> String {
    match v {
        Value::Float(f) => short_float(*f).unwrap_or_else(|| v.to_string()),
        Value::Array(a) => format!(
            "[{}]",
            a.iter().map(display_value).collect::<Vec<_>>().join(", ")
        ),
        Value::Table(t) => format!(
            "{{ {} }}",
            t.iter()
                .map(|(k, x)| format!("{k} = {}", display_value(x)))
                .collect::<Vec<_>>()
                .join(", ")
        ),
        _ => v.to_string(),
    }
}

/// The scientific text of `x` (`1e308`, `1e7`) if it is shorter than TOML's by more than
/// two characters (`1e308` is 309 digits there; `0.004` stays); it is a TOML float and
/// reads back to `x`. The rule of [`dh_core::error::Number`].
fn short_float(x: f64) -> Option<String> {
    if !x.is_finite() {
        return None;
    }
    let toml = Value::Float(x).to_string();
    let sci = format!("{x:e}");
    (sci.len() + 2 < toml.len()).then_some(sci)
}

/// `value` as pretty TOML text (as `toml::to_string_pretty`), with every float much
/// shorter in scientific notation written so ([`display_value`]): `mass = 1e300`, not 301
/// digits.
pub fn to_toml_pretty<T: Serialize + ?Sized>(value: &T) -> anyhow::Result<String> {
    use toml_edit::visit_mut::VisitMut;
    struct ShortFloats;
    impl VisitMut for ShortFloats {
        fn visit_value_mut(&mut self, node: &mut toml_edit::Value) {
            if let toml_edit::Value::Float(f) = node {
                let short =
                    short_float(*f.value()).and_then(|text| text.parse::<toml_edit::Value>().ok());
                if let Some(mut v) = short {
                    *v.decor_mut() = f.decor().clone();
                    *node = v;
                }
                return;
            }
            toml_edit::visit_mut::visit_value_mut(self, node);
        }
    }
    let text = toml::to_string_pretty(value)?;
    let mut doc: toml_edit::DocumentMut = text.parse()?;
    ShortFloats.visit_document_mut(&mut doc);
    Ok(doc.to_string())
}

/// Parses a dotted key into segments.
pub fn parse_key(key: &str) -> Result<Vec<Segment>, String> {
    if key.is_empty() {
        return Err("empty key".to_owned());
    }
    let mut out = Vec::new();
    for part in key.split('.') {
        let (name, mut rest) = match part.find('[') {
            Some(i) => (&part[..i], &part[i..]),
            None => (part, ""),
        };
        if name.is_empty() && rest.is_empty() {
            return Err(format!("empty segment in key `{key}`"));
        }
        if !name.is_empty() {
            out.push(match name {
                "*" => Segment::Any,
                n if n.bytes().all(|b| b.is_ascii_digit()) => {
                    Segment::Index(n.parse().map_err(|_| format!("bad index `{n}`"))?)
                }
                n => Segment::Key(n.to_owned()),
            });
        }
        while !rest.is_empty() {
            let close = rest
                .find(']')
                .ok_or_else(|| format!("unclosed `[` in key `{key}`"))?;
            let idx = &rest[1..close];
            out.push(if idx.is_empty() {
                Segment::Append
            } else {
                Segment::Index(
                    idx.parse()
                        .map_err(|_| format!("bad index `[{idx}]` in key `{key}`"))?,
                )
            });
            rest = &rest[close + 1..];
            if !rest.is_empty() && !rest.starts_with('[') {
                return Err(format!("unexpected `{rest}` after `]` in key `{key}`"));
            }
        }
    }
    if out[..out.len() - 1].contains(&Segment::Append) {
        return Err(format!("`[]` (append) may only end the key `{key}`"));
    }
    Ok(out)
}

/// Joins a dotted path and a child key.
fn join(prefix: &str, key: &str) -> String {
    if prefix.is_empty() {
        key.to_owned()
    } else {
        format!("{prefix}.{key}")
    }
}

/// Every leaf of `v` as (dotted key, value), in document order.
pub fn leaves(v: &Value) -> Vec<(String, Value)> {
    fn walk(v: &Value, prefix: &str, out: &mut Vec<(String, Value)>) {
        match v {
            Value::Table(t) => {
                for (k, x) in t {
                    walk(x, &join(prefix, k), out);
                }
            }
            Value::Array(a) if a.iter().any(|x| x.is_table()) => {
                for (i, x) in a.iter().enumerate() {
                    walk(x, &format!("{prefix}[{i}]"), out);
                }
            }
            _ => out.push((prefix.to_owned(), v.clone())),
        }
    }
    let mut out = Vec::new();
    walk(v, "", &mut out);
    out
}

/// Every table of `v` (dotted keys), for suggestions.
fn tables(v: &Value) -> Vec<String> {
    fn walk(v: &Value, prefix: &str, out: &mut Vec<String>) {
        match v {
            Value::Table(t) => {
                if !prefix.is_empty() {
                    out.push(prefix.to_owned());
                }
                for (k, x) in t {
                    walk(x, &join(prefix, k), out);
                }
            }
            Value::Array(a) => {
                for (i, x) in a.iter().enumerate() {
                    walk(x, &format!("{prefix}[{i}]"), out);
                }
            }
            _ => {}
        }
    }
    let mut out = Vec::new();
    walk(v, "", &mut out);
    out
}

/// The candidate closest to `target` by Levenshtein distance (in characters), if it is
/// close enough to be a likely typo (or shares the last segment).
pub fn closest<'a>(target: &str, candidates: impl IntoIterator<Item = &'a str>) -> Option<String> {
    let last = target.rsplit('.').next().unwrap_or(target);
    let mut best: Option<(usize, &str)> = None;
    for c in candidates {
        let mut d = strsim::levenshtein(target, c);
        if c.rsplit('.').next() == Some(last) {
            d = d.min(2);
        }
        if best.map_or(true, |(bd, bc)| d < bd || (d == bd && c < bc)) {
            best = Some((d, c));
        }
    }
    let (d, c) = best?;
    let limit = (target.chars().count() / 3).max(2);
    (d <= limit).then(|| c.to_owned())
}

/// A short key and the dotted keys it stands for.
pub type Alias = (&'static str, &'static [&'static str]);

/// What went wrong while applying one override to a document.
#[derive(Debug, Clone, PartialEq)]
enum SetError {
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
    short_numbers(&plugin_slots(&joined))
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

/// A deserialisation error and the dotted key of the field at fault.
#[derive(Debug)]
pub struct FieldError<E> {
    /// The deserialiser's error.
    pub error: E,
    /// The dotted key (`valve.pa.valves[0].size`); empty for the document itself.
    pub key: String,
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

/// The value of `doc` at a dotted key (no wildcards), if present.
pub fn value_at<'a>(doc: &'a Value, key: &str) -> Option<&'a Value> {
    let mut v = doc;
    for seg in parse_key(key).ok()? {
        v = match seg {
            Segment::Key(k) => v.get(k.as_str())?,
            Segment::Index(i) => v.get(i)?,
            Segment::Any | Segment::Append => return None,
        };
    }
    Some(v)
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
    match deserialize_tracked::<T, _>(doc) {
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
fn unknown_field(msg: &str) -> Option<String> {
    let rest = msg.split("unknown field `").nth(1)?;
    Some(rest.split('`').next()?.to_owned())
}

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
    let mut doc = Value::try_from(base)
        .map_err(|e| anyhow::anyhow!("{what}: cannot be written as TOML: {e}"))?;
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
                bad(describe_set_error(
                    a,
                    key,
                    &e,
                    &Context::new(&before, &short, what),
                ))
            })?;
            match deserialize_tracked::<T, _>(doc.clone()) {
                Ok(t) => out = Some(t),
                Err(e) => {
                    let failed = Failure {
                        message: clean_message(&e.error.to_string()),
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
            doc = Value::try_from(&t).unwrap_or(doc);
            t
        }
        None => T::deserialize(doc.clone())
            .map_err(|e| anyhow::anyhow!("{what}: does not read back: {e}"))?,
    };
    Ok((value, doc))
}

/// The document an override failed on, for its message.
struct Context<'a> {
    /// The document before the override.
    doc: &'a Value,
    /// The short keys (aliases) it accepts.
    short: &'a [String],
    /// How messages name it ("scenario `paper-250kg`", "robust configuration").
    what: &'a str,
}

impl<'a> Context<'a> {
    fn new(doc: &'a Value, short: &'a [String], what: &'a str) -> Self {
        Self { doc, short, what }
    }
}

/// "; did you mean `k`?" for the key closest to `target` among the document's keys and
/// `extra`; else where the keys are listed: `dh scenario keys` for a scenario, the
/// document's own top-level keys and short keys for any other document (a robust
/// configuration), whose keys that command does not list.
fn suggestion(target: &str, cx: &Context<'_>, extra: &[String]) -> String {
    let leaves: Vec<String> = leaves(cx.doc).into_iter().map(|(k, _)| k).collect();
    let tables = tables(cx.doc);
    let candidates = leaves
        .iter()
        .chain(&tables)
        .chain(extra)
        .chain(cx.short)
        .map(String::as_str);
    if let Some(c) = closest(target, candidates) {
        return format!("; did you mean `{c}`?");
    }
    if cx.what.starts_with("scenario") {
        return "; `dh scenario keys` lists the keys".to_owned();
    }
    let top: Vec<String> = cx
        .doc
        .as_table()
        .map(|t| {
            t.iter()
                .map(|(k, v)| {
                    if v.is_table() {
                        format!("`{k}.*`")
                    } else {
                        format!("`{k}`")
                    }
                })
                .collect()
        })
        .unwrap_or_default();
    let mut hint = format!("; the keys of the {} are {}", cx.what, top.join(", "));
    if !cx.short.is_empty() {
        let short: Vec<String> = cx.short.iter().map(|s| format!("`{s}`")).collect();
        hint.push_str(&format!(" and the short keys {}", short.join(", ")));
    }
    hint
}

fn describe_set_error(a: &Assignment, key: &str, e: &SetError, cx: &Context<'_>) -> String {
    let alias = if key != a.key {
        format!(" (`{}` stands for `{key}`)", a.key)
    } else {
        String::new()
    };
    match e {
        SetError::Missing { path, key: k } => {
            let full = join(path, k);
            let hint = suggestion(key, cx, &[]);
            if full != key && !hint.contains("did you mean") {
                // A whole table is missing, e.g. `outer_loop` of a force-control scenario.
                format!(
                    "--set {}: there is no `{full}` here, so `{key}` cannot be set{alias} (add \
                     the missing table whole, as an inline table: `--set '{full}={{...}}'` with \
                     its `type` and keys, or edit a copy of the document){hint}",
                    a.display()
                )
            } else {
                format!("--set {}: unknown key `{full}`{alias}{hint}", a.display())
            }
        }
        SetError::NotContainer { path, kind } => format!(
            "--set {}: `{path}` is {kind}, it has no field `{}`{alias}",
            a.display(),
            key.strip_prefix(path.as_str())
                .unwrap_or(key)
                .trim_start_matches('.')
        ),
        SetError::Index { path, index, len } => format!(
            "--set {}: `{path}` has {len} entries, there is no index {index}{alias}",
            a.display()
        ),
    }
}

/// Why a document did not deserialise after an override.
struct Failure {
    /// The message, cleaned.
    message: String,
    /// The dotted key of the field at fault.
    at: String,
}

/// Describes a document that no longer deserialises after `--set a` (`key` is the key it
/// stands for, `done` the concrete keys it set). The tracked key of the error tells an
/// unknown key that was set (it is one of `done`) from another field that no longer fits;
/// serde gives the kind of error and the fields it accepts only as message text.
fn describe_type_error(
    a: &Assignment,
    key: &str,
    done: &[String],
    failed: &Failure,
    cx: &Context<'_>,
) -> String {
    let (main, at) = (&failed.message, failed.at.as_str());
    let own = at.is_empty() || at == key || done.iter().any(|d| d == at);
    if let Some(field) = unknown_field(main) {
        if !own {
            // Another field no longer fits: typically a plug-in `type` changed.
            let table = at.rsplit_once('.').map_or("the document", |(t, _)| t);
            let accepted = expected_fields(main)
                .iter()
                .map(|f| format!("`{f}`"))
                .collect::<Vec<_>>()
                .join(", ");
            if accepted.is_empty() {
                // The new type has no fields but `type` (e.g. friction `none`): the old
                // fields cannot stay, and `--set` cannot remove them.
                return format!(
                    "--set {}: after this change `{table}` has a field `{field}` it does not \
                     accept (its new type has no fields besides `type`); edit a copy of the \
                     document and remove the old fields (`dh scenario show NAME > my.toml`)",
                    a.display()
                );
            }
            return format!(
                "--set {}: after this change `{table}` has an unknown field `{field}` (it \
                 accepts {accepted}); set the plug-in's other fields too, or edit a copy of the \
                 scenario (`dh scenario show NAME > my.toml`)",
                a.display()
            );
        }
        // The key was absent and the type does not know it: an unknown key.
        let parent = key.rsplit_once('.').map(|(p, _)| p).unwrap_or("");
        let extra: Vec<String> = expected_fields(main)
            .iter()
            .map(|f| join(parent, f))
            .collect();
        return format!(
            "--set {}: unknown key `{key}`{}",
            a.display(),
            suggestion(key, cx, &extra)
        );
    }
    if own {
        format!(
            "--set {}: {main} (`{key}` = {})",
            a.display(),
            display_value(&a.value)
        )
    } else {
        format!(
            "--set {}: {main} at `{at}` (`{key}` = {})",
            a.display(),
            display_value(&a.value)
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde::Deserialize;

    /// A small typed document for the tests.
    #[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
    #[serde(deny_unknown_fields)]
    struct Example {
        mass: f64,
        count: usize,
        #[serde(default, skip_serializing_if = "Option::is_none")]
        duration: Option<f64>,
        inner: ExampleInner,
    }

    #[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
    #[serde(deny_unknown_fields)]
    struct ExampleInner {
        gain: f64,
        list: Vec<ExampleItem>,
    }

    #[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
    #[serde(deny_unknown_fields)]
    struct ExampleItem {
        size: f64,
    }

    fn example() -> Example {
        Example {
            mass: 250.0,
            count: 6,
            duration: None,
            inner: ExampleInner {
                gain: 1.0,
                list: vec![ExampleItem { size: 1.0 }, ExampleItem { size: 2.0 }],
            },
        }
    }

    fn set(sets: &[&str]) -> anyhow::Result<Example> {
        let sets: Vec<Assignment> = sets
            .iter()
            .map(|s| Assignment::parse(s))
            .collect::<anyhow::Result<_>>()?;
        apply_sets(&example(), "example", &sets, &[("m", &["mass"])]).map(|(e, _)| e)
    }

    #[test]
    fn keys_parse() {
        assert_eq!(
            parse_key("a.b[2].c").unwrap(),
            vec![
                Segment::Key("a".into()),
                Segment::Key("b".into()),
                Segment::Index(2),
                Segment::Key("c".into())
            ]
        );
        assert_eq!(parse_key("valve.*.count").unwrap()[1], Segment::Any);
        assert_eq!(parse_key("l.0").unwrap()[1], Segment::Index(0));
        assert!(parse_key("a..b").is_err());
        assert!(parse_key("a[x]").is_err());
        assert!(parse_key("").is_err());
    }

    #[test]
    fn values_parse() {
        assert_eq!(parse_value("500"), Value::Integer(500));
        assert_eq!(parse_value("1.2e9"), Value::Float(1.2e9));
        assert_eq!(parse_value("true"), Value::Boolean(true));
        assert_eq!(parse_value("rk4"), Value::String("rk4".into()));
        assert_eq!(parse_value("\"a b\""), Value::String("a b".into()));
        assert!(Assignment::parse("x=nan").is_err());
        assert!(Assignment::parse("x=-inf").is_err());
        assert!(Assignment::parse("x").is_err());
    }

    #[test]
    fn sets_apply_with_coercion_and_defaults() {
        let e = set(&[
            "mass=500",
            "count=8.0",
            "inner.list[1].size=3",
            "duration=2",
        ])
        .unwrap();
        assert_eq!(e.mass, 500.0);
        assert_eq!(e.count, 8);
        assert_eq!(e.inner.list[1].size, 3.0);
        assert_eq!(e.duration, Some(2.0));
        assert_eq!(set(&["m=7"]).unwrap().mass, 7.0);
        let e = set(&["inner.list.*.size=5"]).unwrap();
        assert!(e.inner.list.iter().all(|i| i.size == 5.0));
    }

    #[test]
    fn bad_sets_are_named() {
        // Each override and the phrases its error must contain.
        let cases: [(&str, &[&str]); 7] = [
            ("mas=1", &["unknown key `mas`", "did you mean `mass`"]),
            ("inner.gian=1", &["did you mean `inner.gain`"]),
            ("innr.gain=1", &["unknown key `innr`"]),
            ("mass=heavy", &["mass=heavy", "invalid type"]),
            ("count=6.5", &["count=6.5"]),
            ("mass.x=1", &["`mass` is a number"]),
            ("inner.list[5].size=1", &["has 2 entries"]),
        ];
        for (text, phrases) in cases {
            let m = set(&[text]).unwrap_err().to_string();
            for phrase in phrases {
                assert!(m.contains(phrase), "{text}: {m}");
            }
        }
    }

    #[test]
    fn suggestions() {
        assert_eq!(
            closest("plant.mas", ["plant.mass", "plant.bulk_modulus"]),
            Some("plant.mass".into())
        );
        assert_eq!(closest("zzzzzz", ["plant.mass"]), None);
        assert_eq!(
            expected_fields("unknown field `x`, expected one of `a`, `b`"),
            vec!["a".to_string(), "b".to_string()]
        );
        assert_eq!(clean_message("bad\n\nin `mass`\n\nin `plant`\n"), "bad");
    }
}
