//! Tests of keys, values and overrides.

use super::*;
use serde::{Deserialize, Serialize};
use toml::Value;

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
    // An array or inline table TOML refuses says why (it was read as a string).
    let e = Assignment::parse("x=[1,99999999999999999999999]").unwrap_err();
    assert!(e.to_string().contains("not a valid TOML array"), "{e}");
    let e = Assignment::parse(r#"f={type="viscous" coefficient=5}"#).unwrap_err();
    assert!(
        e.to_string().contains("not a valid TOML inline table"),
        "{e}"
    );
    assert!(!e.to_string().contains('\n'), "{e}");
    assert_eq!(
        Assignment::parse(r#"name="[draft]""#).unwrap().value,
        Value::String("[draft]".into())
    );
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
    assert_eq!(
        clean_message("invalid type: unit variant, expected string only"),
        "invalid type: expected a name (a string)"
    );
}

#[test]
fn keys_overlap_through_wildcards_and_prefixes() {
    use super::keys_overlap;
    assert!(keys_overlap("valve.*.count", "valve.pa.count"));
    assert!(keys_overlap("valve.pa.count", "valve.*.count"));
    assert!(keys_overlap("plant.friction", "plant.friction.coefficient"));
    assert!(!keys_overlap("valve.pa.count", "valve.at.count"));
    assert!(!keys_overlap("valve.*.count", "valve.pa.bits"));
    assert!(!keys_overlap("plant.mass", "plant.bulk_modulus"));
}
