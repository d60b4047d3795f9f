//! The scaling plot of the exhaustive search (docs/PERFORMANCE.md): reads criterion's
//! results of the bench `exhaustive_scaling` (the groups `exhaustive_scaling` and
//! `exhaustive_brute_force`) and draws the median time per control step against the number
//! of four-way openings, log-log, with a table of the same numbers.
//!
//! Run `cargo bench -p dh --bench exhaustive_scaling` first, then, from the workspace root,
//! `cargo run -p dh-perf-plot`, which writes `docs/perf/exhaustive_scaling.svg` and
//! `docs/perf/exhaustive_scaling.md` (options: `cargo run -p dh-perf-plot -- --help`).
//!
//! The figure is drawn with plotters directly rather than with `dh_cli::plot`, whose
//! charts have no text beside a point.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use anyhow::{anyhow, bail, Context, Result};
use plotters::prelude::*;

/// The criterion group of the exhaustive search.
pub const SEARCH_GROUP: &str = "exhaustive_scaling";
/// The criterion group of the brute force.
pub const BRUTE_FORCE_GROUP: &str = "exhaustive_brute_force";
/// The cases a default bench run measures: all of them must have results.
pub const DEFAULT_CASES: [&str; 5] = [
    "binary_4x3",
    "binary_4x4",
    "binary_4x5",
    "binary_4x6",
    "equal_4x16",
];
/// The larger cases the bench runs only when `DH_BENCH_CASES` names them: drawn when their
/// results exist.
pub const LARGE_CASES: [&str; 2] = ["binary_4x7", "binary_4x8"];
/// The paper's sample time Ts (us), drawn as a reference line.
pub const SAMPLE_TIME_US: f64 = 4000.0;

/// The four-way openings of a bench case: `binary_4xB` has 2^(4B) (four DFCUs of B binary
/// valves), `equal_4xN` has (N + 1)^4 (four DFCUs of N equal valves). `None` for other names.
pub fn openings(case: &str) -> Option<f64> {
    if let Some(b) = case.strip_prefix("binary_4x") {
        let b: i32 = b.parse().ok()?;
        return (1..=16).contains(&b).then(|| 2f64.powi(4 * b));
    }
    let n: i32 = case.strip_prefix("equal_4x")?.parse().ok()?;
    (1..=64).contains(&n).then(|| f64::from(n + 1).powi(4))
}

/// Criterion's median of one bench, in microseconds, with its 95 % confidence interval.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Median {
    /// Point estimate (us).
    pub us: f64,
    /// Lower end of the confidence interval (us).
    pub lower_us: f64,
    /// Upper end of the confidence interval (us).
    pub upper_us: f64,
}

/// Parses the median of criterion's `estimates.json` (nanoseconds); `what` names the file
/// in errors.
pub fn parse_estimates(text: &str, what: &str) -> Result<Median> {
    let v: serde_json::Value =
        serde_json::from_str(text).with_context(|| format!("`{what}` is not JSON"))?;
    let field = |path: &[&str]| -> Result<f64> {
        let mut x = &v;
        for key in path {
            x = x.get(key).ok_or_else(|| {
                anyhow!(
                    "`{what}` has no `median.{}`: not criterion's estimates.json",
                    path[1..].join(".")
                )
            })?;
        }
        match x.as_f64() {
            Some(ns) if ns.is_finite() && ns > 0.0 => Ok(ns / 1e3),
            _ => bail!(
                "`{what}`: `median.{}` is not a positive time in ns",
                path[1..].join(".")
            ),
        }
    };
    Ok(Median {
        us: field(&["median", "point_estimate"])?,
        lower_us: field(&["median", "confidence_interval", "lower_bound"])?,
        upper_us: field(&["median", "confidence_interval", "upper_bound"])?,
    })
}

/// The file criterion writes for the latest run of `group/case` under `criterion`.
pub fn estimates_path(criterion: &Path, group: &str, case: &str) -> PathBuf {
    criterion
        .join(group)
        .join(case)
        .join("new")
        .join("estimates.json")
}

