//! `dh faults`: the fault-tolerance map. Every single-valve fault of a scenario's valve (each
//! path x each valve x each kind asked for), under each handling mode, against the healthy
//! run of the same mode; `faults.json` and one heat map per kind and mode.

use std::time::Instant;

use rayon::prelude::*;
use serde::Serialize;

use dh_core::error::Number;
use dh_core::{
    build_tables, ConsistentSet, FaultKind, FaultMode, IdentifiedFault, Metrics, Path, Scenario,
    ValveFault,
};

use crate::cli::FaultsArgs;
use crate::error::{bad, catch_panic, dh_error, panic_note, RunPanics};
use crate::output::Outputs;
use crate::scenario::Resolved;
use crate::ui::{eprint_line, sig, table, Ui};

/// One run of the map: a fault (none for a healthy run) under a handling mode.
#[derive(Debug, Clone, Serialize)]
pub struct FaultRunRow {
    /// The faulty valve's path (`null` for a healthy run).
    pub path: Option<String>,
    /// The faulty valve (`null` for a healthy run).
    pub valve: Option<usize>,
    /// The fault's kind (`null` for a healthy run).
    pub kind: Option<FaultKind>,
    /// A `degraded` fault's flow factor (`--kind degraded=F`, else the default 0.5); absent
    /// for the other kinds.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub flow_factor: Option<f64>,
    /// A `slow` fault's delay factor (`--kind slow=F`, else the default 3); absent for the
    /// other kinds.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub delay_factor: Option<f64>,
    /// The handling mode.
    pub handling: FaultMode,
    /// The metrics, `null` if the run failed.
    pub metrics: Option<Metrics>,
    /// The max tracking error over the healthy run's of the same mode (the max force error
    /// for a force-control scenario); `null` if either run failed.
    pub relative_max_error: Option<f64>,
    /// When the fault first changed the flow (s); `null` if it never did (or healthy).
    pub fault_effective_at_s: Option<f64>,
    /// Under `identify`: every valve the identifier reported (for a healthy run, every one
    /// is a false alarm).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub identified: Option<Vec<Identified>>,
    /// Under `identify`: from `fault_effective_at_s` to the identification of this valve
    /// with this kind (s); `null` if either never happened.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub identification_delay_s: Option<Option<f64>>,
    /// Why the run failed, `null` if it did not.
    pub error: Option<String>,
}

/// A valve the identifier reported, in `faults.json`.
#[derive(Debug, Clone, Serialize)]
pub struct Identified {
    /// Its path.
    pub path: String,
    /// Its index.
    pub valve: usize,
    /// What the identifier found.
    pub kind: FaultKind,
    /// When (s).
    pub time_s: f64,
    /// Empty if the data single this valve out; otherwise (an unresolved detection,
    /// without the circulating assignment) every valve consistent with the data, this one
    /// first.
    pub consistent_with: ConsistentSet,
}

impl From<&IdentifiedFault> for Identified {
    fn from(f: &IdentifiedFault) -> Self {
        Self {
            path: f.path.name().to_owned(),
            valve: f.valve,
            kind: f.kind,
            time_s: f.time_s,
            consistent_with: f.consistent_with,
        }
    }
}

/// The content of `faults.json`.
#[derive(Debug, Clone, Serialize)]
pub struct FaultsFile<'a> {
    /// The scenario.
    pub scenario: &'a str,
    /// The onset of every fault (s).
    pub at_s: f64,
    /// The kinds mapped, as `--kind` gave them (`degraded=0.3` with its factor).
    pub kinds: Vec<String>,
    /// The handling modes mapped.
    pub handling: &'a [FaultMode],
    /// The number of valves of each path.
    pub valves: PerPathCount,
    /// The overrides applied to every run.
    pub overrides: Vec<String>,
    /// Worker threads.
    pub jobs: usize,
    /// Wall-clock time of the whole map (s).
    pub wall_s: f64,
    /// The healthy runs, one per mode, then every fault run (path, valve, kind, mode).
    pub runs: &'a [FaultRunRow],
}

