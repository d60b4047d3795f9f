//! Whole numbers beyond TOML's integers in a document: 2^63 ... 2^64 - 1, a `u64` such as
//! an opening code of a 64-valve DFCU with valve 63 open (`valve.X.openings`), which a JSON
//! scenario can write and a TOML one cannot (a TOML integer is signed 64-bit).
//!
//! In a [`Value`] document such a number is a string of its own, a private mark followed by
//! its digits (a "wide" number, [`wide`]). [`to_document`] writes it so where toml's
//! serialiser gives up, [`from_document`] reads a document that holds one through JSON,
//! which has such numbers, [`Json`] writes the document as JSON and
//! [`display_value`](super::display_value) shows the number as its digits. A document
//! without one is written and read by toml alone, as it always was.

use std::fmt;

use serde::de::{self, DeserializeOwned, DeserializeSeed, MapAccess, SeqAccess, Visitor};
use serde::ser::{SerializeMap, SerializeSeq};
use serde::{Deserializer, Serialize, Serializer};
use toml::Value;

use super::{deserialize_tracked, find_key, value_at, FieldError};

/// What a wide number's string starts with (no scenario string starts so: [`parse_json`]
/// refuses one).
const MARK: &str = "\0dh: u64 ";

/// The number `v` stands for if it is a wide number (above `i64::MAX`).
pub fn wide(v: &Value) -> Option<u64> {
    v.as_str()?.strip_prefix(MARK)?.parse().ok()
}

/// Whether `doc` holds a wide number.
pub fn has_wide(doc: &Value) -> bool {
    match doc {
        Value::Table(t) => t.values().any(has_wide),
        Value::Array(a) => a.iter().any(has_wide),
        v => wide(v).is_some(),
    }
}

/// The first wide number of `doc` (in document order) and its dotted key
/// (`valve.pa.openings[3]`).
pub fn first_wide(doc: &Value) -> Option<(String, u64)> {
    let key = find_key(doc, &|v| wide(v).is_some())?;
    let n = wide(value_at(doc, &key)?)?;
    Some((key, n))
}

/// `t` as a document, as `Value::try_from`; where that fails because `t` holds a whole
/// number beyond TOML's integers, the document with such numbers wide. Any other failure is
/// toml's error.
pub fn to_document<T: Serialize + ?Sized>(t: &T) -> Result<Value, toml::ser::Error> {
    let error = match Value::try_from(t) {
        Ok(doc) => return Ok(doc),
        Err(e) => e,
    };
    // JSON keeps the fields in the order they serialise and has the numbers; an absent
    // optional field (`null` there) is left out, as toml leaves it out.
    let doc = serde_json::to_string(t)
        .ok()
        .and_then(|text| parse(&text, true).ok());
    match doc {
        Some(doc) if has_wide(&doc) => Ok(doc),
        _ => Err(error),
    }
}

/// JSON `text` as a document, a whole number beyond TOML's integers wide; a `null` is an
/// error, as it is for `toml::Value`.
pub fn parse_json(text: &str) -> Result<Value, serde_json::Error> {
    parse(text, false)
}

fn parse(text: &str, drop_nulls: bool) -> Result<Value, serde_json::Error> {
    let mut de = serde_json::Deserializer::from_str(text);
    let doc = Doc { drop_nulls }.deserialize(&mut de)?;
    de.end()?;
    doc.ok_or_else(|| de::Error::custom("the document is null"))
}

/// Deserialises `T` from `doc`, tracking the key of an error ([`deserialize_tracked`]); the
/// error is the deserialiser's message. A document with a wide number is read as JSON.
pub fn from_document<T: DeserializeOwned>(doc: Value) -> Result<T, FieldError<String>> {
    if !has_wide(&doc) {
        return deserialize_tracked::<T, _>(doc).map_err(|e| FieldError {
            error: e.error.to_string(),
            key: e.key,
        });
    }
    let text = serde_json::to_string(&Json(&doc)).map_err(|e| FieldError {
        error: e.to_string(),
        key: String::new(),
    })?;
    let mut de = serde_json::Deserializer::from_str(&text);
    deserialize_tracked::<T, _>(&mut de).map_err(|e| {
        // serde_json ends its message with the place in the one-line text: no use here.
        let message = e.error.to_string();
        let message = match message.rfind(" at line ") {
            Some(i) => message[..i].to_owned(),
            None => message,
        };
        FieldError {
            error: message,
            key: e.key,
        }
    })
}

/// A document written as JSON (`serde_json::to_string_pretty(&Json(&doc))`): its tables in
/// their order, a wide number as the number.
#[derive(Debug, Clone, Copy)]
pub struct Json<'a>(pub &'a Value);

impl Serialize for Json<'_> {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        match self.0 {
            Value::String(text) => match wide(self.0) {
                Some(n) => s.serialize_u64(n),
                None => s.serialize_str(text),
            },
            Value::Integer(i) => s.serialize_i64(*i),
            Value::Float(f) => s.serialize_f64(*f),
            Value::Boolean(b) => s.serialize_bool(*b),
            Value::Datetime(d) => s.serialize_str(&d.to_string()),
            Value::Array(a) => {
                let mut seq = s.serialize_seq(Some(a.len()))?;
                for x in a {
                    seq.serialize_element(&Json(x))?;
                }
                seq.end()
            }
            Value::Table(t) => {
                let mut map = s.serialize_map(Some(t.len()))?;
                for (k, x) in t {
                    map.serialize_entry(k, &Json(x))?;
                }
                map.end()
            }
        }
    }
}

