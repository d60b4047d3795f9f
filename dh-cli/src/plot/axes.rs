//! Drawing one panel: the axes' ranges, the ticks of log and category axes, the series.

use plotters::coord::ranged1d::{AsRangedCoord, Ranged, ValueFormatter};
use plotters::coord::Shift;
use plotters::prelude::*;

use super::{Legend, Panel, Style, LEGEND_WIDTH};

pub(super) fn plot_error<E: std::fmt::Display>(e: E) -> anyhow::Error {
    anyhow::anyhow!("cannot draw the plot: {e}")
}

/// The range of the finite (and, for a log axis, positive) values, padded.
fn data_range(values: impl Iterator<Item = f64>, log: bool, pad: bool) -> (f64, f64) {
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for v in values.filter(|v| v.is_finite() && (!log || *v > 0.0)) {
        lo = lo.min(v);
        hi = hi.max(v);
    }
    if !lo.is_finite() {
        return if log { (1.0, 10.0) } else { (0.0, 1.0) };
    }
    if log {
        let (a, b) = (lo.log10(), hi.log10());
        let (a, b) = if b - a < 1e-9 {
            (a - 0.5, b + 0.5)
        } else {
            (a, b)
        };
        let p = if pad { 0.04 * (b - a) } else { 0.0 };
        (10f64.powf(a - p), 10f64.powf(b + p))
    } else {
        let span = hi - lo;
        let span = if span <= 1e-12 * hi.abs().max(lo.abs()).max(1e-300) {
            hi.abs().max(1.0) * 0.1
        } else {
            span
        };
        if span == hi - lo {
            let p = if pad { 0.05 * span } else { 0.0 };
            (lo - p, hi + p)
        } else {
            (lo - span, hi + span)
        }
    }
}

pub(super) fn draw_panel(
    area: &DrawingArea<SVGBackend<'_>, Shift>,
    p: &Panel,
) -> anyhow::Result<()> {
    if p.legend == Legend::Outside {
        let width = area.dim_in_pixel().0;
        let (plot, side) = area.split_horizontally(width.saturating_sub(LEGEND_WIDTH));
        draw_side_legend(&side, p)?;
        return draw_chart(&plot, p);
    }
    draw_chart(area, p)
}

/// A [`Legend::Outside`] legend in `side`: the panel's note, then one entry per labelled
/// series (its colour and style, its label).
fn draw_side_legend(side: &DrawingArea<SVGBackend<'_>, Shift>, p: &Panel) -> anyhow::Result<()> {
    let note = ("sans-serif", 12).into_font().color(&RGBColor(70, 70, 70));
    let text = ("sans-serif", 13).into_font();
    let mut y = 34;
    for line in &p.note {
        side.draw(&Text::new(line.as_str(), (4, y), note.clone()))
            .map_err(plot_error)?;
        y += 16;
    }
    if !p.note.is_empty() {
        y += 6;
    }
    for s in p.series.iter().filter(|s| !s.label.is_empty()) {
        let style = s.color.stroke_width(s.width.max(1));
        let mid = y + 7;
        match s.style {
            Style::Solid => side.draw(&PathElement::new(vec![(4, mid), (28, mid)], style)),
            Style::Dashed => side
                .draw(&PathElement::new(vec![(4, mid), (12, mid)], style))
                .and_then(|_| side.draw(&PathElement::new(vec![(18, mid), (28, mid)], style))),
            Style::Points => side.draw(&Circle::new((16, mid), 4, style.filled())),
            Style::Bars { .. } => side.draw(&Rectangle::new(
                [(6, mid - 5), (26, mid + 5)],
                s.color.filled(),
            )),
        }
        .map_err(plot_error)?;
        side.draw(&Text::new(s.label.as_str(), (34, y), text.clone()))
            .map_err(plot_error)?;
        y += 18;
    }
    Ok(())
}

fn draw_chart(area: &DrawingArea<SVGBackend<'_>, Shift>, p: &Panel) -> anyhow::Result<()> {
    let points = || p.series.iter().flat_map(|s| s.points.iter().copied());
    let bars = p
        .series
        .iter()
        .any(|s| matches!(s.style, Style::Bars { .. }));
    if !p.categories.is_empty() {
        let n = p.categories.len() as f64;
        let (y0, y1) = p.y_range.unwrap_or_else(|| bar_range(p, bars));
        return draw_in(area, p, -0.5..n - 0.5, y0..y1);
    }
    let (x0, x1) = p
        .x_range
        .unwrap_or_else(|| data_range(points().map(|q| q.0), p.log_x, false));
    let (y0, y1) = p.y_range.unwrap_or_else(|| {
        if bars && !p.log_y {
            bar_range(p, bars)
        } else {
            data_range(points().map(|q| q.1), p.log_y, true)
        }
    });
    let (xb, xl) = log_ticks(x0, x1);
    let (yb, yl) = log_ticks(y0, y1);
    let log_x = || {
        (x0..x1)
            .log_scale()
            .with_key_points(xb.clone())
            .with_light_points(xl.clone())
    };
    let log_y = || {
        (y0..y1)
            .log_scale()
            .with_key_points(yb.clone())
            .with_light_points(yl.clone())
    };
    match (p.log_x, p.log_y) {
        (false, false) => draw_in(area, p, x0..x1, y0..y1),
        (true, false) => draw_in(area, p, log_x(), y0..y1),
        (false, true) => draw_in(area, p, x0..x1, log_y()),
        (true, true) => draw_in(area, p, log_x(), log_y()),
    }
}

