//! Scenarios: the built-in files, loading a scenario by name or path, and resolving it
//! with `--set` overrides into a validated [`dh_core::Scenario`].
//!
//! [`load`] does all of it in one call, as every command does:
//!
//! ```
//! let r = dh_cli::scenario::load("paper-250kg", &["plant.mass=400", "run.duration=0.1"]).unwrap();
//! assert_eq!(r.name, "paper-250kg");
//! assert_eq!(r.number("plant.mass"), Some(400.0));
//! let trace = r.build().unwrap().run().unwrap();
//! assert_eq!(trace.rows.len(), 101);
//!
//! // Bad input is an error that names the problem (and exits with 2 in `dh`).
//! let e = dh_cli::scenario::load("paper-250kg", &["plant.mas=400"]).unwrap_err();
//! assert!(e.to_string().contains("did you mean `plant.mass`"));
//! assert_eq!(dh_cli::error::exit_code(&e), dh_cli::error::EXIT_BAD_INPUT);
//! ```

use std::path::Path;

use dh_core::{Scenario, Simulation};
use serde::de::DeserializeOwned;
use toml::Value;

use crate::error::{bad, dh_error};
use crate::keys::{
    apply_sets, clean_message, complete_key, deserialize_tracked, find_key, out_of_range,
    Assignment, FieldError,
};

/// A scenario file shipped inside the binary.
#[derive(Debug, Clone, Copy)]
pub struct Builtin {
    /// The name it is called by (`dh simulate NAME`).
    pub name: &'static str,
    /// The TOML text.
    pub text: &'static str,
}

/// The [`Builtin`] `NAME`, from `dh-cli/scenarios/NAME.toml`.
macro_rules! shipped {
    ($name:literal) => {
        Builtin {
            name: $name,
            text: include_str!(concat!("../scenarios/", $name, ".toml")),
        }
    };
}

/// The built-in scenarios, from `dh-cli/scenarios/`.
pub const BUILTINS: &[Builtin] = &[
    shipped!("paper-250kg"),
    shipped!("paper-500kg"),
    shipped!("paper-force-700mpa"),
    shipped!("paper-force-1200mpa"),
    shipped!("binary-4x4-ncand"),
    shipped!("binary-4x4-exhaustive"),
];

/// The built-in scenario called `name`.
pub fn builtin(name: &str) -> Option<&'static Builtin> {
    BUILTINS.iter().find(|b| b.name == name)
}

/// The `description` line of a built-in scenario.
pub fn builtin_description(b: &Builtin) -> String {
    toml::from_str::<toml::Table>(b.text)
        .ok()
        .and_then(|t| {
            t.get("description")
                .and_then(|d| d.as_str().map(str::to_owned))
        })
        .unwrap_or_default()
}

/// The syntax of a scenario document.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Format {
    /// TOML (built-ins, `.toml` and any other extension).
    Toml,
    /// JSON (`.json`).
    Json,
}

/// A scenario document before it is parsed.
#[derive(Debug, Clone)]
pub struct Source {
    /// How messages name it: the built-in name or the path.
    pub label: String,
    /// The name used when the document has none: the built-in name or the file stem.
    pub default_name: String,
    /// The text.
    pub text: String,
    /// Its syntax.
    pub format: Format,
    /// Whether it is a built-in.
    pub builtin: bool,
}

fn builtin_names() -> String {
    BUILTINS
        .iter()
        .map(|b| b.name)
        .collect::<Vec<_>>()
        .join(", ")
}

