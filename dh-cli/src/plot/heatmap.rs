//! Heat maps: one coloured cell per pair of categories, with a colour bar.

use plotters::coord::Shift;
use plotters::prelude::*;

use super::axes::{category_label, plot_error};
use super::tick_label;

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
}
