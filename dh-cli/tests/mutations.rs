//! The mutation property test (issue 13): scenario documents made from the built-ins by
//! random mutations (a field scaled, sign-flipped, zeroed, made huge or tiny or of the
//! wrong type; a table removed; a key renamed), each loaded, validated and, if valid, run
//! for a short time, in-process. For every case: no panic, and either a clean error (bad
//! input naming a key of the document, or a run stopped at a state bound, naming the time
//! and the quantity) or a run whose every number is finite and within the physical bounds
//! stated in docs/testing.md ("The mutation property test").
//!
//! `DH_MUTATION_CASES=N` runs N cases (default 3000) and `DH_MUTATION_SEED=S` another
//! sequence; a failure prints the case's seed, its mutations and the document.

use std::panic::{catch_unwind, AssertUnwindSafe};
use std::time::Instant;

use dh_cli::error::{exit_code, EXIT_BAD_INPUT};
use dh_cli::fuzzing::non_finite;
use dh_cli::keys::leaves;
use dh_cli::scenario::{Format, Resolved, Source, BUILTINS};
use dh_core::{build_tables, DhError};
use dh_plants::cylinder::limits::CylinderLimits;
use dh_plants::CylinderConfig;
use toml::Value;

/// SplitMix64: a small, seeded, reproducible generator.
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    fn below(&mut self, n: usize) -> usize {
        (self.next() % n as u64) as usize
    }

    fn unit(&mut self) -> f64 {
        (self.next() >> 11) as f64 / (1u64 << 53) as f64
    }
}

/// The key path of a leaf or table, split at dots and array indices.
fn segments(key: &str) -> Vec<String> {
    key.replace('[', ".[")
        .split('.')
        .filter(|s| !s.is_empty())
        .map(str::to_owned)
        .collect()
}

/// The value at `path` in `doc`, mutably.
fn at<'a>(doc: &'a mut Value, path: &[String]) -> Option<&'a mut Value> {
    let mut v = doc;
    for s in path {
        v = match s.strip_prefix('[').and_then(|i| i.strip_suffix(']')) {
            Some(i) => v.get_mut(i.parse::<usize>().ok()?)?,
            None => v.get_mut(s.as_str())?,
        };
    }
    Some(v)
}

/// Every table key of `doc` (dotted), for removals and renames.
fn tables(v: &Value, prefix: &str, out: &mut Vec<String>) {
    if let Value::Table(t) = v {
        for (k, x) in t {
            let p = if prefix.is_empty() {
                k.clone()
            } else {
                format!("{prefix}.{k}")
            };
            if x.is_table() {
                out.push(p.clone());
                tables(x, &p, out);
            }
        }
    }
}

/// Mutates `doc` once; returns what it did.
fn mutate(doc: &mut Value, rng: &mut Rng) -> String {
    let kind = rng.below(100);
    if kind < 4 {
        // Remove a table.
        let mut ts = Vec::new();
        tables(doc, "", &mut ts);
        let key = ts[rng.below(ts.len())].clone();
        let mut path = segments(&key);
        let last = path.pop().unwrap();
        if let Some(Value::Table(t)) = at(doc, &path) {
            t.remove(&last);
        }
        return format!("remove {key}");
    }
    let all = leaves(doc);
    let (key, old) = all[rng.below(all.len())].clone();
    let path = segments(&key);
    if kind < 8 {
        // Rename a key: a typo in its last segment.
        let (parent, last) = path.split_at(path.len() - 1);
        let last = &last[0];
        if last.starts_with('[') {
            return format!("rename {key} (an index: unchanged)");
        }
        let renamed = if rng.below(2) == 0 {
            format!("{last}x")
        } else {
            last.chars().skip(1).collect()
        };
        if let Some(Value::Table(t)) = at(doc, parent) {
            if let Some(v) = t.remove(last) {
                t.insert(renamed.clone(), v);
            }
        }
        return format!("rename {key} -> {renamed}");
    }
    let new = match (kind, &old) {
        (8..=12, _) => match rng.below(4) {
            0 => Value::String("x".into()),
            1 => Value::Boolean(true),
            2 => Value::Array(vec![Value::Integer(1)]),
            _ => Value::Table(toml::Table::new()),
        },
        (_, Value::Float(_) | Value::Integer(_)) => {
            let x = match &old {
                Value::Float(f) => *f,
                Value::Integer(i) => *i as f64,
                _ => unreachable!(),
            };
            let y = match kind {
                // Mild changes, half the cases: a factor between 1/3 and 3.
                13..=62 => x * (3f64).powf(2.0 * rng.unit() - 1.0),
                63..=69 => x * 10f64.powi(rng.below(13) as i32 - 6),
                70..=76 => -x,
                77..=83 => 0.0,
                84..=91 => [1e300, -1e300, 1e30, 1e12][rng.below(4)],
                _ => [1e-300, 1e-30, 1e-12, -1e-300][rng.below(4)],
            };
            match &old {
                // A count stays a whole number (rounded), unless made huge or tiny.
                Value::Integer(_) if y.round().abs() < 9e15 && (y == 0.0 || y.abs() >= 0.5) => {
                    Value::Integer(y.round() as i64)
                }
                _ => Value::Float(y),
            }
        }
        (_, Value::Boolean(b)) => Value::Boolean(!b),
        (_, Value::String(s)) => Value::String(format!("{s}x")),
        _ => Value::Float(f64::from(rng.below(100) as u32)),
    };
    let text = dh_cli::keys::display_value(&new);
    if let Some(v) = at(doc, &path) {
        *v = new;
    }
    format!("{key} = {text}")
}