impl Source {
    /// A built-in name, else a path to a `.toml` or `.json` file.
    pub fn load(arg: &str) -> anyhow::Result<Self> {
        if let Some(b) = builtin(arg) {
            return Ok(Self {
                label: b.name.to_owned(),
                default_name: b.name.to_owned(),
                text: b.text.to_owned(),
                format: Format::Toml,
                builtin: true,
            });
        }
        let path = Path::new(arg);
        let looks_like_path = arg.contains(std::path::MAIN_SEPARATOR)
            || arg.contains('/')
            || path.extension().is_some();
        if !path.exists() {
            return Err(bad(if looks_like_path {
                format!("scenario file `{arg}` does not exist")
            } else {
                let hint = crate::keys::closest(arg, BUILTINS.iter().map(|b| b.name))
                    .map(|c| format!("did you mean `{c}`? "))
                    .unwrap_or_default();
                format!(
                    "no scenario `{arg}`: it is neither a built-in nor a file; {hint}built-ins: \
                     {} (`dh scenario list`)",
                    builtin_names()
                )
            }));
        }
        let text = crate::output::read_input(path, &format!("scenario file `{arg}`"))?;
        let format = match path.extension().and_then(|e| e.to_str()) {
            Some(e) if e.eq_ignore_ascii_case("json") => Format::Json,
            _ => Format::Toml,
        };
        Ok(Self {
            label: arg.to_owned(),
            default_name: path
                .file_stem()
                .and_then(|s| s.to_str())
                .unwrap_or("scenario")
                .to_owned(),
            text,
            format,
            builtin: false,
        })
    }

    /// Parses the document into a scenario (plug-ins by their `type` tags), with the file,
    /// line and dotted key of any error.
    pub fn parse(&self) -> anyhow::Result<Scenario> {
        match self.format {
            Format::Toml => from_toml(&self.label, &self.text).map_err(bad),
            Format::Json => from_json(&self.label, &self.text).map_err(bad),
        }
    }
}

/// Parses TOML `text` as a `T`; an error reads `LABEL:LINE:COL: message (at `key`)`.
pub fn from_toml<T: DeserializeOwned>(label: &str, text: &str) -> Result<T, String> {
    // Syntax first, so that a syntax error is reported as one.
    let doc: Value = toml::from_str(text)
        .map_err(|e| toml_error(label, text, &e, &syntax_key(text, &e).unwrap_or_default()))?;
    deserialize_tracked(toml::Deserializer::new(text)).map_err(|e: FieldError<_>| {
        toml_error(label, text, &e.error, &complete_key::<T>(&doc, e.key))
    })
}

/// Parses JSON `text` as a `T`; an error reads `LABEL:LINE:COL: message (at `key`)`.
pub fn from_json<T: DeserializeOwned>(label: &str, text: &str) -> Result<T, String> {
    let mut de = serde_json::Deserializer::from_str(text);
    let located = |e: &serde_json::Error, key: &str| {
        let at = if key.is_empty() {
            String::new()
        } else {
            format!(" (at `{key}`)")
        };
        let main = json_message(e);
        let hint = crate::keys::plugin_hint(&main, key);
        format!("{label}:{}:{}: {main}{at}{hint}", e.line(), e.column())
    };
    let value = deserialize_tracked(&mut de).map_err(|e: FieldError<_>| {
        // Completing the key needs the document as a TOML value (which has no null).
        let key = match crate::keys::parse_json(text) {
            Ok(doc) => complete_key::<T>(&doc, e.key),
            Err(_) => e.key,
        };
        located(&e.error, &key)
    })?;
    de.end().map_err(|e| located(&e, ""))?;
    Ok(value)
}

fn json_message(e: &serde_json::Error) -> String {
    let s = e.to_string();
    let s = match s.rfind(" at line ") {
        Some(i) => s[..i].to_owned(),
        None => s,
    };
    clean_message(&s)
}

/// Line and column (1-based) of byte `offset` in `text`.
pub fn line_col(text: &str, offset: usize) -> (usize, usize) {
    let before = &text[..offset.min(text.len())];
    let line = before.matches('\n').count() + 1;
    let col = before
        .rfind('\n')
        .map_or(before.len(), |i| before.len() - i - 1)
        + 1;
    (line, col)
}

/// The byte range of the word (a number or a bare word: letters, digits, `_`, `+`, `-`,
/// `.`) at which a TOML error of `text` points; toml's span of a bad value is its first
/// character.
fn word_at(text: &str, e: &toml::de::Error) -> Option<std::ops::Range<usize>> {
    let start = e.span()?.start;
    let rest = text.get(start..)?;
    let len = rest
        .find(|c: char| !(c.is_ascii_alphanumeric() || "_+-.".contains(c)))
        .unwrap_or(rest.len());
    (len > 0).then_some(start..start + len)
}

