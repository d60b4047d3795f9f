//! The figure of a sweep (`sweep.svg`), drawn from the rows of `sweep.csv`, so that
//! `dh sweep` and `dh merge` draw the same figure from the same rows.
//!
//! - Two grid keys and no random key: a heat map of the metric over both keys.
//! - Other grids: the metric over the first key (if numeric), one line per combination of
//!   the other keys: at most 8, chosen by [`keep_extremes`] (the highest and the lowest
//!   peak kept) when there are more, the figure saying how many and which were left out
//!   ([`lines_note`]); the legend right of the plot area; a line without a point (every
//!   run of it failed) named in the note ([`missing_lines`]).
//! - Random keys (Monte Carlo): a scatter of the metric over each random key (one colour per
//!   grid combination, up to 8), then the metric's distribution (a histogram).

use crate::error::bad;
use crate::plot::{
    group_by_label, has_ties, keep_extremes, marked_lines, Figure, HeatMap, Legend, Panel, Series,
    COLORS, LEGEND_WIDTH,
};
use crate::ui::{count, counted, sig};

/// The metrics a sweep can plot (`--metric`): every numeric column of `sweep.csv`.
pub const METRICS: [&str; 31] = [
    "max_position_error_m",
    "rms_position_error_m",
    "peak_velocity_m_per_s",
    "reference_peak_velocity_m_per_s",
    "performance_index_s",
    "performance_index_simulated_peak_s",
    "max_force_error_n",
    "valve_switches",
    "valve_switches_pa",
    "valve_switches_at",
    "valve_switches_pb",
    "valve_switches_bt",
    "max_valve_switching_frequency_hz",
    "min_valve_switch_interval_s",
    "supply_j",
    "returned_to_tank_j",
    "throttling_loss_j",
    "mechanical_work_j",
    "mechanical_work_out_j",
    "friction_loss_j",
    "load_work_j",
    "kinetic_change_j",
    "end_stop_loss_j",
    "friction_hold_loss_j",
    "mechanical_residual_j",
    "stored_change_j",
    "cavitation_floor_j",
    "balance_residual_j",
    "efficiency",
    "simulated_s",
    "wall_s",
];

/// The default `--metric`.
pub const DEFAULT_METRIC: &str = "max_position_error_m";

/// Refuses (as bad input) a metric that is not one of [`METRICS`], listing them.
pub fn check_metric(metric: &str) -> anyhow::Result<()> {
    if METRICS.contains(&metric) {
        return Ok(());
    }
    let hint = crate::keys::closest(metric, METRICS.iter().copied())
        .map(|c| format!("did you mean `{c}`? "))
        .unwrap_or_default();
    Err(bad(format!(
        "--metric `{metric}`: not a metric of a sweep; {hint}expected one of {}",
        METRICS.join(", ")
    )))
}

/// The metric in human units for a plot: the factor from SI and the axis label.
fn human(metric: &str) -> (f64, String) {
    let (stem, scale, unit) = if let Some(s) = metric.strip_suffix("_m_per_s") {
        (s, 1e3, "mm/s")
    } else if let Some(s) = metric.strip_suffix("_m") {
        (s, 1e3, "mm")
    } else if let Some(s) = metric.strip_suffix("_s") {
        (s, 1.0, "s")
    } else if let Some(s) = metric.strip_suffix("_n") {
        (s, 1e-3, "kN")
    } else if let Some(s) = metric.strip_suffix("_j") {
        (s, 1.0, "J")
    } else if let Some(s) = metric.strip_suffix("_hz") {
        (s, 1.0, "Hz")
    } else {
        (metric, 1.0, "")
    };
    let words = stem.replace('_', " ");
    let label = if unit.is_empty() {
        words
    } else {
        format!("{words} ({unit})")
    };
    (scale, label)
}

/// What the figure needs of a sweep besides its rows.
#[derive(Debug, Clone)]
pub struct Layout {
    /// The scenario's name.
    pub name: String,
    /// The grid keys, each with its values as written, in grid order.
    pub grid: Vec<(String, Vec<String>)>,
    /// The random keys.
    pub random: Vec<String>,
    /// Runs per grid combination: the samples of a Monte Carlo sweep, else 1.
    pub samples: usize,
}