/// Reads any self-describing value as a document value; `None` is a `null`, dropped from a
/// table with `drop_nulls` (an error otherwise, and in an array).
#[derive(Debug, Clone, Copy)]
struct Doc {
    drop_nulls: bool,
}

impl<'de> DeserializeSeed<'de> for Doc {
    type Value = Option<Value>;

    fn deserialize<D: Deserializer<'de>>(self, d: D) -> Result<Self::Value, D::Error> {
        d.deserialize_any(self)
    }
}

impl<'de> Visitor<'de> for Doc {
    type Value = Option<Value>;

    fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
        f.write_str("a document value")
    }

    fn visit_bool<E>(self, b: bool) -> Result<Self::Value, E> {
        Ok(Some(Value::Boolean(b)))
    }

    fn visit_i64<E>(self, i: i64) -> Result<Self::Value, E> {
        Ok(Some(Value::Integer(i)))
    }

    fn visit_u64<E>(self, n: u64) -> Result<Self::Value, E> {
        Ok(Some(i64::try_from(n).map_or_else(
            |_| Value::String(format!("{MARK}{n}")),
            Value::Integer,
        )))
    }

    fn visit_f64<E>(self, x: f64) -> Result<Self::Value, E> {
        Ok(Some(Value::Float(x)))
    }

    fn visit_str<E: de::Error>(self, s: &str) -> Result<Self::Value, E> {
        if s.starts_with(MARK) {
            return Err(E::custom("a string that starts with a NUL character"));
        }
        Ok(Some(Value::String(s.to_owned())))
    }

    fn visit_unit<E: de::Error>(self) -> Result<Self::Value, E> {
        if self.drop_nulls {
            Ok(None)
        } else {
            Err(E::invalid_type(de::Unexpected::Unit, &self))
        }
    }

    fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<Self::Value, A::Error> {
        let mut out = Vec::new();
        let item = Doc { drop_nulls: false };
        while let Some(x) = seq.next_element_seed(item)? {
            out.push(x.ok_or_else(|| de::Error::invalid_type(de::Unexpected::Unit, &self))?);
        }
        Ok(Some(Value::Array(out)))
    }

    fn visit_map<A: MapAccess<'de>>(self, mut map: A) -> Result<Self::Value, A::Error> {
        let mut out = toml::Table::new();
        while let Some(k) = map.next_key::<String>()? {
            if out.contains_key(&k) {
                // As `toml::Value` reads JSON.
                return Err(de::Error::custom(format!("duplicate key: `{k}`")));
            }
            if let Some(x) = map.next_value_seed(self)? {
                out.insert(k, x);
            }
        }
        Ok(Some(Value::Table(out)))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[derive(Debug, PartialEq, serde::Serialize, serde::Deserialize)]
    struct Doc2 {
        name: String,
        #[serde(skip_serializing_if = "Option::is_none")]
        note: Option<String>,
        codes: Vec<u64>,
        mass: f64,
    }

    #[test]
    fn a_wide_number_round_trips_through_the_document() {
        let t = Doc2 {
            name: "x".into(),
            note: None,
            codes: vec![1, 1 << 63, u64::MAX],
            mass: 250.0,
        };
        assert!(Value::try_from(&t).is_err(), "toml cannot hold 2^63");
        let doc = to_document(&t).unwrap();
        assert_eq!(
            first_wide(&doc),
            Some(("codes[1]".to_owned(), 1 << 63)),
            "{doc:?}"
        );
        // The order of the fields is kept, the absent one left out.
        let keys: Vec<&String> = doc.as_table().unwrap().keys().collect();
        assert_eq!(keys, ["name", "codes", "mass"]);
        assert_eq!(from_document::<Doc2>(doc.clone()).unwrap(), t);
        let json = serde_json::to_string(&Json(&doc)).unwrap();
        assert_eq!(
            json,
            r#"{"name":"x","codes":[1,9223372036854775808,18446744073709551615],"mass":250.0}"#
        );
        assert_eq!(parse_json(&json).unwrap(), doc);
        // A document without a wide number is toml's own.
        let narrow = Doc2 {
            codes: vec![1, 2],
            ..t
        };
        let doc = to_document(&narrow).unwrap();
        assert_eq!(doc, Value::try_from(&narrow).unwrap());
        assert_eq!(first_wide(&doc), None);
        // An error of a wide document names the key, without serde_json's place.
        let mut bad = to_document(&Doc2 {
            codes: vec![1 << 63],
            ..narrow
        })
        .unwrap();
        bad["mass"] = Value::String("heavy".into());
        let e = from_document::<Doc2>(bad).unwrap_err();
        assert_eq!(e.key, "mass");
        assert_eq!(
            e.error, "invalid type: string \"heavy\", expected f64",
            "{}",
            e.error
        );
        // The mark is no string a document may hold.
        assert!(parse_json("{\"name\": \"\\u0000dh: u64 5\"}").is_err());
        assert!(parse_json("{\"name\": null}").is_err());
        assert!(parse_json("{\"a\": 1, \"a\": 2}").is_err());
        assert!(serde_json::from_str::<Value>("{\"a\": 1, \"a\": 2}").is_err());
    }
}