/// The dotted key of the value a TOML syntax error of `text` points at (`mass = 1e400` in
/// `[plant]`: `plant.mass`): with that value ([`word_at`]) written as a string of its own,
/// the text parses, and the key is where the string is. `None` if the error is not at a
/// value.
fn syntax_key(text: &str, e: &toml::de::Error) -> Option<String> {
    const MARK: &str = "\0dh: the value at fault";
    let word = word_at(text, e)?;
    // MARK as a TOML string.
    let patched = format!(
        "{}\"\\u0000{}\"{}",
        &text[..word.start],
        &MARK[1..],
        &text[word.end..]
    );
    let doc: Value = toml::from_str(&patched).ok()?;
    find_key(&doc, &|v| v.as_str() == Some(MARK)).filter(|k| !k.is_empty())
}

/// A TOML error as `FILE:LINE:COL: message (at `key`)`; `key` is the dotted key of the
/// field at fault (empty: none). A number out of range ([`out_of_range`]) says so.
pub fn toml_error(label: &str, text: &str, e: &toml::de::Error, key: &str) -> String {
    let main = word_at(text, e)
        .and_then(|w| out_of_range(&text[w]))
        .unwrap_or_else(|| clean_message(e.message()));
    let mut location = String::new();
    if let Some(span) = e.span() {
        let (start, end) = (span.start.min(text.len()), span.end.min(text.len()));
        let mut offset = start;
        // An error inside a table can span the whole table (its own lines, from its
        // header): point at the line that writes the key, in it or in a sub-table after it.
        if text[start..end].starts_with('[') {
            if let Some(i) = key_offset(&text[start..], key) {
                offset = start + i;
            }
        }
        let (line, col) = line_col(text, offset);
        location = format!(":{line}:{col}");
    }
    let at = if key.is_empty() {
        String::new()
    } else {
        format!(" (at `{key}`)")
    };
    let hint = crate::keys::plugin_hint(&main, key);
    format!("{label}{location}: {main}{at}{hint}")
}

/// Byte offset in `tables` (TOML text from a table header on, with the tables after it)
/// of the line that writes the dotted `key`: in the deepest of these tables that holds
/// the key, the line that assigns the key's next segment (a value or an inline table), else
/// that table's header. Array indices of `key` are ignored (the first such table is taken).
fn key_offset(tables: &str, key: &str) -> Option<usize> {
    let plain: String = key
        .split('[')
        .enumerate()
        .map(|(i, part)| {
            if i == 0 {
                part
            } else {
                part.split_once(']').map_or("", |(_, rest)| rest)
            }
        })
        .collect();
    let mut headers: Vec<(usize, &str)> = Vec::new();
    let mut offset = 0;
    for line in tables.split_inclusive('\n') {
        let t = line.trim();
        if t.starts_with('[') {
            let name = t.trim_start_matches('[').split(']').next().unwrap_or("");
            headers.push((offset, name.trim()));
        }
        offset += line.len();
    }
    let (i, &(start, name)) = headers
        .iter()
        .enumerate()
        .filter(|(_, (_, n))| {
            plain == *n
                || plain
                    .strip_prefix(n)
                    .is_some_and(|rest| rest.starts_with('.'))
        })
        .max_by_key(|(_, (_, n))| n.len())?;
    let end = headers.get(i + 1).map_or(tables.len(), |h| h.0);
    let next = plain[name.len()..]
        .trim_start_matches('.')
        .split('.')
        .next()
        .unwrap_or("");
    if next.is_empty() {
        return Some(start);
    }
    Some(key_line(&tables[start..end], next).map_or(start, |i| start + i))
}

/// Byte offset of the line of `table_text` that assigns `key` (`key = ...`).
fn key_line(table_text: &str, key: &str) -> Option<usize> {
    let mut offset = 0;
    for line in table_text.split_inclusive('\n') {
        let t = line.trim_start();
        if let Some(rest) = t.strip_prefix(key) {
            if rest.trim_start().starts_with('=') {
                return Some(offset + line.len() - t.len());
            }
        }
        offset += line.len();
    }
    None
}

/// A scenario with its overrides applied and validated.
#[derive(Debug, Clone)]
pub struct Resolved {
    /// The scenario's name (its `name`, else the built-in name or file stem).
    pub name: String,
    /// The scenario.
    pub scenario: Scenario,
    /// The whole document, every default included, with the overrides applied.
    pub document: Value,
    /// The overrides applied.
    pub sets: Vec<Assignment>,
    /// The path of the scenario file as given, `None` for a built-in.
    pub file: Option<String>,
}