/// One row of `sweep.csv`, as the figure reads it.
struct Row {
    /// Index of the grid combination.
    combo: usize,
    /// The value index of each grid key.
    idx: Vec<usize>,
    /// The value of each random key.
    random: Vec<f64>,
    /// The metric in human units, if the run has it.
    metric: Option<f64>,
    /// Whether the run failed (its `error` is not empty).
    failed: bool,
}

fn rows(layout: &Layout, csv: &[u8], metric: &str, scale: f64) -> anyhow::Result<Vec<Row>> {
    let mut r = csv::Reader::from_reader(csv);
    let header = r.headers()?.clone();
    let sample_col = usize::from(!layout.random.is_empty());
    let first_key = 1 + sample_col;
    let first_random = first_key + layout.grid.len();
    let first_metric = first_random + layout.random.len();
    let m = header
        .iter()
        .skip(first_metric)
        .position(|h| h == metric)
        .map(|i| i + first_metric)
        .ok_or_else(|| anyhow::anyhow!("sweep.csv has no column `{metric}`"))?;
    let error = header.iter().position(|h| h == "error");
    let sizes: Vec<usize> = layout.grid.iter().map(|(_, v)| v.len()).collect();
    let mut out = Vec::new();
    for rec in r.records() {
        let rec = rec?;
        let run: usize = rec.get(0).unwrap_or("").parse()?;
        let combo = run / layout.samples.max(1);
        let mut idx = vec![0; sizes.len()];
        let mut c = combo;
        for (k, n) in sizes.iter().enumerate().rev() {
            idx[k] = c % n.max(&1);
            c /= n.max(&1);
        }
        let random = (0..layout.random.len())
            .map(|k| {
                rec.get(first_random + k)
                    .and_then(|t| t.parse().ok())
                    .unwrap_or(f64::NAN)
            })
            .collect();
        let metric = rec
            .get(m)
            .and_then(|t| t.parse::<f64>().ok())
            .map(|v| v * scale)
            .filter(|v| v.is_finite());
        let failed = error
            .and_then(|e| rec.get(e))
            .is_some_and(|e| !e.is_empty());
        out.push(Row {
            combo,
            idx,
            random,
            metric,
            failed,
        });
    }
    Ok(out)
}

/// `sweep.svg` for the rows `csv` (the bytes of `sweep.csv`) of a sweep laid out as
/// `layout`, of `metric`; `None` if there is nothing to draw (no run has the metric, or a
/// single grid key that is not numeric).
pub fn svg(layout: &Layout, csv: &[u8], metric: &str) -> anyhow::Result<Option<String>> {
    let (scale, label) = human(metric);
    let rows = rows(layout, csv, metric, scale)?;
    if rows.iter().all(|r| r.metric.is_none()) {
        return Ok(None);
    }
    if !layout.random.is_empty() {
        return Figure::stacked(monte_carlo(layout, &rows, &label), 320)
            .to_svg()
            .map(Some);
    }
    if layout.grid.len() == 2 {
        return heat_map(layout, &rows, &label).to_svg().map(Some);
    }
    lines(layout, &rows, &label).map(|f| f.to_svg()).transpose()
}

/// `k=v, k=v` of the grid combination `idx`, from key `from` on, the values as
/// [`value_text`] shows them.
fn combo_label(layout: &Layout, idx: &[usize], from: usize) -> String {
    layout.grid[from..]
        .iter()
        .zip(&idx[from..])
        .map(|((k, v), &i)| format!("{k}={}", value_text(&v[i])))
        .collect::<Vec<_>>()
        .join(", ")
}