/// The y range of a panel with bars: the data's and 0, padded, starting at 0 when no value
/// is negative.
fn bar_range(p: &Panel, bars: bool) -> (f64, f64) {
    let ys = || p.series.iter().flat_map(|s| s.points.iter().map(|q| q.1));
    let with_zero = ys().chain(bars.then_some(0.0));
    let (lo, hi) = data_range(with_zero, false, true);
    let negative = ys().any(|y| y < 0.0);
    (if bars && !negative { lo.max(0.0) } else { lo }, hi)
}

/// Tick marks of a log axis from `lo` to `hi`: labelled ones (1, 2, 5 per decade, or only
/// the decades over a wide range) and grid-only ones (1 ... 9 per decade).
fn log_ticks(lo: f64, hi: f64) -> (Vec<f64>, Vec<f64>) {
    if !(lo > 0.0 && hi > lo && lo.is_finite() && hi.is_finite()) {
        return (Vec::new(), Vec::new());
    }
    let (d0, d1) = (lo.log10().floor() as i32, hi.log10().ceil() as i32);
    let wide = d1 - d0 > 3;
    let (mut bold, mut light) = (Vec::new(), Vec::new());
    for d in d0..=d1 {
        let base = 10f64.powi(d);
        for m in 1..10 {
            let v = m as f64 * base;
            if v < lo * (1.0 - 1e-9) || v > hi * (1.0 + 1e-9) {
                continue;
            }
            if m == 1 || (!wide && (m == 2 || m == 5)) {
                bold.push(v);
            } else {
                light.push(v);
            }
        }
    }
    (bold, light)
}

/// A tick label: the shortest plain text (no `-0`, no float noise such as `0.30000000000000004`).
pub fn tick_label(v: f64) -> String {
    // Ticks are generated by adding steps, so zero can arrive as -5.55e-17: every plotted
    // quantity is in units where 1e-12 is far below any resolution.
    if v.abs() < 1e-12 || !v.is_finite() {
        return if v.is_finite() {
            "0".to_owned()
        } else {
            format!("{v}")
        };
    }
    let a = v.abs();
    if !(1e-4..1e6).contains(&a) {
        let s = format!("{v:.2e}");
        let (m, e) = s.split_once('e').unwrap_or((&s, "0"));
        let m = m.trim_end_matches('0').trim_end_matches('.');
        return format!("{m}e{e}");
    }
    let mag = a.log10().floor() as i32;
    let decimals = (5 - mag).clamp(0, 9) as usize;
    let s = format!("{v:.decimals$}");
    let s = if s.contains('.') {
        s.trim_end_matches('0').trim_end_matches('.').to_owned()
    } else {
        s
    };
    if s == "-0" {
        "0".to_owned()
    } else {
        s
    }
}

