//! SVG line charts (plotters' SVG backend).
//!
//! Text is written as SVG `<text>` elements with a generic `sans-serif` family and laid out
//! by plotters' built-in estimate (no `ttf` feature), so rendering a chart needs no fonts
//! on the machine that makes it; the viewer (a browser) draws the text.

use plotters::coord::ranged1d::{AsRangedCoord, Ranged, ValueFormatter};
use plotters::coord::Shift;
use plotters::prelude::*;

/// Line colours, in order (matplotlib's tab10).
pub const COLORS: [RGBColor; 8] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(127, 127, 127),
];

/// Grey for reference lines.
pub const GREY: RGBColor = RGBColor(110, 110, 110);

/// How a series is drawn.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Style {
    /// A solid line.
    Solid,
    /// A dashed line.
    Dashed,
    /// Markers only.
    Points,
    /// Vertical bars from 0 to each point's y, centred on its x, `bar_width` wide (in x
    /// units); for charts over [`Panel::categories`].
    Bars {
        /// Bar width in x units (a category is 1 wide).
        bar_width: f64,
    },
}

/// One line of a panel.
#[derive(Debug, Clone)]
pub struct Series {
    /// Legend text; empty: not in the legend.
    pub label: String,
    /// The points (x, y); non-finite points are skipped.
    pub points: Vec<(f64, f64)>,
    /// Colour.
    pub color: RGBColor,
    /// Line style.
    pub style: Style,
    /// Line width (px).
    pub width: u32,
}

impl Series {
    /// A solid line of width 2 in colour `i` of [`COLORS`].
    pub fn line(label: impl Into<String>, points: Vec<(f64, f64)>, i: usize) -> Self {
        Self {
            label: label.into(),
            points,
            color: COLORS[i % COLORS.len()],
            style: Style::Solid,
            width: 2,
        }
    }

    /// The same series dashed.
    pub fn dashed(mut self) -> Self {
        self.style = Style::Dashed;
        self
    }

    /// The same series as markers.
    pub fn points(mut self) -> Self {
        self.style = Style::Points;
        self
    }

    /// The same series as bars `bar_width` wide (x units), filled.
    pub fn bars(mut self, bar_width: f64) -> Self {
        self.style = Style::Bars { bar_width };
        self
    }

    /// The same series with width `w`.
    pub fn width(mut self, w: u32) -> Self {
        self.width = w;
        self
    }

    /// The same series in colour `c`.
    pub fn color(mut self, c: RGBColor) -> Self {
        self.color = c;
        self
    }
}

/// Points grouped by their label, the groups in the order of their first point.
pub fn group_by_label<P>(points: impl IntoIterator<Item = (String, P)>) -> Vec<(String, Vec<P>)> {
    let mut groups: Vec<(String, Vec<P>)> = Vec::new();
    for (label, p) in points {
        match groups.iter_mut().find(|(g, _)| *g == label) {
            Some((_, pts)) => pts.push(p),
            None => groups.push((label, vec![p])),
        }
    }
    groups
}

/// A group of points of [`marked_lines`]: its label and its points `(order, x, y)`.
pub type LabelledPoints = (String, Vec<(f64, f64, f64)>);

/// One line `width` px wide per group, its points marked, for the first groups that have
/// a colour of [`COLORS`] each: a group is `(label, points)`, each point `(order, x, y)`
/// drawn at (x, y), joined in increasing `order`; a group with an empty label is called
/// `unlabelled`.
pub fn marked_lines(groups: Vec<LabelledPoints>, unlabelled: &str, width: u32) -> Vec<Series> {
    groups
        .into_iter()
        .take(COLORS.len())
        .enumerate()
        .flat_map(|(i, (l, mut pts))| {
            pts.sort_by(|a, b| a.0.total_cmp(&b.0));
            let xy: Vec<(f64, f64)> = pts.iter().map(|&(_, x, y)| (x, y)).collect();
            let label = if l.is_empty() {
                unlabelled.to_owned()
            } else {
                l
            };
            [
                Series::line(label, xy.clone(), i).width(width),
                Series::line("", xy, i).points().width(0),
            ]
        })
        .collect()
}

/// One chart: axes, labels and series.
#[derive(Debug, Clone, Default)]
pub struct Panel {
    /// Caption above the chart.
    pub title: String,
    /// X axis label (with unit).
    pub x_label: String,
    /// Y axis label (with unit).
    pub y_label: String,
    /// The series, drawn in order.
    pub series: Vec<Series>,
    /// Logarithmic x axis.
    pub log_x: bool,
    /// Logarithmic y axis.
    pub log_y: bool,
    /// Fixed y range; default: the data's, padded.
    pub y_range: Option<(f64, f64)>,
    /// Fixed x range; default: the data's.
    pub x_range: Option<(f64, f64)>,
    /// Where the legend goes.
    pub legend: Legend,
    /// Names of categories on the x axis: when not empty, category `i` sits at x = `i`,
    /// the axis spans -0.5 ... n - 0.5 and its ticks are the names (a bar chart).
    pub categories: Vec<String>,
}

