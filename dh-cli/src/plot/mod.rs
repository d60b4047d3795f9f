//! SVG line charts (plotters' SVG backend).
//!
//! Text is written as SVG `<text>` elements with a generic `sans-serif` family and laid out
//! by plotters' built-in estimate (no `ttf` feature), so rendering a chart needs no fonts
//! on the machine that makes it; the viewer (a browser) draws the text.
//!
//! ## Where the code is
//!
//! | file | what |
//! |---|---|
//! | `plot/series.rs` | what a chart draws: [`Series`], colours, styles, decimation |
//! | `plot/figure.rs` | a chart ([`Panel`]) and a figure of panels ([`Figure`]) |
//! | `plot/axes.rs` | drawing a panel: ranges, log and category ticks, the series |
//! | `plot/heatmap.rs` | [`HeatMap`] and its colour map ([`viridis`]) |

mod axes;
mod figure;
mod heatmap;
mod series;

pub use axes::tick_label;
pub use figure::{inline_svg, Figure, Legend, Panel, LEGEND_WIDTH};
pub use heatmap::{viridis, HeatMap};
pub use series::{
    decimate, group_by_label, has_ties, keep_extremes, marked_lines, LabelledPoints, Series, Style,
    COLORS, GREY,
};
