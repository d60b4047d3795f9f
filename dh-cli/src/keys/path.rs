//! Dotted keys (`valve.pa.valves[0].size`, `valve.*.count`) and walking a document by them.

use toml::Value;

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

/// Whether setting `a` and setting `b` can touch the same value: segment by segment equal,
/// or either is `*`, over the shorter key (so a table and a key inside it overlap too).
/// Keys that do not parse overlap only when their texts are equal.
pub fn keys_overlap(a: &str, b: &str) -> bool {
    match (parse_key(a), parse_key(b)) {
        (Ok(x), Ok(y)) => x
            .iter()
            .zip(&y)
            .all(|(s, t)| s == t || *s == Segment::Any || *t == Segment::Any),
        _ => a == b,
    }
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
pub(super) fn join(prefix: &str, key: &str) -> String {
    if prefix.is_empty() {
        key.to_owned()
    } else {
        format!("{prefix}.{key}")
    }
}

/// The dotted key of the first value of `v` (in document order, arrays by index) that
/// `wanted` accepts; `None` if none does.
pub fn find_key(v: &Value, wanted: &dyn Fn(&Value) -> bool) -> Option<String> {
    fn walk(v: &Value, here: &str, wanted: &dyn Fn(&Value) -> bool) -> Option<String> {
        if wanted(v) {
            return Some(here.to_owned());
        }
        match v {
            Value::Table(t) => t.iter().find_map(|(k, x)| walk(x, &join(here, k), wanted)),
            Value::Array(a) => {
                (a.iter().enumerate()).find_map(|(i, x)| walk(x, &format!("{here}[{i}]"), wanted))
            }
            _ => None,
        }
    }
    walk(v, "", wanted)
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
pub(super) fn tables(v: &Value) -> Vec<String> {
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