/// A grid value as a legend shows it: a number in at most 4 significant digits
/// ([`sig`], trailing zeros dropped: `933333333.3333334` is `9.333e8`) when that is shorter
/// than the text as written, else the text as written (`0.0025`, `exact`).
pub fn value_text(raw: &str) -> String {
    let Some(x) = raw.trim().parse::<f64>().ok().filter(|x| x.is_finite()) else {
        return raw.to_owned();
    };
    let s = sig(x, 4);
    let (mantissa, exponent) = match s.split_once('e') {
        Some((m, e)) => (m, format!("e{e}")),
        None => (s.as_str(), String::new()),
    };
    let mantissa = if mantissa.contains('.') {
        mantissa.trim_end_matches('0').trim_end_matches('.')
    } else {
        mantissa
    };
    let short = format!("{mantissa}{exponent}");
    if short.len() < raw.len() {
        short
    } else {
        raw.to_owned()
    }
}

/// The note of a figure of lines (one per combination of the keys `keys`): which keys the
/// line labels give the values of, and, when lines were left out ([`keep_extremes`]), how
/// many of `total` are shown, by what rule (of `ranked_by`), and which are not (the first
/// few of `left_out`).
pub fn lines_note(
    keys: &[&str],
    total: usize,
    left_out: &[String],
    ranked_by: &str,
) -> Vec<String> {
    let mut note = Vec::new();
    if !keys.is_empty() {
        note.push(format!("lines: {}", keys.join(", ")));
    }
    if left_out.is_empty() {
        return note;
    }
    note.push(format!(
        "{} of {} lines shown: ranked by their",
        count(total - left_out.len()),
        count(total)
    ));
    note.push(format!("highest {ranked_by},"));
    note.push("the top and bottom and evenly between.".into());
    note.push(format!(
        "Not shown ({}; all in sweep.csv):",
        count(left_out.len())
    ));
    const LISTED: usize = 6;
    for l in left_out.iter().take(LISTED) {
        note.push(format!("  {l}"));
    }
    if left_out.len() > LISTED {
        note.push(format!("  and {} more", count(left_out.len() - LISTED)));
    }
    note
}

/// The note of a figure of lines whose points share positions along the first key `key`
/// ([`has_ties`]): each run is a point, and the lines join the medians (`what`: of which
/// coordinates) at each of its values.
pub fn ties_note(key: &str, what: &str) -> Vec<String> {
    vec![
        "points: each run. Lines join, in the order".into(),
        format!("of {key}, the median{what}"),
        "of the runs at each of its values.".into(),
    ]
}

/// Why a line of a figure of lines is not drawn: `(label, why)` of each line none of
/// whose runs has a point, in the order of `runs` (each run's line label, whether it has a
/// point and whether it failed): "every run failed", or `no_value` when some run of it
/// succeeded without the plotted value.
pub fn missing_lines(
    runs: impl IntoIterator<Item = (String, bool, bool)>,
    no_value: &str,
) -> Vec<(String, String)> {
    let lines = group_by_label(
        runs.into_iter()
            .map(|(l, drawn, failed)| (l, (drawn, failed))),
    );
    lines
        .into_iter()
        .filter(|(_, runs)| !runs.iter().any(|r| r.0))
        .map(|(l, runs)| {
            let why = if runs.iter().all(|r| r.1) {
                "every run failed".to_owned()
            } else {
                no_value.to_owned()
            };
            (l, why)
        })
        .collect()
}

/// The note of the lines [`missing_lines`] found: `no line for LABEL: WHY`, the first few,
/// then how many more.
pub fn missing_note(missing: &[(String, String)]) -> Vec<String> {
    const LISTED: usize = 6;
    let mut note: Vec<String> = missing
        .iter()
        .take(LISTED)
        .map(|(l, why)| format!("no line for {l}: {why}"))
        .collect();
    if missing.len() > LISTED {
        note.push(format!(
            "and {} more lines without a point (sweep.csv)",
            count(missing.len() - LISTED)
        ));
    }
    note
}

/// The label of the line of grid combination `idx` in a figure of lines over the first key:
/// the other keys' values ([`value_text`]), the keys named once in [`lines_note`].
pub fn line_label(grid: &[(String, Vec<String>)], idx: &[usize]) -> String {
    grid[1..]
        .iter()
        .zip(&idx[1..])
        .map(|((_, v), &i)| value_text(&v[i]))
        .collect::<Vec<_>>()
        .join(", ")
}