/// Valves per path.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct PerPathCount {
    /// PA.
    pub pa: usize,
    /// AT.
    pub at: usize,
    /// PB.
    pub pb: usize,
    /// BT.
    pub bt: usize,
}

impl PerPathCount {
    fn get(&self, p: Path) -> usize {
        match p {
            Path::PA => self.pa,
            Path::AT => self.at,
            Path::PB => self.pb,
            Path::BT => self.bt,
        }
    }
}

/// A map made ready to run: the scenario resolved and every run's scenario built in
/// memory (validated once, on the healthy run of each mode).
#[derive(Debug, Clone)]
pub struct FaultsPlan {
    /// The scenario with the overrides.
    pub base: Resolved,
    /// The onset of every fault (s).
    pub at: f64,
    /// The kinds, each with the factor `--kind` gave it.
    pub kinds: Vec<MappedKind>,
    /// The modes.
    pub handling: Vec<FaultMode>,
    /// Valves per path.
    pub valves: PerPathCount,
}

/// A kind of fault the map runs on every valve, with the factor `--kind` gave it
/// (`degraded=0.3`: the flow factor; `slow=5`: the delay factor), if any. Two are equal when
/// they make the same fault (`degraded` and `degraded=0.5`).
#[derive(Debug, Clone, Copy)]
pub struct MappedKind {
    /// The kind.
    pub kind: FaultKind,
    /// The kind's factor, `None` for its default (and for the kinds without one).
    pub factor: Option<f64>,
}

impl MappedKind {
    /// Parses `KIND[=FACTOR]`, as a `--fault`'s kind.
    fn parse(text: &str) -> Result<Self, String> {
        let (kind, factor) = ValveFault::parse_kind(text).map_err(|e| {
            // Which of the list, where the kind's name alone does not say it.
            if text.contains('=') {
                format!("`{text}`: {e}")
            } else {
                e
            }
        })?;
        Ok(Self { kind, factor })
    }

    /// As given: `degraded`, `degraded=0.3`; a factor in its shortest text with an
    /// exponent where that is much shorter (`slow=1e308`, not 309 digits: [`Number`]).
    pub fn label(&self) -> String {
        match self.factor {
            Some(f) => format!("{}={}", self.kind.name(), Number(f)),
            None => self.kind.name().to_owned(),
        }
    }

    /// Its part of a file name: `degraded`, `degraded-0.3`, `slow-1e308`; under 40
    /// bytes (the longest kind name with a factor, `degraded`, and the longest [`Number`],
    /// 24 characters), so a heat map's name always fits a file system's 255.
    pub fn file_part(&self) -> String {
        self.label().replace('=', "-")
    }

    /// The fault of this kind on `valve` of `path` from `at` (s).
    pub fn fault(&self, path: Path, valve: usize, at: f64) -> ValveFault {
        ValveFault::new(path, valve, self.kind, at).with_factor(self.factor)
    }

    /// The factor the faults of this kind have: the one given or the kind's default
    /// (`None` for the kinds without one).
    pub fn effective_factor(&self) -> Option<f64> {
        let f = self.fault(Path::PA, 0, 0.0);
        match self.kind {
            FaultKind::Degraded => Some(f.flow_factor()),
            FaultKind::Slow => Some(f.delay_factor()),
            FaultKind::StuckClosed | FaultKind::StuckOpen => None,
        }
    }

    /// Whether `row` is a run of this kind.
    fn is_of(&self, row: &FaultRunRow) -> bool {
        row.kind == Some(self.kind)
            && row.flow_factor.or(row.delay_factor) == self.effective_factor()
    }
}

impl PartialEq for MappedKind {
    fn eq(&self, other: &Self) -> bool {
        self.kind == other.kind && self.effective_factor() == other.effective_factor()
    }
}