/// A successful run's chamber pressures stay below the supply plus this many supply spans
/// (supply minus cavitation floor): 11 x the supply for a floor at 0. The plant itself
/// stops a run only at 1000 spans; a valve cannot exceed the supply, and the loads and
/// speeds the limits allow stay far below this (docs/testing.md).
const PRESSURE_SPANS: f64 = 10.0;

/// The outcome of one case.
#[derive(Debug, Default)]
struct Counts {
    cases: usize,
    unparsed: usize,
    refused: usize,
    skipped: usize,
    stopped: usize,
    simulated: usize,
    cylinder_checked: usize,
    max_pressure_over_supply_spans: f64,
    max_speed_over_bound: f64,
}

/// Whether `message` names one of the keys (or a prefix of one) of `doc` or `mutated`,
/// as `` `key` ``: a leaf, or a table (an empty one has no leaves: `run.sample_timex = {}`).
fn names_a_key(message: &str, docs: &[&Value]) -> bool {
    let mut keys: Vec<String> = Vec::new();
    for d in docs {
        tables(d, "", &mut keys);
        for (k, _) in leaves(d) {
            let segs = segments(&k);
            for n in 1..=segs.len() {
                keys.push(segs[..n].join(".").replace(".[", "["));
            }
        }
    }
    message
        .split('`')
        .skip(1)
        .step_by(2)
        .any(|q| keys.iter().any(|k| k == q) || q.is_empty())
}