/// Reads the median of the latest run of `group/case`; a missing file is an error that
/// names it and the command that writes it.
pub fn read_median(criterion: &Path, group: &str, case: &str) -> Result<Median> {
    let path = estimates_path(criterion, group, case);
    let text = std::fs::read_to_string(&path).map_err(|e| {
        anyhow!(
            "cannot read `{}` ({e}): no criterion result for `{group}/{case}`; run \
             `cargo bench -p dh --bench exhaustive_scaling` first",
            path.display()
        )
    })?;
    parse_estimates(&text, &path.display().to_string())
}

/// One bench case: both medians.
#[derive(Debug, Clone, PartialEq)]
pub struct Row {
    /// The bench's name (`binary_4x5`).
    pub case: String,
    /// Its four-way openings.
    pub openings: f64,
    /// The exhaustive search, one control step.
    pub search: Median,
    /// The brute force, one control step.
    pub brute_force: Median,
}

/// The rows of every default case (refused if a result is missing) and of every larger
/// case whose search was benched, by the number of openings.
pub fn collect(criterion: &Path) -> Result<Vec<Row>> {
    let mut rows = Vec::new();
    for case in DEFAULT_CASES.iter().chain(&LARGE_CASES) {
        let optional = LARGE_CASES.contains(case);
        if optional && !estimates_path(criterion, SEARCH_GROUP, case).exists() {
            continue;
        }
        rows.push(Row {
            case: (*case).to_owned(),
            openings: openings(case).expect("a known case"),
            search: read_median(criterion, SEARCH_GROUP, case)?,
            brute_force: read_median(criterion, BRUTE_FORCE_GROUP, case)?,
        });
    }
    rows.sort_by(|a, b| a.openings.total_cmp(&b.openings));
    Ok(rows)
}

/// A time in us with three significant digits (`0.612`, `41.3`, `1250`).
pub fn us(v: f64) -> String {
    let decimals = (2 - v.abs().log10().floor() as i32).clamp(0, 6) as usize;
    format!("{v:.decimals$}")
}

/// A tick label of the y axis: [`us`] without trailing zeros (`0.5`, `50`).
fn tick(v: f64) -> String {
    let s = us(v);
    if s.contains('.') {
        s.trim_end_matches('0').trim_end_matches('.').to_owned()
    } else {
        s
    }
}

/// `n` openings as a power of two when it is one (`2^20`), else as a whole number.
fn openings_text(n: f64) -> String {
    let e = n.log2().round();
    if 2f64.powf(e) == n {
        format!("2^{e}")
    } else {
        format!("{n}")
    }
}

/// The table of the rows, in markdown; `note` (e.g. the load of the run) goes under it.
pub fn table(rows: &[Row], note: &str) -> String {
    let mut s = String::from(
        "# The exhaustive search's scaling: the numbers of `exhaustive_scaling.svg`\n\n\
         Written by `cargo run -p dh-perf-plot` from criterion's results of \
         `cargo bench -p dh --bench exhaustive_scaling` (median of one control step, its 95 % \
         confidence interval in brackets; see docs/PERFORMANCE.md).\n\n\
         | case | four-way openings | exhaustive search (us) | brute force (us) | brute force / search |\n\
         |---|---:|---:|---:|---:|\n",
    );
    for r in rows {
        let m = |m: &Median| format!("{} [{}, {}]", us(m.us), us(m.lower_us), us(m.upper_us));
        let power = openings_text(r.openings);
        let n = format!("{}", r.openings);
        let openings = if power == n {
            n
        } else {
            format!("{power} = {n}")
        };
        let _ = writeln!(
            s,
            "| `{}` | {openings} | {} | {} | {} |",
            r.case,
            m(&r.search),
            m(&r.brute_force),
            us(r.brute_force.us / r.search.us)
        );
    }
    if !note.is_empty() {
        let _ = write!(s, "\n{note}\n");
    }
    s
}

fn plot_error<E: std::fmt::Display>(e: E) -> anyhow::Error {
    anyhow!("cannot draw the plot: {e}")
}

const SEARCH_COLOR: RGBColor = RGBColor(31, 119, 180);
const BRUTE_COLOR: RGBColor = RGBColor(214, 39, 40);
const GREY: RGBColor = RGBColor(110, 110, 110);