/// Parses a comma-separated list with `parse`, naming `flag` and the choices on error.
fn parse_list<T: PartialEq>(
    flag: &str,
    text: &str,
    parse: impl Fn(&str) -> Result<T, String>,
    choices: &str,
) -> anyhow::Result<Vec<T>> {
    let mut out = Vec::new();
    // An empty text is no items (refused below); an empty item among others is refused.
    let parts: Vec<&str> = match text.trim() {
        "" => Vec::new(),
        t => t.split(',').map(str::trim).collect(),
    };
    for part in parts {
        if part.is_empty() {
            return Err(bad(format!(
                "{flag} {text}: an empty item (two commas, or a comma at an end)"
            )));
        }
        let v = parse(part).map_err(|e| bad(format!("{flag}: {e}")))?;
        if !out.contains(&v) {
            out.push(v);
        }
    }
    if out.is_empty() {
        return Err(bad(format!("{flag}: give at least one of {choices}")));
    }
    Ok(out)
}

impl FaultsPlan {
    /// The map of `base` for the `kinds` and `handling` modes (comma-separated lists) with
    /// onset `at` (s): every mode's healthy run is built once here, so bad input fails
    /// before anything runs.
    pub fn new(base: Resolved, kinds: &str, handling: &str, at: f64) -> anyhow::Result<Self> {
        let kinds = parse_list(
            "--kind",
            kinds,
            MappedKind::parse,
            "stuck_closed, stuck_open, degraded[=FLOW_FACTOR], slow[=DELAY_FACTOR]",
        )?;
        let modes = "none, known, identify";
        let handling = parse_list(
            "--handling",
            handling,
            |m| {
                FaultMode::from_name(m)
                    .ok_or_else(|| format!("unknown value `{m}`, expected one of {modes}"))
            },
            modes,
        )?;
        if !(at.is_finite() && at >= 0.0) {
            return Err(bad(format!(
                "--at {at}: the onset must be finite and >= 0 s"
            )));
        }
        if !base.scenario.faults.is_empty() {
            return Err(bad(format!(
                "{} already has faults; the map adds one fault per run to a healthy \
                 scenario",
                base.what()
            )));
        }
        let tables = build_tables(&base.scenario.valve)
            .map_err(|e| dh_error(&base.what(), e.within("valve")))?;
        let valves = PerPathCount {
            pa: tables.pa.elements.len(),
            at: tables.at.elements.len(),
            pb: tables.pb.elements.len(),
            bt: tables.bt.elements.len(),
        };
        for k in &kinds {
            // The factors' ranges, before anything runs (a valve every DFCU has).
            k.fault(Path::PA, 0, 0.0)
                .validate(&tables)
                .map_err(|e| bad(format!("--kind {}: {e}", k.label())))?;
        }
        let plan = Self {
            base,
            at,
            kinds,
            handling,
            valves,
        };
        for &mode in &plan.handling {
            // At the start, so that the build checks the rest and `--at` is named below.
            let probe = plan.scenario(mode, Some(plan.kinds[0].fault(Path::PA, 0, 0.0)));
            let sim = probe.build().map_err(|e| {
                let what = plan.base.what();
                if e.field() == Some("fault_handling.mode") {
                    // The mode is this command's `--handling`, not the scenario's key.
                    bad(format!(
                        "--handling {}: {what}: {e}; leave `{}` out of --handling (e.g. \
                         --handling none)",
                        mode.name(),
                        mode.name()
                    ))
                } else {
                    dh_error(&what, e)
                }
            })?;
            if at >= sim.duration() {
                return Err(bad(format!(
                    "--at {}: the onset is not before the end of the run ({} s), so no \
                     fault would happen",
                    Number(at),
                    sim.duration()
                )));
            }
        }
        Ok(plan)
    }

