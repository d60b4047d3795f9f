//! Switching and energy figures for people: the lines `dh simulate` and the reproduction
//! report show for `metrics.valve_switches*` and `metrics.energy`, and the sweep's trade-off
//! figure (max position error against valve switches, `sweep-switches.svg`).

use dh_core::{Metrics, Path};

use crate::plot::{
    group_by_label, has_ties, keep_extremes, marked_lines, Figure, Legend, Panel, COLORS,
    LEGEND_WIDTH,
};
use crate::ui::sig;

/// The dotted names (`energy.stored_change_j`, ...) of the metrics of `m` that are not
/// finite, which the JSON files write as `null`: overflows of inputs at the edge of f64
/// (e.g. `plant.bulk_modulus=5e-324`), where a metric that normally has a value would
/// otherwise be `null` without a word.
pub fn non_finite_metrics(m: &Metrics) -> Vec<String> {
    // TOML keeps NaN and infinities (JSON has no word for them); a `None` is left out.
    let Ok(v) = toml::Value::try_from(m) else {
        return Vec::new();
    };
    crate::keys::leaves(&v)
        .into_iter()
        .filter(|(_, x)| !crate::keys::is_finite(x))
        .map(|(key, _)| key)
        .collect()
}

/// The busiest valve: (path, valve index, its switchings), the first on ties; `None`
/// without per-valve counts.
pub fn busiest_valve(m: &Metrics) -> Option<(Path, usize, u64)> {
    let mut best: Option<(Path, usize, u64)> = None;
    for p in Path::ALL {
        for (i, &n) in m.valve_switches_per_valve.get(p).iter().enumerate() {
            if best.map_or(true, |(_, _, b)| n > b) {
                best = Some((p, i, n));
            }
        }
    }
    best
}

fn joules(x: f64) -> String {
    if x.abs() >= 1e3 {
        format!("{} kJ", sig(x * 1e-3, 4))
    } else {
        format!("{} J", sig(x, 3))
    }
}

/// The switching and energy lines of `m` as (quantity, value) pairs, in human units.
pub fn rows(m: &Metrics) -> Vec<(String, String)> {
    let mut rows = Vec::new();
    if let Some((p, i, n)) = busiest_valve(m) {
        let text = if n == 0 {
            "none (no valve switched)".to_owned()
        } else {
            format!("{n} switches ({} valve {i})", p.name().to_uppercase())
        };
        rows.push(("busiest valve".to_owned(), text));
    }
    rows.push((
        "max valve switching frequency".to_owned(),
        format!(
            "{} Hz{}",
            sig(m.max_valve_switching_frequency_hz, 3),
            m.min_valve_switch_interval_s
                .map_or(String::new(), |t| format!(
                    " (shortest interval {} ms)",
                    sig(t * 1e3, 3)
                ))
        ),
    ));
    let Some(e) = &m.energy else {
        return rows;
    };
    let t = &e.throttling_loss_j;
    rows.push(("supply energy".to_owned(), joules(e.supply_j)));
    if e.returned_to_tank_j != 0.0 {
        rows.push(("returned to tank".to_owned(), joules(e.returned_to_tank_j)));
    }
    rows.push((
        "throttling losses".to_owned(),
        format!(
            "{} (PA {}, AT {}, PB {}, BT {})",
            joules(t.pa + t.at + t.pb + t.bt),
            joules(t.pa),
            joules(t.at),
            joules(t.pb),
            joules(t.bt)
        ),
    ));
    rows.push((
        "mechanical work".to_owned(),
        format!(
            "{} (delivered {}; friction {}, load {})",
            joules(e.mechanical_work_j),
            joules(e.mechanical_work_out_j),
            joules(e.friction_loss_j),
            joules(e.load_work_j)
        ),
    ));
    rows.push(("stored energy change".to_owned(), joules(e.stored_change_j)));
    if e.cavitation_floor_j != 0.0 {
        rows.push(("cavitation floor".to_owned(), joules(e.cavitation_floor_j)));
    }
    rows.push((
        "efficiency".to_owned(),
        e.efficiency.map_or("-".to_owned(), |x| {
            format!("{} % (work delivered / supply)", sig(x * 100.0, 3))
        }),
    ));
    rows.push((
        "energy balance residual".to_owned(),
        format!(
            "{} J{}",
            sig(e.balance_residual_j, 2),
            e.balance_residual_relative
                .map_or(String::new(), |r| format!(" ({} of supply)", sig(r, 2)))
        ),
    ));
    rows
}

/// The valve switches of a run: the total, then per path.
pub fn switches(m: &Metrics) -> String {
    let s = &m.valve_switches;
    format!(
        "{} (PA {}, AT {}, PB {}, BT {})",
        m.total_switches(),
        s.pa,
        s.at,
        s.pb,
        s.bt
    )
}

/// [`rows`] of several runs side by side: one row per quantity (those of any run, in the
/// order they first appear), its label then one cell per run (`-` where a run has none),
/// after a first row of the valve switches.
pub fn side_by_side(runs: &[&Metrics]) -> Vec<Vec<String>> {
    let mut out: Vec<Vec<String>> = vec![std::iter::once("valve switches".to_owned())
        .chain(runs.iter().map(|m| switches(m)))
        .collect()];
    for (k, m) in runs.iter().enumerate() {
        for (label, value) in rows(m) {
            let row = match out.iter().position(|r| r[0] == label) {
                Some(i) => i,
                None => {
                    let mut r = vec!["-".to_owned(); runs.len() + 1];
                    r[0] = label;
                    out.push(r);
                    out.len() - 1
                }
            };
            out[row][k + 1] = value;
        }
    }
    out
}