fn heat_map(layout: &Layout, rows: &[Row], label: &str) -> HeatMap {
    let (x, y) = (&layout.grid[0], &layout.grid[1]);
    let mut cells = vec![vec![None; y.1.len()]; x.1.len()];
    for r in rows {
        cells[r.idx[0]][r.idx[1]] = r.metric;
    }
    HeatMap {
        title: format!("{}: {label}", layout.name),
        x_label: x.0.clone(),
        y_label: y.0.clone(),
        value_label: label.to_owned(),
        x_categories: x.1.clone(),
        y_categories: y.1.clone(),
        cells,
    }
}

fn lines(layout: &Layout, rows: &[Row], label: &str) -> Option<Figure> {
    let (key, values) = layout.grid.first()?;
    let xs: Vec<f64> = values
        .iter()
        .map(|v| v.parse::<f64>().ok().filter(|x| x.is_finite()))
        .collect::<Option<_>>()?;
    let groups = group_by_label(rows.iter().filter_map(|r| {
        let m = r.metric?;
        let x = xs[r.idx[0]];
        Some((line_label(&layout.grid, &r.idx), (x, x, m)))
    }));
    let total = groups.len();
    let ties = has_ties(&groups);
    let (groups, left_out) = keep_extremes(groups, COLORS.len());
    let keys: Vec<&str> = layout.grid[1..].iter().map(|(k, _)| k.as_str()).collect();
    // Lines of the default width 2.
    let series = marked_lines(groups, label, 2);
    let mut note = lines_note(&keys, total, &left_out, label);
    note.extend(missing_note(&missing_lines(
        rows.iter().map(|r| {
            (
                line_label(&layout.grid, &r.idx),
                r.metric.is_some(),
                r.failed,
            )
        }),
        &format!("no run has its {label}"),
    )));
    if ties {
        note.extend(ties_note(key, ""));
    }
    Some(Figure {
        width: 900 + LEGEND_WIDTH,
        ..Figure::single(Panel {
            title: format!("{}: {label} over {key}", layout.name),
            x_label: key.clone(),
            y_label: label.to_owned(),
            series,
            legend: Legend::Outside,
            note,
            ..Panel::default()
        })
    })
}

