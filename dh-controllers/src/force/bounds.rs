//! Lower bounds for the pair search of eq 8, used to rule out rows and columns of the
//! exhaustive search before their predictions or pair costs are computed exactly.
//!
//! Eq 8 for the pair (A candidate `a`, B candidate `b`) is `|d_a + f_b| + c_a + c_b` with
//! `d_a = F_ref - p_hatA A_A`, `f_b = p_hatB A_B` and the weighted sizes `c`. With
//! `y_a = -d_a` the force term is the distance `|f_b - y_a|` between two points on a line.
//! When the predictions are only known to lie in intervals, `y_a` lies in an interval `Q_a`
//! and `f_b` in an interval `S_b`, and the least cost of row `a` over all columns is at
//! least `c_a + min_b (dist(Q_a, S_b) + c_b)`. [`least_pair_costs`] bounds that minimum for
//! every query interval at once, in about linear time, by bucketing the site intervals.

/// The most buckets [`least_pair_costs`] uses.
const BUCKETS: usize = 256;

/// The bucket key of a site measured by every query instead (see [`Buckets::build`]).
const WIDE: usize = usize::MAX;

/// Site widths are counted in this many steps of one bucket's width (the last step holds
/// every wider site) to choose which sites are too wide for the buckets.
const WIDTH_STEPS: usize = 64;

/// Up to this many sites [`least_pair_costs`] measures every site for every query, without
/// buckets.
const FEW_SITES: usize = 8;

/// The scratch of [`least_pair_costs`] for up to `n` sites, allocated once at its full
/// length (a clone keeps the length, where it would drop a spare capacity).
#[derive(Debug, Clone)]
pub(crate) struct Buckets {
    geometry: Geometry,
    /// The sites by bucket, each site's bucket ([`WIDE`] for a wide site) and the wide
    /// sites; their length is the most sites.
    order: Vec<usize>,
    key: Vec<usize>,
    wide: Vec<usize>,
    /// Per bucket, of which the first `buckets (+ 1)` are in use: where its sites start in
    /// `order`, a fill cursor, and the least of `c - s_hi` before it, of `c + s_lo` from it
    /// on and of `c` in it, with the site.
    start: Vec<usize>,
    fill: Vec<usize>,
    below: Vec<(f64, usize)>,
    above: Vec<(f64, usize)>,
    inside: Vec<(f64, usize)>,
}

/// The layout of the last [`Buckets::build`].
#[derive(Debug, Clone, Copy, Default)]
struct Geometry {
    lo: f64,
    scale: f64,
    buckets: usize,
    /// The widest site kept in the buckets.
    widest: f64,
    /// How many sites are too wide for the buckets (in `wide`), and their least cost.
    wide: usize,
    wide_cheapest: f64,
    /// Largest magnitude of a site's end plus largest site cost.
    magnitude: f64,
}

impl Buckets {
    pub(crate) fn new(n: usize) -> Self {
        Self {
            geometry: Geometry::default(),
            order: vec![0; n],
            key: vec![0; n],
            wide: vec![0; n],
            start: vec![0; BUCKETS + 1],
            fill: vec![0; BUCKETS + 1],
            below: vec![(f64::INFINITY, 0); BUCKETS + 1],
            above: vec![(f64::INFINITY, 0); BUCKETS + 1],
            inside: vec![(f64::INFINITY, 0); BUCKETS],
        }
    }
}

/// Relative margin of [`least_pair_costs`]: far above the rounding of the handful of
/// floating-point operations that separate it from the exact evaluation of eq 8.
const MARGIN: f64 = 1e-9;

/// The lesser of two (value, site) pairs, the first on ties; branch-free.
#[inline(always)]
fn least_of(a: (f64, usize), b: (f64, usize)) -> (f64, usize) {
    if b.0 < a.0 {
        b
    } else {
        a
    }
}

/// Intervals `[lo[i], hi[i]]` on the force line, each with a cost `cost[i] >= 0`.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Intervals<'a> {
    pub lo: &'a [f64],
    pub hi: &'a [f64],
    pub cost: &'a [f64],
}

/// The extent of some intervals: least lower end, greatest upper end, widest interval and
/// greatest cost.
#[derive(Debug, Clone, Copy)]
struct Extent {
    lo: f64,
    hi: f64,
    widest: f64,
    cost: f64,
}