/// Where a panel's legend goes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Legend {
    /// Upper right corner.
    #[default]
    UpperRight,
    /// Lower left corner.
    LowerLeft,
    /// Lower right corner.
    LowerRight,
    /// Upper left corner.
    UpperLeft,
}

/// A figure: panels stacked vertically.
#[derive(Debug, Clone)]
pub struct Figure {
    /// Width (px).
    pub width: u32,
    /// Height of each panel (px).
    pub panel_height: u32,
    /// The panels.
    pub panels: Vec<Panel>,
}

impl Figure {
    /// A figure of one panel, 900 x 420 px.
    pub fn single(panel: Panel) -> Self {
        Self {
            width: 900,
            panel_height: 420,
            panels: vec![panel],
        }
    }

    /// A figure of several panels, 900 px wide, `panel_height` each.
    pub fn stacked(panels: Vec<Panel>, panel_height: u32) -> Self {
        Self {
            width: 900,
            panel_height,
            panels,
        }
    }

    /// Renders the figure as an SVG document.
    pub fn to_svg(&self) -> anyhow::Result<String> {
        let mut svg = String::new();
        {
            let height = self.panel_height * self.panels.len().max(1) as u32;
            let root = SVGBackend::with_string(&mut svg, (self.width, height)).into_drawing_area();
            root.fill(&WHITE).map_err(plot_error)?;
            let areas = root.split_evenly((self.panels.len().max(1), 1));
            for (area, panel) in areas.iter().zip(&self.panels) {
                draw_panel(area, panel)?;
            }
            root.present().map_err(plot_error)?;
        }
        Ok(svg)
    }
}