impl Resolved {
    /// Loads `arg` (a built-in name or a path), applies `sets` and validates.
    pub fn load(arg: &str, sets: &[Assignment]) -> anyhow::Result<Self> {
        Self::from_source(&Source::load(arg)?, sets)
    }

    /// Parses `src`, applies `sets` and validates by building the scenario once.
    pub fn from_source(src: &Source, sets: &[Assignment]) -> anyhow::Result<Self> {
        Ok(Self::from_source_built(src, sets)?.0)
    }

    /// [`load`](Self::load), also returning the simulation the validation built (not run),
    /// for a caller that runs it: the scenario is built once.
    pub fn load_built(arg: &str, sets: &[Assignment]) -> anyhow::Result<(Self, Simulation)> {
        Self::from_source_built(&Source::load(arg)?, sets)
    }

    /// [`from_source`](Self::from_source), also returning the simulation it built.
    pub fn from_source_built(
        src: &Source,
        sets: &[Assignment],
    ) -> anyhow::Result<(Self, Simulation)> {
        let r = Self::unchecked(src, sets)?;
        let sim = r.build()?;
        Ok((r, sim))
    }

    /// Parses `src` and applies `sets` without building it.
    pub fn unchecked(src: &Source, sets: &[Assignment]) -> anyhow::Result<Self> {
        let mut parsed = src.parse()?;
        let what = format!("scenario `{}`", src.label);
        fill_identifier_for(&mut parsed, sets).map_err(|e| dh_error(&what, e))?;
        let (mut scenario, mut document) = apply_sets(&parsed, &what, sets, &[])?;
        fill_fault_factors(&mut scenario, &mut document);
        if scenario.name.is_empty() {
            scenario.name = src.default_name.clone();
        }
        Ok(Self {
            name: scenario.name.clone(),
            scenario,
            document,
            sets: sets.to_vec(),
            file: (!src.builtin).then(|| src.label.clone()),
        })
    }

    /// How messages name the scenario: "scenario `NAME`", and for a file "scenario `NAME`
    /// in `PATH`" (several files may share a name).
    pub fn what(&self) -> String {
        match &self.file {
            Some(path) => format!("scenario `{}` in `{path}`", self.name),
            None => format!("scenario `{}`", self.name),
        }
    }

    /// Validates and prepares every plug-in.
    pub fn build(&self) -> anyhow::Result<Simulation> {
        self.scenario.build().map_err(|e| dh_error(&self.what(), e))
    }

    /// The document as TOML text. Its tables keep the order of the fields as the scenario
    /// serialises them (toml's `preserve_order`): struct declaration order, a plug-in's
    /// `type` first. A document with a whole number beyond TOML's integers (an opening code
    /// of 2^63 or more, which only JSON can write) is an error naming its key: see
    /// [`format`](Self::format) and [`to_text`](Self::to_text).
    pub fn to_toml(&self) -> anyhow::Result<String> {
        if let Some((key, n)) = crate::keys::first_wide(&self.document) {
            anyhow::bail!(
                "{}: cannot be written as TOML: `{key}` is {n}, beyond TOML's integers (at most \
                 2^63 - 1 = 9223372036854775807); it is written as JSON",
                self.what()
            );
        }
        crate::keys::to_toml_pretty(&self.document)
    }

    /// The document as pretty JSON text, the tables in the order of
    /// [`to_toml`](Self::to_toml), ending with a newline. It loads again as a `.json`
    /// scenario.
    pub fn to_json(&self) -> anyhow::Result<String> {
        let mut text = serde_json::to_string_pretty(&crate::keys::Json(&self.document))?;
        text.push('\n');
        Ok(text)
    }

    /// The syntax the document is written in: TOML, unless it holds a whole number beyond
    /// TOML's integers (2^63 and above: an opening code of a 64-valve DFCU with valve 63
    /// open, in a JSON scenario), then JSON.
    pub fn format(&self) -> Format {
        if crate::keys::has_wide(&self.document) {
            Format::Json
        } else {
            Format::Toml
        }
    }