/// The figure: time per control step (us, log) against four-way openings (log), the
/// exhaustive search and the brute force, each point labelled with its case and time, the
/// binary valves joined, the sample time Ts as a dashed line.
pub fn svg(rows: &[Row]) -> Result<String> {
    if rows.is_empty() {
        bail!("no bench results to plot");
    }
    let xs = || rows.iter().map(|r| r.openings);
    let ys = || rows.iter().flat_map(|r| [r.search.us, r.brute_force.us]);
    let (x_lo, x_hi) = (xs().fold(f64::MAX, f64::min), xs().fold(0.0, f64::max));
    let (y_lo, y_hi) = (ys().fold(f64::MAX, f64::min), ys().fold(0.0, f64::max));
    // Room on the right for the last point's label.
    let (x0, x1) = (x_lo / 2.5, x_hi * 12.0);
    let (y0, y1) = (y_lo / 3.0, (y_hi * 3.0).max(SAMPLE_TIME_US * 2.0));
    // Ticks: the powers 2^(4k) of the binary valves on x, 1-2-5 per decade on y.
    let x_ticks: Vec<f64> = (0..=16)
        .map(|k| 2f64.powi(4 * k))
        .filter(|v| (x0..=x1).contains(v))
        .collect();
    let y_ticks: Vec<f64> = (-3..=7)
        .flat_map(|d| [1.0, 2.0, 5.0].map(|m| m * 10f64.powi(d)))
        .filter(|v| (y0..=y1).contains(v))
        .collect();

    let mut out = String::new();
    {
        let root = SVGBackend::with_string(&mut out, (900, 600)).into_drawing_area();
        root.fill(&WHITE).map_err(plot_error)?;
        let mut chart = ChartBuilder::on(&root)
            .caption(
                "Exhaustive search: one control step against the valve's size",
                ("sans-serif", 18),
            )
            .margin(12)
            .margin_right(30)
            .x_label_area_size(48)
            .y_label_area_size(76)
            .build_cartesian_2d(
                (x0..x1).log_scale().with_key_points(x_ticks),
                (y0..y1).log_scale().with_key_points(y_ticks),
            )
            .map_err(plot_error)?;
        chart
            .configure_mesh()
            .x_desc("four-way openings (log scale)")
            .y_desc("time per control step (us, median, log scale)")
            .label_style(("sans-serif", 13))
            .axis_desc_style(("sans-serif", 14))
            .light_line_style(RGBColor(238, 238, 238))
            .bold_line_style(RGBColor(215, 215, 215))
            .x_label_formatter(&|v| openings_text(*v))
            .y_label_formatter(&|v| tick(*v))
            .draw()
            .map_err(plot_error)?;

        chart
            .draw_series(DashedLineSeries::new(
                [(x0, SAMPLE_TIME_US), (x1, SAMPLE_TIME_US)],
                7,
                5,
                GREY.stroke_width(1),
            ))
            .map_err(plot_error)?
            .label("sample time Ts = 4 ms")
            .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], GREY));
        for (name, pick, color, text_dy) in [
            (
                "exhaustive search",
                (|r: &Row| r.search.us) as fn(&Row) -> f64,
                SEARCH_COLOR,
                8,
            ),
            ("brute force", |r: &Row| r.brute_force.us, BRUTE_COLOR, -22),
        ] {
            let binary: Vec<(f64, f64)> = rows
                .iter()
                .filter(|r| r.case.starts_with("binary_"))
                .map(|r| (r.openings, pick(r)))
                .collect();
            chart
                .draw_series(LineSeries::new(binary.clone(), color.stroke_width(2)))
                .map_err(plot_error)?
                .label(format!("{name}, binary 4 x b valves (joined)"))
                .legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 20, y)], color.stroke_width(2))
                });
            chart
                .draw_series(binary.iter().map(|&p| Circle::new(p, 4, color.filled())))
                .map_err(plot_error)?;
            let others: Vec<(f64, f64)> = rows
                .iter()
                .filter(|r| !r.case.starts_with("binary_"))
                .map(|r| (r.openings, pick(r)))
                .collect();
            if !others.is_empty() {
                chart
                    .draw_series(
                        others
                            .iter()
                            .map(|&p| TriangleMarker::new(p, 6, color.filled())),
                    )
                    .map_err(plot_error)?
                    .label(format!("{name}, the paper's 4 x 16 equal valves"))
                    .legend(move |(x, y)| TriangleMarker::new((x + 10, y), 6, color.filled()));
            }
            chart
                .draw_series(rows.iter().map(|r| {
                    EmptyElement::at((r.openings, pick(r)))
                        + Text::new(
                            format!("{} {} us", r.case, us(pick(r))),
                            (6, text_dy),
                            ("sans-serif", 11).into_font().color(&color),
                        )
                }))
                .map_err(plot_error)?;
        }
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.85))
            .border_style(RGBColor(190, 190, 190))
            .label_font(("sans-serif", 13))
            .position(SeriesLabelPosition::UpperLeft)
            .draw()
            .map_err(plot_error)?;
        root.present().map_err(plot_error)?;
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The shape of criterion 0.5's `estimates.json` (trimmed to two estimates).
    const SAMPLE: &str = r#"{"mean":{"confidence_interval":{"confidence_level":0.95,
        "lower_bound":51000.0,"upper_bound":53000.0},"point_estimate":52000.0,
        "standard_error":500.0},"median":{"confidence_interval":{"confidence_level":0.95,
        "lower_bound":49500.5,"upper_bound":50800.0},"point_estimate":50123.0,
        "standard_error":300.0}}"#;

    #[test]
    fn parses_criterion_estimates() {
        let m = parse_estimates(SAMPLE, "x").unwrap();
        assert_eq!(
            m,
            Median {
                us: 50.123,
                lower_us: 49.5005,
                upper_us: 50.8
            }
        );
        let e = parse_estimates(r#"{"mean":{}}"#, "e.json").unwrap_err();
        assert!(format!("{e:#}").contains("`e.json` has no `median.point_estimate`"));
        let e = parse_estimates("nope", "e.json").unwrap_err();
        assert!(format!("{e:#}").contains("`e.json` is not JSON"));
    }

    #[test]
    fn names_the_missing_file_and_the_command() {
        let dir = std::env::temp_dir().join(format!("dh-perf-plot-{}", std::process::id()));
        let e = collect(&dir).unwrap_err().to_string();
        assert!(
            e.contains("exhaustive_scaling/binary_4x3/new/estimates.json"),
            "{e}"
        );
        assert!(
            e.contains("cargo bench -p dh --bench exhaustive_scaling"),
            "{e}"
        );
    }

    #[test]
    fn draws_every_case() {
        let dir = std::env::temp_dir().join(format!("dh-perf-plot-ok-{}", std::process::id()));
        for group in [SEARCH_GROUP, BRUTE_FORCE_GROUP] {
            for case in DEFAULT_CASES.iter().chain(&LARGE_CASES[..1]) {
                let p = estimates_path(&dir, group, case);
                std::fs::create_dir_all(p.parent().unwrap()).unwrap();
                std::fs::write(p, SAMPLE).unwrap();
            }
        }
        let rows = collect(&dir).unwrap();
        std::fs::remove_dir_all(&dir).unwrap();
        let names: Vec<&str> = rows.iter().map(|r| r.case.as_str()).collect();
        assert_eq!(
            names,
            [
                "binary_4x3",
                "binary_4x4",
                "equal_4x16",
                "binary_4x5",
                "binary_4x6",
                "binary_4x7"
            ]
        );
        assert_eq!(rows[2].openings, 83521.0);
        let t = table(&rows, "load 1.0");
        assert!(
            t.contains("| `binary_4x5` | 2^20 = 1048576 | 50.1 [49.5, 50.8] |"),
            "{t}"
        );
        assert!(t.ends_with("load 1.0\n"));
        let s = svg(&rows).unwrap();
        assert!(s.contains("binary_4x7 50.1 us") && s.contains("equal_4x16"));
        assert!(s.contains("2^24") && s.contains("time per control step"));
    }

    #[test]
    fn openings_of_the_cases() {
        assert_eq!(openings("binary_4x8"), Some(4294967296.0));
        assert_eq!(openings("equal_4x16"), Some(83521.0));
        assert_eq!(openings("binary_4x"), None);
        assert_eq!(openings("other"), None);
        assert_eq!(us(0.61234), "0.612");
        assert_eq!(us(1250.4), "1250");
        assert_eq!(openings_text(65536.0), "2^16");
        assert_eq!(tick(50.0), "50");
        assert_eq!(tick(0.5), "0.5");
    }
}
