//! A `KEY=VALUE` override and TOML values: parsing, checking, writing them short.

use serde::Serialize;
use toml::Value;

use super::parse_key;
use crate::error::bad;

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
    /// `type=rk4` works without quotes, but for a value beginning with `[` or `{`, an array
    /// or inline table that TOML refuses ([`malformed`]: its message). NaN and infinite
    /// numbers are refused, and so is a number out of TOML's range ([`out_of_range`]),
    /// naming the key.
    pub fn parse(text: &str) -> anyhow::Result<Self> {
        let (key, raw) = split_key("--set", text, "KEY=VALUE, e.g. `plant.mass=500`")?;
        if let Some(why) = out_of_range(raw).or_else(|| malformed(raw)) {
            return Err(bad(format!("--set {key}={raw}: `{key}`: {why}")));
        }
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

/// Why `raw`, an array or inline table as written (it begins with `[` or `{`), is no TOML
/// value: TOML's own message (a number out of range inside it, a missing comma, ...).
/// `None` for a valid one and for anything else, which may still be a plain string.
pub fn malformed(raw: &str) -> Option<String> {
    let what = match raw.chars().next() {
        Some('[') => "array",
        Some('{') => "inline table",
        _ => return None,
    };
    let e = toml::from_str::<toml::Table>(&format!("v = {raw}")).err()?;
    let why: Vec<&str> = e
        .message()
        .lines()
        .map(str::trim)
        .filter(|l| !l.is_empty())
        .collect();
    Some(format!(
        "`{raw}` is not a valid TOML {what}: {} (quote it, `\"...\"`, for a string)",
        why.join(", ")
    ))
}

/// Why `raw`, a number as written, is no TOML number: a whole number beyond a 64-bit
/// integer (TOML's integers), or a number beyond a 64-bit float; `None` for anything else
/// (a number in range, or no number). Such a number is refused, not read as a float or as
/// a string: `--set plant.mass=99999999999999999999999` and `mass = 1e400` in a file say so,
/// naming the key.
pub fn out_of_range(raw: &str) -> Option<String> {
    let digits = raw.strip_prefix(['+', '-']).unwrap_or(raw);
    let plain: String = raw.chars().filter(|&c| c != '_').collect();
    let decimal = |s: &str| {
        s.starts_with(|c: char| c.is_ascii_digit())
            && s.chars().all(|c| c.is_ascii_digit() || c == '_')
    };
    if decimal(digits) {
        if plain.parse::<i64>().is_ok() {
            return None;
        }
        let as_float: f64 = plain.parse().ok()?;
        return Some(format!(
            "{raw} is out of range: a whole number is a 64-bit integer, from -2^63 to 2^63 - 1 \
             (9,223,372,036,854,775,807); a larger number is written as a float, e.g. \
             {as_float:e} (a field that takes whole numbers has smaller limits of its own)"
        ));
    }
    let (mantissa, exponent) = digits.split_once(['e', 'E']).unwrap_or((digits, "0"));
    let (whole, fraction) = mantissa.split_once('.').unwrap_or((mantissa, "0"));
    let exponent = exponent.strip_prefix(['+', '-']).unwrap_or(exponent);
    let number = decimal(whole) && decimal(fraction) && decimal(exponent);
    match plain.parse::<f64>() {
        Ok(x) if number && !x.is_finite() => Some(format!(
            "{raw} is out of range: a number is a 64-bit float, at most about 1.8e308 in \
             magnitude"
        )),
        _ => None,
    }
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
/// same number, and a whole number beyond TOML's integers ([`super::wide`]) is its digits.
pub fn display_value(v: &Value) -> String {
    if let Some(n) = super::wide(v) {
        return n.to_string();
    }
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