    /// The document as text in its [`format`](Self::format): [`to_toml`](Self::to_toml)
    /// or [`to_json`](Self::to_json).
    pub fn to_text(&self) -> anyhow::Result<String> {
        match self.format() {
            Format::Toml => self.to_toml(),
            Format::Json => self.to_json(),
        }
    }

    /// A value of the document by dotted key (no wildcards), if present.
    pub fn get(&self, key: &str) -> Option<&Value> {
        crate::keys::value_at(&self.document, key)
    }

    /// A number of the document by dotted key.
    pub fn number(&self, key: &str) -> Option<f64> {
        match self.get(key)? {
            Value::Float(f) => Some(*f),
            Value::Integer(i) => Some(*i as f64),
            v => crate::keys::wide(v).map(|n| n as f64),
        }
    }
}

/// Fills in the default identifier (`flow_balance` with its defaults, what an absent
/// `fault_handling.identifier` means) when one of `sets` sets a key inside it
/// (`fault_handling.identifier.penalty=10`), so that a single key of it can be set as any
/// other default can. Nothing changes otherwise.
fn fill_identifier_for(scenario: &mut Scenario, sets: &[Assignment]) -> dh_core::Result<()> {
    let inside = sets
        .iter()
        .any(|a| a.key.starts_with("fault_handling.identifier."));
    if inside && scenario.fault_handling.identifier.is_none() {
        scenario.fault_handling.identifier = Some(
            scenario
                .fault_handling
                .identifier_config()
                .map_err(|e| e.within("fault_handling"))?,
        );
    }
    Ok(())
}

/// Fills in the defaulted factor of each `degraded` and `slow` fault (`flow_factor` 0.5,
/// `delay_factor` 3), in the scenario and its document, so that `dh scenario keys` and
/// `show --resolved` show every default. The factor is the one the fault had (its
/// `flow_factor()` / `delay_factor()`), so a run is the same.
fn fill_fault_factors(scenario: &mut Scenario, document: &mut Value) {
    let mut filled = false;
    for f in &mut scenario.faults {
        match f.kind {
            dh_core::FaultKind::Degraded if f.flow_factor.is_none() => {
                f.flow_factor = Some(f.flow_factor());
                filled = true;
            }
            dh_core::FaultKind::Slow if f.delay_factor.is_none() => {
                f.delay_factor = Some(f.delay_factor());
                filled = true;
            }
            _ => {}
        }
    }
    if !filled {
        return;
    }
    if let Some(Value::Array(entries)) = document.get_mut("faults") {
        for (entry, f) in entries.iter_mut().zip(&scenario.faults) {
            if let Ok(v) = Value::try_from(f) {
                *entry = v;
            }
        }
    }
}

/// Parses every `KEY=VALUE` of a command line.
pub fn parse_sets<S: AsRef<str>>(sets: &[S]) -> anyhow::Result<Vec<Assignment>> {
    sets.iter().map(|s| Assignment::parse(s.as_ref())).collect()
}

/// The override that appends the fault `text` (`PATH:VALVE:KIND[=FACTOR][@AT]`, the
/// `--fault` form) to the scenario's `faults`: key `faults[]`, shown as
/// `faults[]=pa:3:stuck_closed@1.0`.
pub fn fault_assignment(text: &str) -> anyhow::Result<Assignment> {
    let fault = dh_core::ValveFault::parse(text.trim()).map_err(|e| bad(format!("--fault {e}")))?;
    let value = Value::try_from(fault).map_err(|e| bad(format!("--fault `{text}`: {e}")))?;
    Ok(Assignment {
        key: "faults[]".to_owned(),
        raw: text.trim().to_owned(),
        value,
    })
}

impl crate::cli::ScenarioArgs {
    /// The `--set` overrides, then one override per `--fault` ([`fault_assignment`]).
    pub fn assignments(&self) -> anyhow::Result<Vec<Assignment>> {
        let mut sets = parse_sets(&self.set)?;
        for f in &self.fault {
            sets.push(fault_assignment(f)?);
        }
        Ok(sets)
    }
}

