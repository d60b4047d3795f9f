//! The grid keys of a sweep (`--vary KEY=V1,V2,...` or `KEY=START:STOP:N`) and every
//! combination of their values.

use serde::Serialize;
use toml::Value;

use crate::error::bad;
use crate::keys::{is_finite, malformed, out_of_range, parse_value, split_key};
use crate::montecarlo::RandomVary;

use crate::ui::{count, grouped};

use super::{parse_count, BadCount, MAX_RUNS};

/// One varied key and its values.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Vary {
    /// The dotted key.
    pub key: String,
    /// The values, as TOML values.
    #[serde(serialize_with = "serialize_values")]
    pub values: Vec<Value>,
    /// The values as written (for the CSV).
    #[serde(skip)]
    pub raw: Vec<String>,
}

fn serialize_values<S: serde::Serializer>(v: &[Value], s: S) -> Result<S::Ok, S::Error> {
    s.collect_seq(v.iter().map(json_value))
}

/// The comma-separated TOML values of `list`, split at the commas outside arrays, inline
/// tables and strings (`{type="viscous", coefficient=50},{type="none"}` is two values).
fn split_values(list: &str) -> Vec<String> {
    let mut values = Vec::new();
    let (mut depth, mut quote, mut start) = (0usize, None::<char>, 0);
    let mut chars = list.char_indices();
    while let Some((i, c)) = chars.next() {
        match (quote, c) {
            (Some('"'), '\\') => {
                chars.next();
            }
            (Some(q), c) if c == q => quote = None,
            (Some(_), _) => {}
            (None, '"' | '\'') => quote = Some(c),
            (None, '[' | '{') => depth += 1,
            (None, ']' | '}') => depth = depth.saturating_sub(1),
            (None, ',') if depth == 0 => {
                values.push(list[start..i].trim().to_owned());
                start = i + 1;
            }
            _ => {}
        }
    }
    values.push(list[start..].trim().to_owned());
    values
}

/// The `N` values of the range `list` (`START:STOP:N`) of `--vary KEY=...`, as TOML text.
fn range_values(key: &str, list: &str) -> anyhow::Result<Vec<String>> {
    let p: Vec<&str> = list.split(':').collect();
    let err = |why: &str| bad(format!("--vary {key}={list}: {why} (START:STOP:N)"));
    let a: f64 = p[0]
        .trim()
        .parse()
        .map_err(|_| err("START is not a number"))?;
    let b: f64 = p[1]
        .trim()
        .parse()
        .map_err(|_| err("STOP is not a number"))?;
    // Refused before the values are built: a range alone may not exceed the cap on the runs
    // of the whole sweep.
    let n = parse_count(p[2], MAX_RUNS).map_err(|e| match e {
        BadCount::TooLarge(n) => err(&format!(
            "N = {n} is more than the {} runs a sweep may have",
            count(MAX_RUNS)
        )),
        BadCount::NotDigits(n) => err(&format!("write N in digits: {n}")),
        BadCount::NotWhole => err("N is not a whole number"),
    })?;
    if !(a.is_finite() && b.is_finite()) {
        return Err(err("START and STOP must be finite"));
    }
    if n == 0 {
        return Err(err("N must be at least 1"));
    }
    // The ends are START and STOP: one point cannot be both (it ran START alone).
    if n == 1 && a != b {
        return Err(err(
            "N = 1 runs START alone, not STOP: give N >= 2 for both ends, or START = STOP (or \
             list the values V1,V2,...)",
        ));
    }
    Ok((0..n)
        .map(|i| {
            // Exact values: the ends are START and STOP as given, the points between them
            // unrounded (1e-10:4e-10:4 is 1e-10, 2e-10, 3e-10, 4e-10).
            let x = if n == 1 || i == 0 {
                a
            } else if i == n - 1 {
                b
            } else {
                a + (b - a) * i as f64 / (n - 1) as f64
            };
            // Whole numbers as integers (counts), others in their shortest exact text.
            if x.fract() == 0.0 && x.abs() < 1e15 {
                format!("{}", x as i64)
            } else {
                // `1e300`, which TOML reads as a float (`{x}` would be 301 digits, too large
                // an integer for TOML).
                dh_core::error::Number(x).to_string()
            }
        })
        .collect())
}

/// A TOML value as JSON.
pub fn json_value(v: &Value) -> serde_json::Value {
    serde_json::to_value(v).unwrap_or(serde_json::Value::Null)
}

impl Vary {
    /// Parses `KEY=V1,V2,...` or `KEY=START:STOP:N`.
    pub fn parse(text: &str) -> anyhow::Result<Self> {
        let (key, list) = split_key("--vary", text, "KEY=V1,V2,... or KEY=START:STOP:N")?;
        // A range is three numbers: anything with a comma, array, table or string is a list.
        let raw = if list.matches(':').count() == 2 && !list.contains([',', '[', '{', '"', '\'']) {
            range_values(key, list)?
        } else {
            split_values(list)
        };
        if raw.iter().any(String::is_empty) {
            return Err(bad(format!("--vary {key}={list}: an empty value")));
        }
        if let Some(why) = raw
            .iter()
            .find_map(|r| out_of_range(r).or_else(|| malformed(r)))
        {
            return Err(bad(format!("--vary {key}={list}: `{key}`: {why}")));
        }
        let values: Vec<Value> = raw.iter().map(|r| parse_value(r)).collect();
        if let Some(i) = values.iter().position(|v| !is_finite(v)) {
            return Err(bad(format!(
                "--vary {key}={list}: `{}` is not a finite number",
                raw[i]
            )));
        }
        Ok(Self {
            key: key.to_owned(),
            values,
            raw,
        })
    }
}