/// One point of [`tradeoff_figure`]: the line it belongs to, its position along it and
/// the run's metrics.
pub struct TradeoffPoint<'a> {
    /// Legend text of its line (the values of the keys that do not vary along it).
    pub line: String,
    /// Its position along the line (the first varied value): points are joined in its
    /// order.
    pub along: f64,
    /// The run's metrics.
    pub metrics: &'a Metrics,
}

/// Max position error (mm) against total valve switches, one line per value of `line`
/// (at most 8) joining its points in the order of `along` (points that share an `along`,
/// the Monte Carlo samples of one grid value, are joined by their median, and the note says
/// so: [`marked_lines`]), titled with the varied key `key`; `None` when no run tracks a
/// motion reference.
/// More lines than colours: [`keep_extremes`] keeps 8 (those with the highest and the lowest
/// peak error among them) and the note right of the plot says which were left out; `keys`
/// names the keys whose values label the lines.
/// `missing` lists the lines that have no point, each with why
/// ([`missing_lines`](crate::commands::sweep_plot::missing_lines)), for the note.
pub fn tradeoff_figure(
    name: &str,
    key: &str,
    keys: &[&str],
    points: &[TradeoffPoint<'_>],
    missing: &[(String, String)],
) -> Option<Figure> {
    // Per line: its label and its points (along, switches, error in mm).
    let lines = group_by_label(points.iter().filter_map(|p| {
        let e = p.metrics.max_position_error_m?;
        let pt = (p.along, p.metrics.total_switches() as f64, e * 1e3);
        Some((p.line.clone(), pt))
    }));
    if lines.is_empty() {
        return None;
    }
    let total = lines.len();
    let ties = has_ties(&lines);
    let (lines, left_out) = keep_extremes(lines, COLORS.len());
    let series = marked_lines(lines, &format!("along {key}"), 1);
    let mut note =
        crate::commands::sweep_plot::lines_note(keys, total, &left_out, "max position error (mm)");
    note.extend(crate::commands::sweep_plot::missing_note(missing));
    if ties {
        // Monte Carlo samples of each grid value: joined in the order of the runs, they
        // drew a zig-zag.
        note.extend(crate::commands::sweep_plot::ties_note(
            key,
            "s (switches and error)",
        ));
    }
    Some(Figure {
        width: 900 + LEGEND_WIDTH,
        ..Figure::single(Panel {
            title: format!("{name}: max position error against valve switches ({key})"),
            x_label: "valve switches (openings + closings, all paths)".into(),
            y_label: "max position error (mm)".into(),
            series,
            legend: Legend::Outside,
            note,
            ..Panel::default()
        })
    })
}

/// [`tradeoff_figure`] of a sweep: along the first grid key, one line per combination of
/// the other grid keys. `grid` holds each grid key with its values as written (the line
/// labels), `along` each value of the first key's position (its number, else its index),
/// `runs` each run's metrics (`None` if it failed) and its grid value indices. `dh sweep`
/// and `dh merge` draw `sweep-switches.svg` with it, from the sweep and from its shards'
/// files alike. `None` without a grid key or when no run tracks a motion reference.
pub fn sweep_tradeoff(
    name: &str,
    grid: &[(String, Vec<String>)],
    along: &[f64],
    runs: &[(Option<&Metrics>, Vec<usize>)],
) -> Option<Figure> {
    let (first, _) = grid.first()?;
    let points: Vec<TradeoffPoint<'_>> = runs
        .iter()
        .filter_map(|(metrics, idx)| {
            Some(TradeoffPoint {
                line: crate::commands::sweep_plot::line_label(grid, idx),
                along: along[idx[0]],
                metrics: (*metrics)?,
            })
        })
        .collect();
    let keys: Vec<&str> = grid[1..].iter().map(|(k, _)| k.as_str()).collect();
    // A line every run of which failed is said to be missing, not left out silently.
    let missing = crate::commands::sweep_plot::missing_lines(
        runs.iter().map(|(m, idx)| {
            let drawn = m.is_some_and(|m| m.max_position_error_m.is_some());
            let line = crate::commands::sweep_plot::line_label(grid, idx);
            (line, drawn, m.is_none())
        }),
        "no run has a max position error",
    );
    tradeoff_figure(name, first, &keys, &points, &missing)
}

#[cfg(test)]
mod tests {
    use super::*;
    use dh_core::EnergyMetrics;

    #[test]
    fn non_finite_metrics_are_named() {
        let mut m = Metrics {
            max_position_error_m: Some(1e-3),
            rms_position_error_m: None,
            peak_velocity_m_per_s: 0.2,
            reference_peak_velocity_m_per_s: None,
            performance_index_s: None,
            performance_index_simulated_peak_s: None,
            max_force_error_n: 0.0,
            valve_switches: Default::default(),
            valve_switches_per_valve: Default::default(),
            max_valve_switching_frequency_hz: 0.0,
            min_valve_switch_interval_s: None,
            energy: None,
        };
        assert!(non_finite_metrics(&m).is_empty());
        m.max_force_error_n = f64::INFINITY;
        let mut e = EnergyMetrics::of(&Default::default());
        e.stored_change_j = f64::NAN;
        m.energy = Some(e);
        assert_eq!(
            non_finite_metrics(&m),
            ["max_force_error_n", "energy.stored_change_j"]
        );
    }
}