    /// The scenario of one run.
    fn scenario(&self, mode: FaultMode, fault: Option<ValveFault>) -> Scenario {
        let mut s = self.base.scenario.clone();
        s.fault_handling.mode = mode;
        s.faults.extend(fault);
        s
    }

    /// Every run, in order: the healthy run of each mode, then for each kind, mode, path
    /// and valve the fault.
    fn runs(&self) -> Vec<(FaultMode, Option<ValveFault>)> {
        let mut runs: Vec<(FaultMode, Option<ValveFault>)> =
            self.handling.iter().map(|&m| (m, None)).collect();
        for kind in &self.kinds {
            for &mode in &self.handling {
                for p in Path::ALL {
                    for v in 0..self.valves.get(p) {
                        runs.push((mode, Some(kind.fault(p, v, self.at))));
                    }
                }
            }
        }
        runs
    }
}

/// A finished map.
#[derive(Debug, Clone)]
pub struct FaultMap {
    /// The plan it ran.
    pub plan: FaultsPlan,
    /// The runs: the healthy ones first, then the faults.
    pub runs: Vec<FaultRunRow>,
    /// Worker threads.
    pub jobs: usize,
    /// Wall-clock time (s).
    pub wall_s: f64,
    /// How many runs panicked (each one's error says so); only the first printed its panic
    /// ([`RunPanics`]).
    pub panicked: usize,
}

/// The error measure of a run: max position error with a motion reference, else the max
/// force error.
fn error_of(m: &Metrics) -> f64 {
    m.max_position_error_m.unwrap_or(m.max_force_error_n)
}

/// Runs every run of `plan` on the worker pool of `ui`, with a progress bar.
pub fn fault_map(plan: FaultsPlan, ui: &Ui) -> anyhow::Result<FaultMap> {
    let runs = plan.runs();
    let pool = ui.pool()?;
    let bar = ui.bar(runs.len() as u64, "runs");
    let panics = RunPanics::new();
    let t0 = Instant::now();
    let mut rows: Vec<FaultRunRow> = pool.install(|| {
        runs.par_iter()
            .map(|&(mode, fault)| {
                let row = run_one(&plan, mode, fault, &panics);
                bar.inc(1);
                row
            })
            .collect()
    });
    bar.finish_and_clear();
    let healthy: Vec<(FaultMode, Option<f64>)> = rows
        .iter()
        .filter(|r| r.kind.is_none())
        .map(|r| (r.handling, r.metrics.as_ref().map(error_of)))
        .collect();
    for r in &mut rows {
        let base = healthy
            .iter()
            .find(|(m, _)| *m == r.handling)
            .and_then(|(_, e)| *e);
        r.relative_max_error = match (&r.metrics, base) {
            (Some(m), Some(b)) if b > 0.0 => Some(error_of(m) / b),
            _ => None,
        };
    }
    Ok(FaultMap {
        plan,
        runs: rows,
        jobs: ui.jobs,
        wall_s: t0.elapsed().as_secs_f64(),
        panicked: panics.count(),
    })
}

fn run_one(
    plan: &FaultsPlan,
    mode: FaultMode,
    fault: Option<ValveFault>,
    panics: &RunPanics,
) -> FaultRunRow {
    let mut row = FaultRunRow {
        path: fault.map(|f| f.path.name().to_owned()),
        valve: fault.map(|f| f.valve),
        kind: fault.map(|f| f.kind),
        flow_factor: fault
            .filter(|f| f.kind == FaultKind::Degraded)
            .map(|f| f.flow_factor()),
        delay_factor: fault
            .filter(|f| f.kind == FaultKind::Slow)
            .map(|f| f.delay_factor()),
        handling: mode,
        metrics: None,
        relative_max_error: None,
        fault_effective_at_s: None,
        identified: None,
        identification_delay_s: None,
        error: None,
    };
    let scenario = plan.scenario(mode, fault);
    let result = catch_panic(panics, || {
        let mut sim = scenario.build()?;
        sim.run()?;
        Ok((sim.metrics(), sim.fault_report()))
    });
    match result {
        Ok((metrics, report)) => {
            row.metrics = Some(metrics);
            let outcome = report.faults.first();
            row.fault_effective_at_s = outcome.and_then(|o| o.fault_effective_at_s);
            if mode == FaultMode::Identify {
                row.identified = Some(report.identified.iter().map(Identified::from).collect());
                row.identification_delay_s = Some(outcome.and_then(|o| o.identification_delay_s));
            }
        }
        Err(e) => row.error = Some(e.to_string()),
    }
    row
}