/// Runs one case: `doc` mutated `n` times, run for `duration` seconds at most.
fn case(seed: u64, counts: &mut Counts) -> Result<(), String> {
    let mut rng = Rng(seed);
    let base = &BUILTINS[rng.below(BUILTINS.len())];
    let original = Resolved::load(base.name, &[]).unwrap().document;
    let mut doc = original.clone();
    // One mutation in 60 % of the cases, two in 25 %, three in 15 %.
    let n = match rng.below(20) {
        0..=11 => 1,
        12..=16 => 2,
        _ => 3,
    };
    let mut did: Vec<String> = (0..n).map(|_| mutate(&mut doc, &mut rng)).collect();
    // Cap the simulated time (0.05 ... 0.2 s) unless a mutation shortened it.
    let cap = 0.05 + 0.15 * rng.unit();
    if let Some(Value::Table(run)) = doc.get_mut("run") {
        let asked = run.get("duration").and_then(Value::as_float);
        if !asked.is_some_and(|d| d <= cap) {
            run.insert("duration".into(), Value::Float(cap));
        }
    }
    let json = rng.below(5) == 0;
    let (format, text) = if json {
        (Format::Json, serde_json::to_string(&doc).unwrap())
    } else {
        (Format::Toml, toml::to_string(&doc).unwrap())
    };
    did.push(format!(
        "{} from {}",
        if json { "json" } else { "toml" },
        base.name
    ));
    let describe = |why: &str| format!("case {seed:#x} ({}): {why}\n{text}", did.join("; "));
    let src = Source {
        label: "case".into(),
        default_name: "case".into(),
        text: text.clone(),
        format,
        builtin: false,
    };
    counts.cases += 1;
    let resolved = match Resolved::unchecked(&src, &[]) {
        Ok(r) => r,
        Err(e) => {
            counts.unparsed += 1;
            let m = format!("{e:#}");
            if exit_code(&e) != EXIT_BAD_INPUT || !names_a_key(&m, &[&original, &doc]) {
                return Err(describe(&format!("a parse error that names no key: {m}")));
            }
            return Ok(());
        }
    };
    if let Err(e) = resolved.build() {
        counts.refused += 1;
        let m = format!("{e:#}");
        if exit_code(&e) != EXIT_BAD_INPUT || !names_a_key(&m, &[&original, &doc]) {
            return Err(describe(&format!(
                "a validation error that names no key: {m}"
            )));
        }
        return Ok(());
    }
    // Work the other limits bound (integration steps, trace size, candidate tables) is not
    // this test's: skip runs that would take long.
    let s = &resolved.scenario;
    let duration = s.run.duration.unwrap_or(0.0);
    let step = resolved
        .number("plant.integration_step")
        .unwrap_or(25e-6)
        .min(s.run.sensor_period);
    if duration / step > 2e6 || duration / s.run.sensor_period > 2e5 {
        counts.skipped += 1;
        return Ok(());
    }
    let done = match dh_cli::commands::simulate::simulate(resolved.clone()) {
        Ok(d) => d,
        Err(e) => {
            counts.stopped += 1;
            let dh = e.chain().find_map(|c| c.downcast_ref::<DhError>());
            let ok = matches!(
                dh,
                Some(DhError::StateOutOfBounds { .. })
                    | Some(DhError::NonFiniteState { .. })
                    | Some(DhError::NonFinitePressure { .. })
            );
            let m = format!("{e:#}");
            if !ok || !m.contains("t = ") {
                return Err(describe(&format!(
                    "a run failed without a state bound: {m}"
                )));
            }
            return Ok(());
        }
    };
    counts.simulated += 1;
    let trace = &done.result.trace;
    let stroke = s.cylinder.stroke;
    if let Some(what) = non_finite(trace, &done.result.metrics) {
        return Err(describe(&what));
    }
    for row in &trace.rows {
        let st = &row.state;
        if !(0.0..=stroke).contains(&st.position) {
            return Err(describe(&format!(
                "position {} outside [0, {stroke}] at t = {}",
                st.position, row.time
            )));
        }
    }
    // The cylinder's bounds.
    let plant = doc.get("plant").cloned().unwrap();
    if plant.get("type").and_then(Value::as_str) == Some("cylinder") {
        let mut plant = plant;
        plant.as_table_mut().unwrap().remove("type");
        let config: CylinderConfig = plant.try_into().unwrap();
        let tables = build_tables(&s.valve).unwrap();
        let limits = CylinderLimits::of(&config, &s.cylinder, &tables);
        let floor = config.cavitation_pressure;
        let span = config.supply_pressure - floor;
        let speed_bound = limits.speed_bound_m_per_s();
        counts.cylinder_checked += 1;
        for row in &trace.rows {
            let st = &row.state;
            for p in [st.pressure_a, st.pressure_b] {
                let spans = (p - config.supply_pressure) / span;
                counts.max_pressure_over_supply_spans =
                    counts.max_pressure_over_supply_spans.max(spans);
                let top = config.supply_pressure + PRESSURE_SPANS * span;
                if p < floor || p > top {
                    return Err(describe(&format!(
                        "pressure {p} outside [{floor}, {top}] at t = {}",
                        row.time
                    )));
                }
            }
            let ratio = st.velocity.abs() / speed_bound;
            counts.max_speed_over_bound = counts.max_speed_over_bound.max(ratio);
            if ratio > 1.0 {
                return Err(describe(&format!(
                    "speed {} above the bound {speed_bound} m/s at t = {}",
                    st.velocity, row.time
                )));
            }
        }
    }
    Ok(())
}

#[test]
fn mutated_scenarios_are_refused_cleanly_or_run_within_physical_bounds() {
    let cases: usize = std::env::var("DH_MUTATION_CASES")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(3000);
    let seed: u64 = std::env::var("DH_MUTATION_SEED")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(13);
    let mut counts = Counts::default();
    let mut master = Rng(seed);
    let t0 = Instant::now();
    let mut failures = Vec::new();
    for _ in 0..cases {
        let s = master.next();
        match catch_unwind(AssertUnwindSafe(|| case(s, &mut counts))) {
            Ok(Ok(())) => {}
            Ok(Err(why)) => failures.push(why),
            Err(_) => failures.push(format!("case {s:#x} panicked (DH_MUTATION_SEED={seed})")),
        }
        if failures.len() >= 5 {
            break;
        }
    }
    println!(
        "{} cases in {:.1} s: {} unparsed, {} refused, {} skipped (long runs: other limits), {} \
         stopped at a state bound, {} simulated ({} cylinders checked; highest pressure {:.2} \
         spans above the supply, highest speed {:.3} of its bound)",
        counts.cases,
        t0.elapsed().as_secs_f64(),
        counts.unparsed,
        counts.refused,
        counts.skipped,
        counts.stopped,
        counts.simulated,
        counts.cylinder_checked,
        counts.max_pressure_over_supply_spans,
        counts.max_speed_over_bound
    );
    assert!(failures.is_empty(), "{}", failures.join("\n\n"));
    assert!(
        counts.simulated * 10 >= counts.cases * 3,
        "only {} of {} cases simulated",
        counts.simulated,
        counts.cases
    );
}
