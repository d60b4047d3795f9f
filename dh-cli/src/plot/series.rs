//! What a chart draws: series, their colours and styles, and helpers that make them.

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
    /// units); for charts over [`Panel::categories`](super::Panel::categories).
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
/// `unlabelled`. Points that share an `order` ([`has_ties`]: the Monte Carlo samples of one
/// grid value, or a value given twice) are marked but not joined to each other, which
/// would draw a zig-zag in the order of the runs: the line joins their median instead
/// (the median x and the median y of the points at that `order`).
pub fn marked_lines(groups: Vec<LabelledPoints>, unlabelled: &str, width: u32) -> Vec<Series> {
    groups
        .into_iter()
        .take(COLORS.len())
        .enumerate()
        .flat_map(|(i, (l, mut pts))| {
            pts.sort_by(|a, b| a.0.total_cmp(&b.0));
            let xy: Vec<(f64, f64)> = pts.iter().map(|&(_, x, y)| (x, y)).collect();
            let line: Vec<(f64, f64)> = pts
                .chunk_by(|a, b| a.0 == b.0)
                .filter_map(|at| match at {
                    [(_, x, y)] => Some((*x, *y)),
                    _ => Some((
                        median(at.iter().map(|p| p.1))?,
                        median(at.iter().map(|p| p.2))?,
                    )),
                })
                .collect();
            let label = if l.is_empty() {
                unlabelled.to_owned()
            } else {
                l
            };
            [
                Series::line(label, line, i).width(width),
                Series::line("", xy, i).points().width(0),
            ]
        })
        .collect()
}

/// The median of the finite values of `values`; `None` if there is none.
fn median(values: impl Iterator<Item = f64>) -> Option<f64> {
    let mut v: Vec<f64> = values.filter(|x| x.is_finite()).collect();
    v.sort_by(f64::total_cmp);
    crate::stats::quantile(&v, 0.5)
}

/// Whether a group of `groups` (as [`marked_lines`] takes them) has two points at the same
/// `order`, which [`marked_lines`] joins by their median.
pub fn has_ties(groups: &[LabelledPoints]) -> bool {
    groups.iter().any(|(_, pts)| {
        let mut order: Vec<f64> = pts.iter().map(|p| p.0).collect();
        order.sort_by(f64::total_cmp);
        order.windows(2).any(|w| w[0] == w[1])
    })
}

/// At most `max` of `groups` (each `(label, points (order, x, y))`), chosen so that the
/// extremes stay: the groups ranked by their highest finite y, then `max` ranks evenly
/// spaced from the highest to the lowest (both always kept). The kept groups stay in their
/// order; also returns the labels of those left out, in their order.
pub fn keep_extremes(
    groups: Vec<LabelledPoints>,
    max: usize,
) -> (Vec<LabelledPoints>, Vec<String>) {
    let n = groups.len();
    if n <= max {
        return (groups, Vec::new());
    }
    let peak = |g: &LabelledPoints| {
        (g.1.iter().map(|p| p.2))
            .filter(|y| y.is_finite())
            .fold(f64::NEG_INFINITY, f64::max)
    };
    let mut ranked: Vec<usize> = (0..n).collect();
    // Highest first; ties in the groups' order.
    ranked.sort_by(|&a, &b| {
        peak(&groups[b])
            .total_cmp(&peak(&groups[a]))
            .then(a.cmp(&b))
    });
    let mut keep = vec![false; n];
    for i in 0..max {
        let rank = if max == 1 {
            0
        } else {
            (i * (n - 1) + (max - 1) / 2) / (max - 1)
        };
        keep[ranked[rank]] = true;
    }
    let (mut kept, mut left) = (Vec::with_capacity(max), Vec::new());
    for (g, k) in groups.into_iter().zip(keep) {
        if k {
            kept.push(g);
        } else {
            left.push(g.0);
        }
    }
    (kept, left)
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn points_at_one_order_are_joined_by_their_median() {
        // Three samples at order 1 (in run order, not by x), one at order 2.
        let tied = vec![(
            "a".to_owned(),
            vec![
                (2.0, 5.0, 5.0),
                (1.0, 30.0, 1.0),
                (1.0, 10.0, 3.0),
                (1.0, 20.0, 2.0),
            ],
        )];
        assert!(has_ties(&tied));
        let s = marked_lines(tied, "", 2);
        assert_eq!(s[0].points, vec![(20.0, 2.0), (5.0, 5.0)]);
        assert_eq!(s[1].points.len(), 4);
        // Without ties: the points, in order, as before.
        let plain = vec![("b".to_owned(), vec![(2.0, 1.0, 1.0), (1.0, 3.0, 4.0)])];
        assert!(!has_ties(&plain));
        let s = marked_lines(plain, "", 2);
        assert_eq!(s[0].points, vec![(3.0, 4.0), (1.0, 1.0)]);
        assert_eq!(s[1].points, s[0].points);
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