impl FaultMap {
    /// `faults.json` and `heatmap-KIND-MODE.svg` for every kind and mode.
    pub fn outputs(&self) -> anyhow::Result<Outputs> {
        let mut o = Outputs::new();
        let p = &self.plan;
        o.add_json(
            "faults.json",
            &FaultsFile {
                scenario: &p.base.name,
                at_s: p.at,
                kinds: p.kinds.iter().map(MappedKind::label).collect(),
                handling: &p.handling,
                valves: p.valves,
                overrides: p.base.sets.iter().map(|s| s.display()).collect(),
                jobs: self.jobs,
                wall_s: self.wall_s,
                runs: &self.runs,
            },
        )?;
        for kind in &p.kinds {
            for &mode in &p.handling {
                o.add(
                    format!("heatmap-{}-{}.svg", kind.file_part(), mode.name()),
                    self.heat_map(kind, mode),
                );
            }
        }
        Ok(o)
    }

    /// The relative errors of `kind` under `mode`, as `[path][valve]`.
    fn grid(&self, kind: &MappedKind, mode: FaultMode) -> Vec<Vec<Option<f64>>> {
        Path::ALL
            .iter()
            .map(|&path| {
                (0..self.plan.valves.get(path))
                    .map(|v| {
                        self.runs
                            .iter()
                            .find(|r| {
                                kind.is_of(r)
                                    && r.handling == mode
                                    && r.valve == Some(v)
                                    && r.path.as_deref() == Some(path.name())
                            })
                            .and_then(|r| r.relative_max_error)
                    })
                    .collect()
            })
            .collect()
    }

    /// The heat map of `kind` under `mode`: paths down, valves across, each cell coloured
    /// by the max error relative to the healthy run (white at 1, red above, blue below)
    /// and labelled with it.
    fn heat_map(&self, kind: &MappedKind, mode: FaultMode) -> String {
        let grid = self.grid(kind, mode);
        let motion = self
            .runs
            .iter()
            .find_map(|r| r.metrics.as_ref())
            .is_some_and(|m| m.max_position_error_m.is_some());
        let what = if motion {
            "max tracking error"
        } else {
            "max force error"
        };
        let title = format!(
            "{}: valve {} at {} s, handling {}: {what} / healthy run",
            self.plan.base.name,
            kind.label(),
            sig(self.plan.at, 3),
            mode.name()
        );
        heat_map_svg(&title, &grid)
    }