impl Intervals<'_> {
    /// The extent of the intervals, if every value is finite, every interval in order and
    /// every cost >= 0 (`None` otherwise). One pass, without branches.
    fn extent(&self) -> Option<Extent> {
        let n = self.lo.len();
        if self.hi.len() != n || self.cost.len() != n {
            return None;
        }
        let (lo, hi, cost) = (&self.lo[..n], &self.hi[..n], &self.cost[..n]);
        let mut valid = true;
        let mut e = Extent {
            lo: f64::INFINITY,
            hi: f64::NEG_INFINITY,
            widest: 0.0,
            cost: 0.0,
        };
        for i in 0..n {
            let (l, h, c) = (lo[i], hi[i], cost[i]);
            // With l <= h, l > -inf and h < inf make both finite (and NaN fails every
            // comparison); is_finite and >= 0 check the cost.
            valid &= (l > f64::NEG_INFINITY)
                & (h < f64::INFINITY)
                & (l <= h)
                & c.is_finite()
                & (c >= 0.0);
            e.lo = if l < e.lo { l } else { e.lo };
            e.hi = if h > e.hi { h } else { e.hi };
            e.widest = if h - l > e.widest { h - l } else { e.widest };
            e.cost = if c > e.cost { c } else { e.cost };
        }
        valid.then_some(e)
    }
}

/// The bucket of `z` among `buckets` of `1 / scale` from `lo`: a monotone function of `z`,
/// 0 below `lo` (and for NaN), `buckets - 1` above the last.
#[inline(always)]
fn bucket_of(z: f64, lo: f64, scale: f64, buckets: usize) -> usize {
    // `as u32` saturates (and is cheaper than `as usize`); there are at most BUCKETS.
    (((z - lo) * scale) as u32 as usize).min(buckets - 1)
}

/// For every query interval `j` writes into `out[j]` a lower bound of
///
/// ```text
/// q.cost[j] + min_i (dist([q.lo[j], q.hi[j]], [s.lo[i], s.hi[i]]) + s.cost[i])
/// ```
///
/// over the site intervals `i`, lowered by a margin that covers the rounding both of this
/// bound and of the pair costs `|d + f| + (c_a + c_b)` it bounds, and into `arg[j]` the site
/// that gave it (a good partner for the query). Returns `false` (leaving the outputs
/// unspecified) when an input is not finite, an interval is reversed, a cost is negative or
/// there are no sites. Intervals of zero width are points.
///
/// The sites are sorted into equal buckets by their lower ends (at most `BUCKETS`; the
/// bucket of a point is a monotone function of it). With `W` the widest site, a query
/// `[lo, hi]` splits them into those in buckets before the bucket of `lo - W` (wholly below
/// the query), those in buckets after the bucket of `hi` (wholly above it) and the few in
/// between. The distance to any site is at least `lo - s_hi` and at least `s_lo - hi`, so
/// the first group costs at least `lo + min (c - s_hi)` and the second at least
/// `min (c + s_lo) - hi` (a prefix and a suffix minimum over the buckets, exact for sites
/// wholly below or above); the sites in between are measured exactly. The few sites much
/// wider than a bucket are left out of the buckets (so that `W` stays small) and measured
/// exactly by every query; with at most `FEW_SITES` sites every site is. The grouping only
/// decides how tight the bound is, never whether it holds; with the sites as points the
/// bound is the exact minimum less the margin. Queries whose bound is sure to exceed
/// `cutoff` get a cheaper (still valid) bound above it. `scratch` must have been made for
/// at least the number of sites (else `false`); nothing allocates.
pub(crate) fn least_pair_costs(
    s: Intervals<'_>,
    q: Intervals<'_>,
    cutoff: f64,
    scratch: &mut Buckets,
    out: &mut [f64],
    arg: &mut [usize],
) -> bool {
    if q.extent().is_none() || out.len() != q.lo.len() || arg.len() != q.lo.len() {
        return false;
    }
    if s.lo.len() <= FEW_SITES {
        // Few sites: every query measures every site, without buckets.
        let (Some(e), false) = (s.extent(), s.lo.is_empty()) else {
            return false;
        };
        let magnitude = e.hi.max(-e.lo) + e.cost + e.widest;
        let sites = 0..s.lo.len();
        for (j, (o, a)) in out.iter_mut().zip(arg.iter_mut()).enumerate() {
            let (ql, qh, qc) = (q.lo[j], q.hi[j], q.cost[j]);
            let (least, site) = nearest(s, sites.clone(), ql, qh, (f64::INFINITY, 0));
            *o = least + qc - MARGIN * (magnitude + ql.abs() + qh.abs() + qc);
            *a = site;
        }
        return true;
    }
    if !scratch.build(s) {
        return false;
    }
    for (j, (o, a)) in out.iter_mut().zip(arg.iter_mut()).enumerate() {
        (*o, *a) = scratch.bound(s, q.lo[j], q.hi[j], q.cost[j], cutoff);
    }
    true
}