/// Loads a scenario as `dh` does: `name_or_path` is a built-in name ([`BUILTINS`]) or a path
/// to a `.toml` or `.json` file; `sets` are `--set` overrides (`KEY=VALUE`, applied in
/// order). The scenario is validated by building it once. An error is bad input (exit code
/// 2 in `dh`, see [`crate::error::exit_code`]) with a message that names the file, line and
/// key, or the override. Without overrides, name the item type: `load(path, &[] as &[&str])`
/// (`&[]` alone leaves `S` unknown).
pub fn load<S: AsRef<str>>(name_or_path: &str, sets: &[S]) -> anyhow::Result<Resolved> {
    Resolved::load(name_or_path, &parse_sets(sets)?)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_builtin_resolves_and_builds() {
        for b in BUILTINS {
            let r = Resolved::load(b.name, &[]).unwrap_or_else(|e| panic!("{}: {e:#}", b.name));
            assert_eq!(r.name, b.name, "the file's name field matches");
            assert!(!builtin_description(b).is_empty());
            // The document round-trips into the same scenario.
            let again: Scenario = r.document.clone().try_into().unwrap();
            assert_eq!(
                toml::to_string(&again).unwrap(),
                toml::to_string(&r.scenario).unwrap()
            );
        }
    }

    /// Every registered plug-in tag, in two documents (with the built-ins' tags): an empty
    /// typetag registry (a plug-in crate not linked) would fail here.
    fn every_tag() -> [String; 2] {
        // The paper's valve in both forms a valve takes: the coefficient and the nominal flow.
        let k = "flow_coefficient = 7.4e-9, exponent = 0.53, choke_ratio = 0.3, delay = 0.0025, \
                 ramp = 0.001";
        let nominal = |flow: f64| {
            format!(
                "nominal_flow_l_per_min = {flow}, nominal_pressure_drop_mpa = 3.5, \
                 exponent = 0.53, choke_ratio = 0.3, delay = 0.0025, ramp = 0.001"
            )
        };
        let n = nominal(1.3);
        let tags_a = format!(
            r#"
name = "tags-a"
[valve.pa]
type = "custom"
valves = [{{ {k} }}, {{ {}, size = 2.0 }}]
[valve.at]
type = "binary"
bits = 2
unit = {{ {n} }}
[valve.pb]
type = "equal_size"
count = 3
unit = {{ {n} }}
[valve.bt]
type = "custom"
openings = [0, 1]
valves = [{{ {k} }}]
[plant]
type = "cylinder"
mass = 250.0
friction = {{ type = "viscous", coefficient = 100.0 }}
load = {{ type = "spring", stiffness = 1e4, rest_position = 0.2 }}
[velocity_filter]
type = "backward_difference"
[controller]
type = "exhaustive_search"
estimator = {{ type = "euler" }}
[outer_loop]
type = "velocity_p"
gain = 19000.0
[trajectory]
type = "step"
initial = 0.0
final_value = 0.01
time = 0.01
length = 0.05
"#,
            nominal(2.6)
        );
        let valves: String = ["pa", "at", "pb", "bt"]
            .iter()
            .map(|p| format!("[valve.{p}]\ntype = \"equal_size\"\ncount = 4\nunit = {{ {k} }}\n"))
            .collect();
        let tags_b = format!(
            r#"
name = "tags-b"
{valves}[plant]
type = "cylinder"
friction = {{ type = "none" }}
[velocity_filter]
type = "least_squares"
[controller]
type = "n_cand_search"
estimator = {{ type = "rk4" }}
[trajectory]
type = "sine"
amplitude = 500.0
angular_frequency = 50.0
length = 0.05
"#
        );
        [tags_a, tags_b]
    }

    #[test]
    fn every_plugin_tag_deserialises_builds_and_runs() {
        for doc in every_tag() {
            let src = Source {
                label: "doc".into(),
                default_name: "doc".into(),
                text: doc,
                format: Format::Toml,
                builtin: false,
            };
            let r = Resolved::from_source(&src, &[]).unwrap_or_else(|e| panic!("{e:#}"));
            let trace = r.scenario.simulate().unwrap();
            assert!(trace.rows.len() > 10);
        }
        // The built-ins carry the remaining tags.
        let text: String = BUILTINS.iter().map(|b| b.text).collect();
        for tag in [
            "\"paper\"",
            "\"constant\"",
            "\"heun\"",
            "\"position_pid\"",
            "\"quintic_sequence\"",
            "\"binary\"",
            "\"exhaustive_search\"",
        ] {
            assert!(text.contains(tag), "{tag}");
        }
    }

    #[test]
    fn resolved_toml_keeps_the_declaration_order() {
        let sets = parse_sets(&["run.duration=2".to_owned()]).unwrap();
        let text = Resolved::load("paper-250kg", &sets)
            .unwrap()
            .to_toml()
            .unwrap();
        // Top-level fields, then the tables in declaration order; `type` first in each
        // plug-in table; an added optional field in its place, with its field's type.
        assert!(
            text.starts_with("name = \"paper-250kg\"\ndescription = "),
            "{text}"
        );
        let order = [
            "[cylinder]",
            "[valve.pa]",
            "[plant]",
            "[controller]",
            "[outer_loop]",
        ];
        let at: Vec<usize> = order.iter().map(|t| text.find(t).unwrap()).collect();
        assert!(at.windows(2).all(|w| w[0] < w[1]), "{text}");
        assert!(
            text.contains("[plant]\ntype = \"cylinder\"\nmass = 250.0\n"),
            "{text}"
        );
        assert!(
            text.contains("[run]\nduration = 2.0\nsample_time = "),
            "{text}"
        );
    }

    /// typetag buffers a plug-in table whose `type` is not its first key and reads the
    /// buffer past serde_path_to_error's tracking; the error still names the full key and
    /// its line.
    #[test]
    fn errors_name_the_key_when_type_is_not_first() {
        let base = builtin("paper-force-700mpa").unwrap().text;
        let head = "[controller]\ntype = \"n_cand_search\"\nn_cand = 6\n";
        assert!(base.contains(head));
        for (table, key, line) in [
            (
                "[controller]\nn_cand = -1\ntype = \"n_cand_search\"\n",
                "controller.n_cand",
                "n_cand = -1",
            ),
            (
                "[controller]\nn_cand = 6\nn_cnd = 6\ntype = \"n_cand_search\"\n",
                "controller.n_cnd",
                "n_cnd = 6",
            ),
            (
                "[controller]\nn_cand = 6\nestimator = { type = \"heunx\" }\ntype = \"n_cand_search\"\n",
                "controller.estimator.type",
                "estimator = { type = \"heunx\" }",
            ),
        ] {
            let text = base.replace(head, table).replace("estimator = { type = \"heun\" }\n", "");
            let src = Source {
                label: "x.toml".into(),
                default_name: "x".into(),
                text: text.clone(),
                format: Format::Toml,
                builtin: false,
            };
            let e = src.parse().unwrap_err().to_string();
            // A plug-in type the binary does not know ends with the hint after the key.
            let e = e.split("; a plug-in of your own crate").next().unwrap();
            assert!(e.ends_with(&format!("(at `{key}`)")), "{e}");
            let n = text.lines().position(|l| l == line).unwrap() + 1;
            assert!(e.starts_with(&format!("x.toml:{n}:1: ")), "{e}");
        }
        // JSON: serde_json writes the keys sorted, so `type` comes last in every table.
        let r = Resolved::load("paper-force-700mpa", &[]).unwrap();
        let mut doc = serde_json::to_value(&r.document).unwrap();
        doc["controller"]["n_cand"] = (-1).into();
        let src = Source {
            label: "x.json".into(),
            default_name: "x".into(),
            text: serde_json::to_string_pretty(&doc).unwrap(),
            format: Format::Json,
            builtin: false,
        };
        let e = src.parse().unwrap_err().to_string();
        assert!(e.ends_with("(at `controller.n_cand`)"), "{e}");
    }

    #[test]
    fn line_and_column() {
        assert_eq!(line_col("ab\ncd", 0), (1, 1));
        assert_eq!(line_col("ab\ncd", 4), (2, 2));
    }

    #[test]
    fn toml_errors_name_the_line_and_key() {
        let text = builtin("paper-250kg")
            .unwrap()
            .text
            .replace("mass = 250.0", "mass = \"heavy\"");
        let src = Source {
            label: "x.toml".into(),
            default_name: "x".into(),
            text,
            format: Format::Toml,
            builtin: false,
        };
        let e = src.parse().unwrap_err().to_string();
        assert!(e.starts_with("x.toml:"), "{e}");
        assert!(e.contains("plant.mass") && e.contains("heavy"), "{e}");
    }
}