/// The runs of a sweep of `vary` with `samples` per combination (1 without Monte Carlo),
/// by arithmetic: refused (as bad input) above [`MAX_RUNS`], the message naming the count,
/// each key and its number of values, and the samples.
pub fn run_count(vary: &[Vary], samples: usize) -> anyhow::Result<usize> {
    // In u128: each key has at most MAX_RUNS values, so a product of a few keys overflows
    // usize only with many keys; saturation then reads as "more than".
    let runs = vary.iter().fold(samples as u128, |n, v| {
        n.saturating_mul(v.values.len() as u128)
    });
    if runs <= MAX_RUNS as u128 {
        return Ok(runs as usize);
    }
    let mut parts: Vec<String> = vary
        .iter()
        .map(|v| format!("{} values of {}", count(v.values.len()), v.key))
        .collect();
    if samples > 1 || vary.is_empty() {
        parts.push(format!("{} samples", count(samples)));
    }
    let runs = if runs == u128::MAX {
        format!("more than {}", grouped(u128::MAX))
    } else {
        grouped(runs)
    };
    Err(bad(format!(
        "the sweep would need {runs} runs ({}), more than the {} runs a sweep may have",
        parts.join(" x "),
        count(MAX_RUNS)
    )))
}

/// Every combination of the values (the first key varies slowest), as indices; refused as
/// [`run_count`] refuses.
pub fn grid(vary: &[Vary]) -> anyhow::Result<Vec<Vec<usize>>> {
    let count = run_count(vary, 1)?;
    let mut out = Vec::with_capacity(count);
    for mut i in 0..count {
        let mut idx = vec![0; vary.len()];
        for (k, v) in vary.iter().enumerate().rev() {
            idx[k] = i % v.values.len();
            i /= v.values.len();
        }
        out.push(idx);
    }
    Ok(out)
}

/// Reads `--vary` texts: distributions (`KEY=normal:...`) are random keys, the rest grid
/// keys, each in the order given.
pub fn parse_varies(texts: &[String]) -> anyhow::Result<(Vec<Vary>, Vec<RandomVary>)> {
    let (mut vary, mut random) = (Vec::new(), Vec::new());
    for t in texts {
        if RandomVary::is_random(t) {
            random.push(RandomVary::parse(t)?);
        } else {
            vary.push(Vary::parse(t)?);
        }
    }
    Ok((vary, random))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn vary_lists_and_ranges() {
        let v = Vary::parse("plant.mass=250, 375,500").unwrap();
        assert_eq!(v.raw, vec!["250", "375", "500"]);
        let v = Vary::parse("plant.mass=250:500:3").unwrap();
        assert_eq!(v.raw, vec!["250", "375", "500"]);
        assert_eq!(v.values[1], Value::Integer(375));
        let v = Vary::parse("x=0:1:3").unwrap();
        assert_eq!(v.values[1], Value::Float(0.5));
        // Tables, arrays and strings are whole values: their commas do not split.
        let v =
            Vary::parse(r#"plant.friction={type="none"},{ type = "viscous", coefficient = 50 }"#)
                .unwrap();
        assert_eq!(
            v.raw,
            [
                r#"{type="none"}"#,
                r#"{ type = "viscous", coefficient = 50 }"#
            ]
        );
        assert!(matches!(v.values[1], Value::Table(_)));
        let v = Vary::parse(r#"k=[1, 2],[3],"a,b",'c,d',"e\",f""#).unwrap();
        assert_eq!(v.raw, ["[1, 2]", "[3]", r#""a,b""#, "'c,d'", r#""e\",f""#]);
        let v = Vary::parse(r#"name="a:b:c",x"#).unwrap();
        assert_eq!(v.raw.len(), 2);
        for bad in [
            "x",
            "x=",
            "x=1,,2",
            "x=1:2:0",
            "x=a:2:3",
            "x=1,nan",
            "=1,2",
            "x={a=1 b=2}",
            "x=[1,99999999999999999999999]",
        ] {
            assert!(Vary::parse(bad).is_err(), "{bad}");
        }
        let g = grid(&[
            Vary::parse("a=1,2").unwrap(),
            Vary::parse("b=1,2,3").unwrap(),
        ])
        .unwrap();
        assert_eq!(g.len(), 6);
        assert_eq!(g[0], vec![0, 0]);
        assert_eq!(g[1], vec![0, 1]);
        assert_eq!(g[5], vec![1, 2]);
    }

    #[test]
    fn the_run_limit_names_the_count_and_the_keys() {
        let v = [
            Vary::parse("plant.mass=200:600:1001").unwrap(),
            Vary::parse("plant.bulk_modulus=7e8:1.4e9:100").unwrap(),
        ];
        let e = run_count(&v, 1).unwrap_err().to_string();
        assert_eq!(
            e,
            "the sweep would need 100,100 runs (1,001 values of plant.mass x 100 values of \
             plant.bulk_modulus), more than the 100,000 runs a sweep may have"
        );
        let e = run_count(&v[1..], 1001).unwrap_err().to_string();
        assert!(
            e.contains("100,100 runs (100 values of plant.bulk_modulus x 1,001 samples)"),
            "{e}"
        );
        assert_eq!(run_count(&v[1..], 1000).unwrap(), 100_000);
        let many = vec![v[0].clone(); 8];
        let e = run_count(&many, 1).unwrap_err().to_string();
        assert!(
            e.contains("would need 1,008,028,056,070,056,028,008,001 runs"),
            "{e}"
        );
    }
}