/// The least `dist([ql, qh], site) + cost` over `sites` (indices into `s`) and `start`, with
/// its site (the first on ties, `start`'s if none is less).
#[inline(always)]
fn nearest(
    s: Intervals<'_>,
    sites: impl Iterator<Item = usize>,
    ql: f64,
    qh: f64,
    start: (f64, usize),
) -> (f64, usize) {
    let (mut least, mut site) = start;
    for i in sites {
        let gap = (s.lo[i] - qh).max(ql - s.hi[i]).max(0.0);
        let v = gap + s.cost[i];
        if v < least {
            (least, site) = (v, i);
        }
    }
    (least, site)
}

impl Buckets {
    /// Sorts the sites `s` into the buckets. Returns `false` when an input is not finite,
    /// an interval is reversed, a cost is negative, or there are no sites or more than this
    /// scratch was made for. Sites all at one point share one bucket.
    pub(crate) fn build(&mut self, s: Intervals<'_>) -> bool {
        let n = s.lo.len();
        let Some(Extent {
            lo,
            hi,
            widest: all_widest,
            cost: s_cost,
        }) = s.extent()
        else {
            return false;
        };
        // The largest magnitude of an end.
        let s_end = hi.max(-lo);
        // About two sites per bucket; one bucket (every site measured) for a few sites or
        // if they span no range.
        let mut buckets = (n / 2).next_power_of_two().clamp(8, BUCKETS);
        let width = (hi - lo) / buckets as f64;
        if n == 0 || !(width >= 0.0 && width.is_finite()) || self.order.len() < n {
            return false;
        }
        let scale = if width > 0.0 {
            1.0 / width
        } else {
            buckets = 1;
            0.0
        };
        // A query measures the sites of the buckets within the widest site of its ends, so
        // a few wide sites would make every query measure many. Sites wider than `steps`
        // bucket widths are measured by every query instead, with `steps` chosen to
        // minimise about 2 sites a bucket times (steps + 2) plus the wide sites.
        let step = |l: f64, h: f64| (((h - l) * scale) as u32 as usize).min(WIDTH_STEPS - 1);
        let mut counts = [0usize; WIDTH_STEPS];
        for (&l, &h) in s.lo.iter().zip(s.hi) {
            counts[step(l, h)] += 1;
        }
        let (mut least, mut steps, mut wider) = (usize::MAX, WIDTH_STEPS - 1, 0);
        for k in (0..WIDTH_STEPS).rev() {
            let work = 2 * (k + 2) + wider;
            if work < least {
                (least, steps) = (work, k);
            }
            wider += counts[k];
        }
        let none = (f64::INFINITY, 0usize);
        let Self {
            order,
            key,
            wide,
            start,
            fill,
            below,
            above,
            inside,
            ..
        } = self;
        let start = &mut start[..buckets + 1];
        let fill = &mut fill[..buckets + 1];
        let below = &mut below[..buckets + 1];
        let above = &mut above[..buckets + 1];
        let inside = &mut inside[..buckets];
        start.fill(0);
        below.fill(none);
        above.fill(none);
        inside.fill(none);
        // Counting sort of the sites by the bucket of their lower end.
        let key = &mut key[..n];
        let (mut n_wide, mut wide_cheapest, mut widest) = (0, f64::INFINITY, 0.0f64);
        for (i, (k, ((&l, &h), &c))) in key
            .iter_mut()
            .zip(s.lo.iter().zip(s.hi).zip(s.cost))
            .enumerate()
        {
            if step(l, h) > steps {
                *k = WIDE;
                wide[n_wide] = i;
                n_wide += 1;
                wide_cheapest = wide_cheapest.min(c);
            } else {
                *k = bucket_of(l, lo, scale, buckets);
                start[*k + 1] += 1;
                widest = widest.max(h - l);
            }
        }
        for k in 0..buckets {
            start[k + 1] += start[k];
        }
        fill.copy_from_slice(start);
        // Per bucket, with the site: least (c - s_hi) over the buckets before k
        // (`below[k]`), least (c + s_lo) over the buckets from k on (`above[k]`), least c
        // in bucket k (`inside[k]`).
        for (i, (((&l, &h), &c), &k)) in s.lo.iter().zip(s.hi).zip(s.cost).zip(&*key).enumerate() {
            if k == WIDE {
                continue;
            }
            order[fill[k]] = i;
            fill[k] += 1;
            below[k + 1] = least_of(below[k + 1], (c - h, i));
            above[k] = least_of(above[k], (c + l, i));
            inside[k] = least_of(inside[k], (c, i));
        }
        for k in 0..buckets {
            below[k + 1] = least_of(below[k + 1], below[k]);
        }
        for k in (0..buckets).rev() {
            above[k] = least_of(above[k], above[k + 1]);
        }
        self.geometry = Geometry {
            lo,
            scale,
            buckets,
            widest,
            wide: n_wide,
            wide_cheapest,
            magnitude: s_end + s_cost + all_widest,
        };
        true
    }