    /// The human summary: per kind and mode, the worst and median relative error and,
    /// under identify, how many faults were found right.
    pub fn table(&self) -> String {
        let mut rows = Vec::new();
        for r in self.runs.iter().filter(|r| r.kind.is_none()) {
            let e = r.metrics.as_ref().map_or("failed".to_owned(), |m| {
                if let Some(x) = m.max_position_error_m {
                    format!("max error {} mm", sig(x * 1e3, 4))
                } else {
                    format!("max force error {} N", sig(m.max_force_error_n, 4))
                }
            });
            let mut text = e;
            if let Some(ids) = &r.identified {
                text.push_str(&format!(", {} valves flagged", ids.len()));
            }
            rows.push((format!("healthy, {}", r.handling.name()), text));
        }
        for kind in &self.plan.kinds {
            for &mode in &self.plan.handling {
                let sel: Vec<&FaultRunRow> = self
                    .runs
                    .iter()
                    .filter(|r| kind.is_of(r) && r.handling == mode)
                    .collect();
                let mut rel: Vec<f64> = sel.iter().filter_map(|r| r.relative_max_error).collect();
                rel.sort_by(f64::total_cmp);
                let failed = sel.iter().filter(|r| r.error.is_some()).count();
                let mut text = match (rel.first(), rel.last()) {
                    (Some(lo), Some(hi)) => format!(
                        "error x healthy: {} ... {} (median {})",
                        sig(*lo, 3),
                        sig(*hi, 3),
                        // Of an even count, the mean of the middle two (it was the upper).
                        sig(crate::stats::quantile(&rel, 0.5).unwrap_or(*lo), 3)
                    ),
                    _ => "no result".to_owned(),
                };
                if failed > 0 {
                    text.push_str(&format!(", {failed} failed"));
                }
                if mode == FaultMode::Identify {
                    let effective = sel
                        .iter()
                        .filter(|r| r.fault_effective_at_s.is_some())
                        .count();
                    let found = sel
                        .iter()
                        .filter(|r| matches!(r.identification_delay_s, Some(Some(_))))
                        .count();
                    // The right valve reported as another kind (a degraded valve of flow
                    // factor 0.25 or less is `stuck_closed`, docs/faults.md): not counted as
                    // identified, but said.
                    let other_kind = sel
                        .iter()
                        .filter(|r| {
                            r.fault_effective_at_s.is_some()
                                && !matches!(r.identification_delay_s, Some(Some(_)))
                                && r.identified.as_ref().is_some_and(|ids| {
                                    ids.iter().any(|i| {
                                        Some(&i.path) == r.path.as_ref() && Some(i.valve) == r.valve
                                    })
                                })
                        })
                        .count();
                    text.push_str(&format!(
                        "; identified {found} of the {effective} that changed the flow"
                    ));
                    if other_kind > 0 {
                        text.push_str(&format!(
                            " (with its kind; {other_kind} more the right valve as another kind)"
                        ));
                    }
                }
                rows.push((format!("{}, {}", kind.label(), mode.name()), text));
            }
        }
        format!(
            "fault map of {}: {} runs on {} in {} s\n{}",
            self.plan.base.name,
            self.runs.len(),
            crate::ui::threads(self.jobs),
            sig(self.wall_s, 3),
            table(&rows)
        )
    }
}