fn plot_error<E: std::fmt::Display>(e: E) -> anyhow::Error {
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

fn draw_panel(area: &DrawingArea<SVGBackend<'_>, Shift>, p: &Panel) -> anyhow::Result<()> {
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
    if any_label {
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.85))
            .border_style(RGBColor(190, 190, 190))
            .label_font(("sans-serif", 13))
            .position(match p.legend {
                Legend::UpperRight => SeriesLabelPosition::UpperRight,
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
fn category_label(categories: &[String], v: f64) -> String {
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

/// Reduces `points` (sorted by x) to at most about `max` points, keeping each bucket's
/// minimum and maximum so that peaks survive.
pub fn decimate(points: &[(f64, f64)], max: usize) -> Vec<(f64, f64)> {
    if points.len() <= max || max < 4 {
        return points.to_vec();
    }
    let buckets = max / 2;
    let per = points.len().div_ceil(buckets);
    let mut out = Vec::with_capacity(buckets * 2 + 1);
    for chunk in points.chunks(per) {
        let (mut lo, mut hi) = (0, 0);
        for (i, q) in chunk.iter().enumerate() {
            if q.1 < chunk[lo].1 {
                lo = i;
            }
            if q.1 > chunk[hi].1 {
                hi = i;
            }
        }
        let (a, b) = (lo.min(hi), lo.max(hi));
        out.push(chunk[a]);
        if b != a {
            out.push(chunk[b]);
        }
    }
    if let (Some(last), Some(kept)) = (points.last(), out.last()) {
        if kept != last {
            out.push(*last);
        }
    }
    out
}

/// Removes the XML prolog so that the SVG can be inlined in HTML.
pub fn inline_svg(svg: &str) -> &str {
    match svg.find("<svg") {
        Some(i) => &svg[i..],
        None => svg,
    }
}

/// A heat map: one coloured cell per pair of categories (x, y), with a colour bar.
#[derive(Debug, Clone, Default)]
pub struct HeatMap {
    /// Caption above the chart.
    pub title: String,
    /// X axis label.
    pub x_label: String,
    /// Y axis label.
    pub y_label: String,
    /// Label of the colour bar (the value, with unit).
    pub value_label: String,
    /// Names of the columns, left to right.
    pub x_categories: Vec<String>,
    /// Names of the rows, bottom to top.
    pub y_categories: Vec<String>,
    /// The values, `cells[x][y]`; `None` (or a non-finite value) is drawn as a grey cell
    /// marked `-` (a failed run, or a metric the run does not have).
    pub cells: Vec<Vec<Option<f64>>>,
}

/// Cells of at most this many are labelled with their value.
const LABELLED_CELLS: usize = 400;

/// The viridis colour map (matplotlib's) at `t` in [0, 1], linear between five stops.
pub fn viridis(t: f64) -> RGBColor {
    const STOPS: [(f64, f64, f64); 5] = [
        (68.0, 1.0, 84.0),
        (59.0, 82.0, 139.0),
        (33.0, 145.0, 140.0),
        (94.0, 201.0, 98.0),
        (253.0, 231.0, 37.0),
    ];
    let t = if t.is_finite() {
        t.clamp(0.0, 1.0)
    } else {
        0.0
    };
    let x = t * (STOPS.len() - 1) as f64;
    let i = (x.floor() as usize).min(STOPS.len() - 2);
    let f = x - i as f64;
    let (a, b) = (STOPS[i], STOPS[i + 1]);
    let mix = |p: f64, q: f64| (p + (q - p) * f).round() as u8;
    RGBColor(mix(a.0, b.0), mix(a.1, b.1), mix(a.2, b.2))
}

impl HeatMap {
    /// The range of the finite values (a span of 1 around a single value).
    fn range(&self) -> (f64, f64) {
        let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
        for v in self.cells.iter().flatten().flatten() {
            if v.is_finite() {
                lo = lo.min(*v);
                hi = hi.max(*v);
            }
        }
        if !lo.is_finite() {
            (0.0, 1.0)
        } else if hi - lo <= 1e-12 * hi.abs().max(lo.abs()).max(1e-300) {
            (
                lo - 0.5 * lo.abs().max(1e-12),
                hi + 0.5 * hi.abs().max(1e-12),
            )
        } else {
            (lo, hi)
        }
    }

    /// Renders the heat map, 900 x 520 px, as an SVG document.
    pub fn to_svg(&self) -> anyhow::Result<String> {
        let mut svg = String::new();
        {
            let root = SVGBackend::with_string(&mut svg, (900, 520)).into_drawing_area();
            root.fill(&WHITE).map_err(plot_error)?;
            let (main, bar) = root.split_horizontally(780);
            self.draw_cells(&main)?;
            self.draw_bar(&bar)?;
            root.present().map_err(plot_error)?;
        }
        Ok(svg)
    }

    fn draw_cells(&self, area: &DrawingArea<SVGBackend<'_>, Shift>) -> anyhow::Result<()> {
        let (nx, ny) = (self.x_categories.len(), self.y_categories.len());
        let (lo, hi) = self.range();
        let mut chart = ChartBuilder::on(area)
            .caption(&self.title, ("sans-serif", 17))
            .margin(10)
            .x_label_area_size(42)
            .y_label_area_size(90)
            .build_cartesian_2d(-0.5..nx as f64 - 0.5, -0.5..ny as f64 - 0.5)
            .map_err(plot_error)?;
        chart
            .configure_mesh()
            .disable_mesh()
            .x_desc(self.x_label.as_str())
            .y_desc(self.y_label.as_str())
            .label_style(("sans-serif", 13))
            .axis_desc_style(("sans-serif", 14))
            .x_labels(2 * nx + 2)
            .y_labels(2 * ny + 2)
            .x_label_formatter(&|v: &f64| category_label(&self.x_categories, *v))
            .y_label_formatter(&|v: &f64| category_label(&self.y_categories, *v))
            .draw()
            .map_err(plot_error)?;
        let value = |i: usize, j: usize| {
            self.cells
                .get(i)
                .and_then(|c| c.get(j))
                .copied()
                .flatten()
                .filter(|v| v.is_finite())
        };
        let cells = (0..nx).flat_map(|i| (0..ny).map(move |j| (i, j)));
        chart
            .draw_series(cells.clone().map(|(i, j)| {
                let color = match value(i, j) {
                    Some(v) => viridis((v - lo) / (hi - lo)),
                    None => RGBColor(225, 225, 225),
                };
                let (x, y) = (i as f64, j as f64);
                Rectangle::new([(x - 0.5, y - 0.5), (x + 0.5, y + 0.5)], color.filled())
            }))
            .map_err(plot_error)?;
        if nx * ny <= LABELLED_CELLS {
            chart
                .draw_series(cells.map(|(i, j)| {
                    let (text, color) = match value(i, j) {
                        Some(v) => {
                            let dark = (v - lo) / (hi - lo) < 0.6;
                            (crate::ui::sig(v, 3), if dark { &WHITE } else { &BLACK })
                        }
                        None => ("-".to_owned(), &BLACK),
                    };
                    let style = TextStyle::from(("sans-serif", 12).into_font())
                        .color(color)
                        .pos(plotters::style::text_anchor::Pos::new(
                            plotters::style::text_anchor::HPos::Center,
                            plotters::style::text_anchor::VPos::Center,
                        ));
                    Text::new(text, (i as f64, j as f64), style)
                }))
                .map_err(plot_error)?;
        }
        Ok(())
    }

    fn draw_bar(&self, area: &DrawingArea<SVGBackend<'_>, Shift>) -> anyhow::Result<()> {
        let (lo, hi) = self.range();
        let mut chart = ChartBuilder::on(area)
            .margin_top(40)
            .margin_bottom(52)
            .margin_right(10)
            .y_label_area_size(0)
            .right_y_label_area_size(60)
            .build_cartesian_2d(0.0..1.0, lo..hi)
            .map_err(plot_error)?
            .set_secondary_coord(0.0..1.0, lo..hi);
        chart
            .configure_secondary_axes()
            .y_desc(self.value_label.as_str())
            .label_style(("sans-serif", 12))
            .axis_desc_style(("sans-serif", 13))
            .y_labels(7)
            .y_label_formatter(&|v: &f64| tick_label(*v))
            .draw()
            .map_err(plot_error)?;
        const STEPS: usize = 64;
        let step = (hi - lo) / STEPS as f64;
        chart
            .draw_series((0..STEPS).map(|k| {
                let y = lo + k as f64 * step;
                let t = (k as f64 + 0.5) / STEPS as f64;
                Rectangle::new([(0.0, y), (1.0, y + step)], viridis(t).filled())
            }))
            .map_err(plot_error)?;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn renders_text_without_fonts() {
        let p = Panel {
            title: "Position".into(),
            x_label: "time (s)".into(),
            y_label: "x (mm)".into(),
            series: vec![
                Series::line(
                    "x",
                    (0..100).map(|i| (i as f64, (i as f64).sin())).collect(),
                    0,
                ),
                Series::line("ref", vec![(0.0, 0.0), (99.0, 0.5)], 1).dashed(),
                Series::line("mark", vec![(50.0, 0.2)], 2).points(),
            ],
            ..Panel::default()
        };
        let svg = Figure::single(p.clone()).to_svg().unwrap();
        assert!(svg.contains("<svg") && svg.contains("Position") && svg.contains("time (s)"));
        let log = Panel {
            log_x: true,
            log_y: true,
            series: vec![Series::line("g", vec![(1.0, 1.0), (100.0, 0.01)], 0)],
            ..p
        };
        let svg = Figure::stacked(vec![log.clone(), log], 300)
            .to_svg()
            .unwrap();
        assert!(svg.contains("polyline") || svg.contains("path"));
        assert!(inline_svg(&svg).starts_with("<svg"));
        // Empty and degenerate data still render.
        Figure::single(Panel::default()).to_svg().unwrap();
        Figure::single(Panel {
            series: vec![Series::line("c", vec![(0.0, 1.0), (1.0, 1.0)], 0)],
            ..Panel::default()
        })
        .to_svg()
        .unwrap();
    }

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
    fn heat_maps_mark_missing_cells() {
        let h = HeatMap {
            title: "t".into(),
            x_label: "plant.mass".into(),
            y_label: "n".into(),
            value_label: "e (mm)".into(),
            x_categories: vec!["250".into(), "500".into()],
            y_categories: vec!["a".into(), "b".into(), "c".into()],
            cells: vec![
                vec![Some(0.5), None, Some(f64::NAN)],
                vec![Some(0.7), Some(0.9), Some(0.6)],
            ],
        };
        let svg = h.to_svg().unwrap();
        // The text of every <text> element.
        let texts: Vec<&str> = svg
            .split("<text")
            .skip(1)
            .filter_map(|t| Some(t[t.find('>')? + 1..t.find("</text>")?].trim()))
            .collect();
        for t in ["plant.mass", "500", "c", "e (mm)", "0.900", "0.500", "-"] {
            assert!(texts.contains(&t), "`{t}` in {texts:?}");
        }
        assert_eq!(
            texts.iter().filter(|t| **t == "-").count(),
            2,
            "two missing cells"
        );
        assert_eq!(h.range(), (0.5, 0.9));
        // One value only: still a range, and it renders.
        let one = HeatMap {
            cells: vec![vec![Some(2.0)]],
            x_categories: vec!["x".into()],
            y_categories: vec!["y".into()],
            ..HeatMap::default()
        };
        let (lo, hi) = one.range();
        assert!(lo < 2.0 && hi > 2.0);
        one.to_svg().unwrap();
        assert_eq!(viridis(0.0), RGBColor(68, 1, 84));
        assert_eq!(viridis(1.0), RGBColor(253, 231, 37));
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

    #[test]
    fn decimation_keeps_peaks() {
        let pts: Vec<(f64, f64)> = (0..10_000)
            .map(|i| (i as f64, if i == 5_001 { 9.0 } else { 0.0 }))
            .collect();
        let d = decimate(&pts, 500);
        assert!(d.len() <= 502);
        assert!(d.iter().any(|q| q.1 == 9.0));
        assert_eq!(d.last(), pts.last());
    }
}