    /// The bound of one query `[ql, qh]` with cost `qc` against the sites of the last
    /// successful [`build`](Self::build) (the same `s`), and the site that gave it. When
    /// the cheap part of the bound (the measured sites counted at their least cost) already
    /// exceeds `cutoff`, the sites are not measured and that bound is returned. The query
    /// must be finite with `ql <= qh` and `qc >= 0`.
    #[inline]
    pub(crate) fn bound(
        &self,
        s: Intervals<'_>,
        ql: f64,
        qh: f64,
        qc: f64,
        cutoff: f64,
    ) -> (f64, usize) {
        let g = &self.geometry;
        let bucket = |z: f64| bucket_of(z, g.lo, g.scale, g.buckets);
        let margin = MARGIN * (g.magnitude + ql.abs() + qh.abs() + qc);
        // Buckets before kb: wholly below the query (a site there ends before ql, as no
        // bucketed site is wider than `widest`); after kh: wholly above it; kb ..= kh and
        // the wide sites: measured.
        let (kb, kh) = (bucket(ql - g.widest), bucket(qh));
        let (vb, ib) = self.below[kb];
        let (va, ia) = self.above[kh + 1];
        let (least, site) = if ql + vb <= va - qh {
            (ql + vb, ib)
        } else {
            (va - qh, ia)
        };
        let measured = &self.order[self.start[kb]..self.start[kh + 1]];
        if cutoff < f64::INFINITY {
            // A measured site costs at least its c.
            let cheapest = self.inside[kb..=kh]
                .iter()
                .fold(g.wide_cheapest, |m, &(c, _)| if c < m { c } else { m });
            let cheap = least.min(cheapest) + qc - margin;
            if cheap > cutoff {
                return (cheap, site);
            }
        }
        let (least, site) = nearest(s, measured.iter().copied(), ql, qh, (least, site));
        let wide = self.wide[..g.wide].iter().copied();
        let (least, site) = nearest(s, wide, ql, qh, (least, site));
        (least + qc - margin, site)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use dh_core::fixtures::Lcg;

    fn dist(a: (f64, f64), b: (f64, f64)) -> f64 {
        (b.0 - a.1).max(a.0 - b.1).max(0.0)
    }

    #[test]
    fn bounds_the_least_pair_cost_tightly() {
        let mut r = Lcg(7);
        let mut order = Buckets::new(64);
        for case in 0..300 {
            let (n, m) = (1 + case % 40, 1 + (case * 7) % 50);
            let spread = [1.0, 1e3, 1e-3][case % 3];
            let width = if case % 4 == 0 { 0.0 } else { 0.05 * spread };
            // Every fifth case has some sites ten times wider, which the buckets leave out.
            let wide = if case % 5 == 1 { 0.15 } else { 0.0 };
            let interval = |r: &mut Lcg| {
                let a = spread * (r.unit() - 0.5);
                let w = if r.unit() < wide { 10.0 * width } else { width };
                (a, a + w * r.unit())
            };
            let sites: Vec<(f64, f64)> = (0..n).map(|_| interval(&mut r)).collect();
            let s_c: Vec<f64> = (0..n).map(|_| (r.unit() * 4.0).floor()).collect();
            let queries: Vec<(f64, f64)> = (0..m)
                .map(|_| {
                    let (a, b) = interval(&mut r);
                    (2.0 * a, 2.0 * b)
                })
                .collect();
            let q_c: Vec<f64> = (0..m).map(|_| r.unit()).collect();
            let (s_lo, s_hi): (Vec<f64>, Vec<f64>) = sites.iter().copied().unzip();
            let (q_lo, q_hi): (Vec<f64>, Vec<f64>) = queries.iter().copied().unzip();
            // With no cutoff, and with one that some queries exceed.
            for cutoff in [f64::INFINITY, 1.5] {
                let mut out = vec![0.0; m];
                let mut arg = vec![0; m];
                let ok = least_pair_costs(
                    Intervals {
                        lo: &s_lo,
                        hi: &s_hi,
                        cost: &s_c,
                    },
                    Intervals {
                        lo: &q_lo,
                        hi: &q_hi,
                        cost: &q_c,
                    },
                    cutoff,
                    &mut order,
                    &mut out,
                    &mut arg,
                );
                assert!(ok, "case {case}, cutoff {cutoff}");
                for (j, &q) in queries.iter().enumerate() {
                    let exact = sites
                        .iter()
                        .zip(&s_c)
                        .map(|(&s, &c)| dist(q, s) + c)
                        .fold(f64::INFINITY, f64::min)
                        + q_c[j];
                    let tol = 1e-6 * (spread + 4.0);
                    assert!(
                        out[j] <= exact,
                        "case {case}, query {j}: {} > {exact}",
                        out[j]
                    );
                    // Tight where it may reach the cutoff: the exact minimum up to the margin,
                    // and attained by `arg`.
                    if exact > cutoff {
                        assert!(out[j] > cutoff - tol, "case {case}, query {j}");
                        continue;
                    }
                    assert!(
                        out[j] >= exact - tol,
                        "case {case}, query {j}: {} vs {exact}",
                        out[j]
                    );
                    let via = dist(q, sites[arg[j]]) + s_c[arg[j]] + q_c[j];
                    assert!((via - exact).abs() <= tol, "case {case}, query {j}");
                }
            }
        }
    }

    #[test]
    fn refuses_unusable_inputs() {
        let mut order = Buckets::new(2);
        let mut run = |s_lo: &[f64], s_hi: &[f64], c: &[f64], q: (f64, f64)| {
            let (mut out, mut arg) = ([0.0; 1], [0; 1]);
            least_pair_costs(
                Intervals {
                    lo: s_lo,
                    hi: s_hi,
                    cost: c,
                },
                Intervals {
                    lo: &[q.0],
                    hi: &[q.1],
                    cost: &[0.0],
                },
                f64::INFINITY,
                &mut order,
                &mut out,
                &mut arg,
            )
        };
        assert!(run(&[0.0, 1.0], &[0.0, 1.0], &[0.0, 0.0], (0.5, 0.5)));
        assert!(!run(&[0.0, f64::NAN], &[0.0, 1.0], &[0.0, 0.0], (0.5, 0.5)));
        assert!(!run(&[0.0, 1.0], &[0.0, 0.5], &[0.0, 0.0], (0.5, 0.5)));
        assert!(!run(&[0.0, 1.0], &[0.0, 1.0], &[0.0, -1.0], (0.5, 0.5)));
        assert!(!run(
            &[0.0, 1.0],
            &[0.0, 1.0],
            &[0.0, 0.0],
            (0.5, f64::INFINITY)
        ));
    }

    /// Sites all at one point (after pruning, often a single column) are bounded exactly,
    /// also by a scratch cloned before its first use (a clone drops spare capacity).
    #[test]
    fn bounds_sites_at_one_point() {
        let scratch = Buckets::new(3).clone();
        for n in 1..=3 {
            let mut order = scratch.clone();
            let (lo, c) = (vec![2.0; n], vec![0.5; n]);
            let (mut out, mut arg) = ([0.0; 2], [9; 2]);
            let ok = least_pair_costs(
                Intervals {
                    lo: &lo,
                    hi: &lo,
                    cost: &c,
                },
                Intervals {
                    lo: &[0.5, 2.5],
                    hi: &[1.0, 3.0],
                    cost: &[1.0, 0.0],
                },
                f64::INFINITY,
                &mut order,
                &mut out,
                &mut arg,
            );
            assert!(ok, "{n} sites");
            for (o, exact) in out.iter().zip([1.0 + 0.5 + 1.0, 0.5 + 0.5]) {
                assert!(
                    *o <= exact && *o > exact - 1e-6,
                    "{n} sites: {o} vs {exact}"
                );
            }
            assert_eq!(arg, [0, 0]);
        }
        let mut order = Buckets::new(2);
        let (mut out, mut arg) = ([0.0; 1], [0; 1]);
        let many = [0.0; FEW_SITES + 1];
        let s = Intervals {
            lo: &many,
            hi: &many,
            cost: &many,
        };
        let q = Intervals {
            lo: &[0.0],
            hi: &[0.0],
            cost: &[0.0],
        };
        let more_than_made_for =
            least_pair_costs(s, q, f64::INFINITY, &mut order, &mut out, &mut arg);
        assert!(!more_than_made_for);
    }
}