fn draw_in<X, Y>(
    area: &DrawingArea<SVGBackend<'_>, Shift>,
    p: &Panel,
    x: X,
    y: Y,
) -> anyhow::Result<()>
where
    X: AsRangedCoord<Value = f64>,
    Y: AsRangedCoord<Value = f64>,
    X::CoordDescType: Ranged<ValueType = f64> + ValueFormatter<f64>,
    Y::CoordDescType: Ranged<ValueType = f64> + ValueFormatter<f64>,
{
    let mut chart = ChartBuilder::on(area)
        .caption(&p.title, ("sans-serif", 17))
        .margin(10)
        .margin_right(28)
        .x_label_area_size(42)
        .y_label_area_size(72)
        .build_cartesian_2d(x, y)
        .map_err(plot_error)?;
    chart
        .configure_mesh()
        .x_desc(p.x_label.as_str())
        .y_desc(p.y_label.as_str())
        .label_style(("sans-serif", 13))
        .axis_desc_style(("sans-serif", 14))
        .light_line_style(RGBColor(238, 238, 238))
        .bold_line_style(RGBColor(215, 215, 215))
        // Over categories: a tick step of at most 1 (plotters' steps are 1, 2 or 5 times a
        // power of ten, so every whole number gets a tick and its category's name).
        .x_labels(if p.categories.is_empty() {
            8
        } else {
            2 * p.categories.len() + 2
        })
        .y_labels(7)
        .x_label_formatter(&|v: &f64| category_label(&p.categories, *v))
        .y_label_formatter(&|v: &f64| tick_label(*v))
        .draw()
        .map_err(plot_error)?;
    let mut any_label = false;
    for s in &p.series {
        let style = ShapeStyle::from(&s.color).stroke_width(s.width);
        let pts = s
            .points
            .iter()
            .copied()
            .filter(|(a, b)| a.is_finite() && b.is_finite())
            .filter(|(a, b)| (!p.log_x || *a > 0.0) && (!p.log_y || *b > 0.0));
        let ann = match s.style {
            Style::Solid => chart
                .draw_series(LineSeries::new(pts, style))
                .map_err(plot_error)?,
            Style::Dashed => chart
                .draw_series(DashedLineSeries::new(pts, 7, 5, style))
                .map_err(plot_error)?,
            Style::Points => chart
                .draw_series(pts.map(|q| Circle::new(q, 3 + s.width, style.filled())))
                .map_err(plot_error)?,
            Style::Bars { bar_width } => {
                let fill = s.color.filled();
                let half = bar_width / 2.0;
                chart
                    .draw_series(
                        pts.map(|(x, y)| Rectangle::new([(x - half, 0.0), (x + half, y)], fill)),
                    )
                    .map_err(plot_error)?
            }
        };
        if !s.label.is_empty() {
            any_label = true;
            let style = s.color.stroke_width(s.width.max(1));
            let kind = s.style;
            ann.label(s.label.as_str())
                .legend(move |(x, y)| match kind {
                    Style::Solid => {
                        EmptyElement::at((x, y))
                            + PathElement::new(vec![(0, 0), (10, 0)], style)
                            + PathElement::new(vec![(10, 0), (20, 0)], style)
                    }
                    Style::Dashed => {
                        EmptyElement::at((x, y))
                            + PathElement::new(vec![(0, 0), (7, 0)], style)
                            + PathElement::new(vec![(12, 0), (20, 0)], style)
                    }
                    Style::Points => {
                        EmptyElement::at((x, y))
                            + PathElement::new(vec![(7, 0), (10, 0)], style)
                            + PathElement::new(vec![(10, 0), (13, 0)], style)
                    }
                    Style::Bars { .. } => {
                        let bold = style.stroke_width(8);
                        EmptyElement::at((x, y))
                            + PathElement::new(vec![(4, 0), (10, 0)], bold)
                            + PathElement::new(vec![(10, 0), (16, 0)], bold)
                    }
                });
        }
    }
    if any_label && p.legend != Legend::Outside {
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.85))
            .border_style(RGBColor(190, 190, 190))
            .label_font(("sans-serif", 13))
            .position(match p.legend {
                // `Outside` is drawn by `draw_side_legend`, never here.
                Legend::UpperRight | Legend::Outside => SeriesLabelPosition::UpperRight,
                Legend::UpperLeft => SeriesLabelPosition::UpperLeft,
                Legend::LowerLeft => SeriesLabelPosition::LowerLeft,
                Legend::LowerRight => SeriesLabelPosition::LowerRight,
            })
            .draw()
            .map_err(plot_error)?;
    }
    Ok(())
}

/// The label of an x tick: the category at `v` if there are categories, else the number.
pub(super) fn category_label(categories: &[String], v: f64) -> String {
    if categories.is_empty() {
        return tick_label(v);
    }
    let i = v.round();
    if (v - i).abs() < 1e-9 && i >= 0.0 {
        categories.get(i as usize).cloned().unwrap_or_default()
    } else {
        String::new()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::plot::{Figure, Series};

    #[test]
    fn bar_charts_over_categories() {
        let p = Panel {
            title: "step time".into(),
            y_label: "us".into(),
            series: vec![
                Series::line("median", vec![(-0.2, 3.0), (0.8, 5.0)], 0).bars(0.4),
                Series::line("max", vec![(0.2, 9.0), (1.2, 7.0)], 1).bars(0.4),
            ],
            categories: vec!["alpha-variant".into(), "beta-variant".into()],
            ..Panel::default()
        };
        let svg = Figure::single(p.clone()).to_svg().unwrap();
        assert!(svg.contains("alpha-variant") && svg.contains("beta-variant"));
        assert!(svg.contains("<rect"), "bars are rectangles");
        assert_eq!(bar_range(&p, true).0, 0.0);
        assert_eq!(category_label(&p.categories, 1.0), "beta-variant");
        assert_eq!(category_label(&p.categories, 0.5), "");
        assert_eq!(category_label(&[], 0.5), "0.5");
    }

    #[test]
    fn ticks() {
        assert_eq!(tick_label(0.30000000000000004), "0.3");
        assert_eq!(tick_label(-0.0), "0");
        assert_eq!(tick_label(-5.551115123125783e-17), "0");
        assert_eq!(tick_label(-1e-9), "-1e-9");
        assert_eq!(tick_label(100.0), "100");
        assert_eq!(tick_label(-50.0), "-50");
        assert_eq!(tick_label(0.0001), "0.0001");
        assert_eq!(tick_label(1e4), "10000");
        assert_eq!(tick_label(1.2e9), "1.2e9");
        let (b, l) = log_ticks(10.0, 600.0);
        assert_eq!(b, vec![10.0, 20.0, 50.0, 100.0, 200.0, 500.0]);
        assert!(l.contains(&300.0) && !l.contains(&700.0));
        let (b, _) = log_ticks(0.1, 1e4);
        assert_eq!(b.len(), 6);
    }
}