/// A heat map as SVG: one row per path, one column per valve, cells coloured by the value
/// (white at 1, red above up to the largest value or 2, blue below down to 0) and labelled
/// with it; a missing value is grey.
pub fn heat_map_svg(title: &str, grid: &[Vec<Option<f64>>]) -> String {
    let cols = grid.iter().map(Vec::len).max().unwrap_or(0).max(1);
    let (cell_w, cell_h, left, top) = (44.0, 34.0, 50.0, 56.0);
    let height = top + grid.len() as f64 * cell_h + 60.0;
    let hi = grid
        .iter()
        .flatten()
        .flatten()
        .copied()
        .fold(2.0f64, f64::max);
    let caption = format!(
        "valve index (0-based) across, path down; colour: blue below 1 (better than \
         healthy), white 1, red up to {}",
        sig(hi, 3)
    );
    // Wide enough for the cells, the title and the caption (at about 0.6 em a character),
    // so that a DFCU of few valves does not cut them off.
    let text_width = |text: &str, font: f64| text.chars().count() as f64 * 0.6 * font;
    let width = (left + cols as f64 * cell_w + 20.0)
        .max(10.0 + text_width(title, 14.0) + 10.0)
        .max(left + text_width(&caption, 11.0) + 10.0);
    let colour = |v: f64| -> String {
        let (r, g, b) = if v >= 1.0 {
            let x = ((v - 1.0) / (hi - 1.0)).clamp(0.0, 1.0);
            (255.0, 255.0 * (1.0 - x), 255.0 * (1.0 - x))
        } else {
            let x = (1.0 - v).clamp(0.0, 1.0);
            (255.0 * (1.0 - x), 255.0 * (1.0 - 0.6 * x), 255.0)
        };
        format!("rgb({:.0},{:.0},{:.0})", r, g, b)
    };
    let mut svg = format!(
        "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"{width:.0}\" height=\"{height:.0}\" \
         viewBox=\"0 0 {width:.0} {height:.0}\" font-family=\"sans-serif\">\n\
         <rect width=\"100%\" height=\"100%\" fill=\"white\"/>\n\
         <text x=\"10\" y=\"22\" font-size=\"14\">{}</text>\n",
        xml_escape(title)
    );
    for c in 0..cols {
        svg.push_str(&format!(
            "<text x=\"{:.1}\" y=\"{:.1}\" font-size=\"11\" text-anchor=\"middle\">{c}</text>\n",
            left + (c as f64 + 0.5) * cell_w,
            top - 6.0
        ));
    }
    for (r, row) in grid.iter().enumerate() {
        let y = top + r as f64 * cell_h;
        let name = Path::ALL.get(r).map_or("", |p| p.name()).to_uppercase();
        svg.push_str(&format!(
            "<text x=\"{:.1}\" y=\"{:.1}\" font-size=\"12\" text-anchor=\"end\">{name}</text>\n",
            left - 8.0,
            y + cell_h * 0.6
        ));
        for (c, v) in row.iter().enumerate() {
            let x = left + c as f64 * cell_w;
            let (fill, label) = match v {
                Some(v) => (colour(*v), sig(*v, 3)),
                None => ("rgb(200,200,200)".to_owned(), "-".to_owned()),
            };
            svg.push_str(&format!(
                "<rect x=\"{x:.1}\" y=\"{y:.1}\" width=\"{cell_w:.1}\" height=\"{cell_h:.1}\" \
                 fill=\"{fill}\" stroke=\"white\"/>\n<text x=\"{:.1}\" y=\"{:.1}\" \
                 font-size=\"10\" text-anchor=\"middle\">{label}</text>\n",
                x + cell_w / 2.0,
                y + cell_h * 0.6
            ));
        }
    }
    let y = top + grid.len() as f64 * cell_h + 24.0;
    svg.push_str(&format!(
        "<text x=\"{left:.1}\" y=\"{y:.1}\" font-size=\"11\">{caption}</text>\n</svg>\n"
    ));
    svg
}

fn xml_escape(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
}

/// Runs `dh faults`.
pub fn run(args: FaultsArgs, ui: &Ui) -> anyhow::Result<()> {
    if let Some(f) = args.overrides.fault.first() {
        return Err(bad(format!(
            "--fault {f}: dh faults takes no --fault, it maps every single-valve fault \
             itself, one per run (choose them with --kind and --at); to run with given \
             faults, use `dh simulate --fault ...` (or `dh sweep` with --fault)"
        )));
    }
    let sets = args.overrides.assignments()?;
    let base = Resolved::load(&args.scenario, &sets)?;
    let plan = FaultsPlan::new(base, &args.kind, &args.handling, args.at)?;
    // Before the runs: an --out that is not dh's, or that another dh writes, is refused
    // before any work, and the lock is held from here.
    let out = crate::output_dir::OutputDir::begin(&args.out)?;
    let done = fault_map(plan, ui)?;
    out.finish(&done.outputs()?, ui, done.table())?;
    if let Some(note) = panic_note(done.panicked, "the error field of faults.json") {
        eprint_line(&note);
    }
    let failed: Vec<&FaultRunRow> = done.runs.iter().filter(|r| r.error.is_some()).collect();
    if let Some(first) = failed.first() {
        anyhow::bail!(
            "{} of {} runs failed (see the error field of faults.json); the first: {}",
            failed.len(),
            done.runs.len(),
            first.error.clone().unwrap_or_default()
        );
    }
    Ok(())
}