fn monte_carlo(layout: &Layout, rows: &[Row], label: &str) -> Vec<Panel> {
    let combos: usize = layout.grid.iter().map(|(_, v)| v.len()).product();
    // One group per grid combination when they fit the colours, else one of all runs.
    let grouped = combos > 1 && combos <= 8;
    let group_of = |r: &Row| if grouped { r.combo } else { 0 };
    let groups = if grouped { combos } else { 1 };
    let group_label = |g: usize| -> String {
        if !grouped {
            return if combos > 1 {
                "all runs".to_owned()
            } else {
                String::new()
            };
        }
        let label = rows
            .iter()
            .find(|r| r.combo == g)
            .map(|r| combo_label(layout, &r.idx, 0))
            .unwrap_or_default();
        // A combination without a point is in the legend, saying why.
        let mut of_g = rows.iter().filter(|r| r.combo == g).peekable();
        let has_runs = of_g.peek().is_some();
        let (mut none_drawn, mut all_failed) = (true, true);
        for r in of_g {
            none_drawn &= r.metric.is_none();
            all_failed &= r.failed;
        }
        match (has_runs && none_drawn, all_failed) {
            (true, true) => format!("{label} (every run failed)"),
            (true, false) => format!("{label} (no run has the value)"),
            _ => label,
        }
    };
    let mut panels: Vec<Panel> = layout
        .random
        .iter()
        .enumerate()
        .map(|(k, key)| {
            let series = (0..groups)
                .map(|g| {
                    let pts = rows
                        .iter()
                        .filter(|r| group_of(r) == g)
                        .filter_map(|r| Some((r.random[k], r.metric?)))
                        .collect();
                    Series::line(group_label(g), pts, g).points().width(0)
                })
                .collect();
            Panel {
                title: format!("{}: {label} over {key}", layout.name),
                x_label: key.clone(),
                y_label: label.to_owned(),
                series,
                ..Panel::default()
            }
        })
        .collect();
    let values: Vec<f64> = rows.iter().filter_map(|r| r.metric).collect();
    let (lo, hi) = values
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| {
            (a.min(*v), b.max(*v))
        });
    let (lo, hi) = if hi - lo > 1e-12 * hi.abs().max(lo.abs()) {
        (lo, hi)
    } else {
        let w = 0.5 * lo.abs().max(1e-9);
        (lo - w, hi + w)
    };
    let bins = ((values.len() as f64).sqrt().ceil() as usize).clamp(5, 40);
    let width = (hi - lo) / bins as f64;
    let count = |g: Option<usize>| -> Vec<(f64, f64)> {
        let mut n = vec![0u64; bins];
        for r in rows.iter().filter(|r| g.map_or(true, |g| group_of(r) == g)) {
            if let Some(v) = r.metric {
                let b = (((v - lo) / width).floor().max(0.0) as usize).min(bins - 1);
                n[b] += 1;
            }
        }
        n.iter()
            .enumerate()
            .map(|(b, &c)| (lo + (b as f64 + 0.5) * width, c as f64))
            .collect()
    };
    let series = if grouped {
        (0..groups)
            .flat_map(|g| {
                // A combination without a value (every run failed) draws no line along
                // zero: it is in the legend only, saying why.
                let drawn = rows.iter().any(|r| r.combo == g && r.metric.is_some());
                let pts = if drawn { count(Some(g)) } else { Vec::new() };
                [
                    Series::line(group_label(g), pts.clone(), g),
                    Series::line("", pts, g).points().width(0),
                ]
            })
            .collect()
    } else {
        vec![Series::line("", count(None), 0).bars(0.9 * width)]
    };
    panels.push(Panel {
        title: format!(
            "{}: distribution of {label} ({} of {})",
            layout.name,
            crate::ui::count(values.len()),
            counted(rows.len(), "run", "runs")
        ),
        x_label: label.to_owned(),
        y_label: "runs".into(),
        series,
        x_range: Some((lo, hi)),
        y_range: (!grouped).then(|| {
            let top = count(None).iter().map(|p| p.1).fold(0.0, f64::max);
            (0.0, (top * 1.08).max(1.0))
        }),
        ..Panel::default()
    });
    panels
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn metrics_in_human_units() {
        assert_eq!(
            human("max_position_error_m"),
            (1e3, "max position error (mm)".into())
        );
        assert_eq!(human("peak_velocity_m_per_s").1, "peak velocity (mm/s)");
        assert_eq!(human("max_force_error_n").0, 1e-3);
        assert_eq!(
            human("valve_switches_pa"),
            (1.0, "valve switches pa".into())
        );
        assert!(check_metric("valve_switches").is_ok());
        let e = check_metric("max_position_eror_m").unwrap_err().to_string();
        assert!(e.contains("did you mean `max_position_error_m`") && e.contains("simulated_s"));
    }

    #[test]
    fn lines_without_a_point_are_named_with_why() {
        let runs = [
            ("a", true, false),
            ("b", false, true),
            ("a", false, true),
            ("b", false, true),
            ("c", false, false),
            ("c", false, true),
        ];
        let missing = missing_lines(
            runs.iter().map(|&(l, d, f)| (l.to_owned(), d, f)),
            "no run has it",
        );
        assert_eq!(
            missing,
            vec![
                ("b".to_owned(), "every run failed".to_owned()),
                ("c".to_owned(), "no run has it".to_owned())
            ]
        );
        assert_eq!(missing_note(&missing)[0], "no line for b: every run failed");
        let many: Vec<(String, String)> = (0..8).map(|i| (i.to_string(), "x".into())).collect();
        let note = missing_note(&many);
        assert_eq!(note.len(), 7);
        assert_eq!(note[6], "and 2 more lines without a point (sweep.csv)");
    }

    #[test]
    fn legend_values_in_significant_digits() {
        assert_eq!(value_text("933333333.3333334"), "9.333e8");
        assert_eq!(value_text("0.0025"), "0.0025");
        assert_eq!(value_text("700000000"), "7e8");
        assert_eq!(value_text("266.6666666666667"), "266.7");
        assert_eq!(value_text("200"), "200");
        assert_eq!(value_text("exact"), "exact");
    }
}
