//! Charts (panels) and figures of panels stacked vertically, rendered as SVG.

use plotters::prelude::*;

use super::axes::{draw_panel, plot_error};
use super::Series;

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
    /// Lines of text above the entries of a [`Legend::Outside`] legend (what the lines are,
    /// what was left out); not drawn with the other placements.
    pub note: Vec<String>,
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
    /// Right of the plot area, outside it ([`LEGEND_WIDTH`] px of the panel's width), so
    /// that it covers no data; with the panel's [`note`](Panel::note) above its entries.
    Outside,
}

/// The width (px) of a [`Legend::Outside`] legend, taken from the panel's width.
pub const LEGEND_WIDTH: u32 = 330;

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

/// Removes the XML prolog so that the SVG can be inlined in HTML.
pub fn inline_svg(svg: &str) -> &str {
    match svg.find("<svg") {
        Some(i) => &svg[i..],
        None => svg,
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
}
