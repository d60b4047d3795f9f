//! Order statistics of the numbers the commands summarise for people: the quantiles the
//! Monte Carlo summary of `dh sweep` prints and the medians of the `dh faults` table.

/// The `p`-quantile (`0 <= p <= 1`) of `sorted` (ascending, finite), interpolated linearly
/// between the two values around the position `p (n - 1)` (Hyndman and Fan's type 7, the
/// default of R and NumPy): `p = 0` is the minimum, `p = 1` the maximum, and the median
/// (`p = 0.5`) of an even count is the mean of its two middle values. `None` if `sorted`
/// is empty.
pub fn quantile(sorted: &[f64], p: f64) -> Option<f64> {
    let last = sorted.len().checked_sub(1)?;
    let h = p.clamp(0.0, 1.0) * last as f64;
    let lo = (h.floor() as usize).min(last);
    let hi = (lo + 1).min(last);
    let (a, b) = (sorted[lo], sorted[hi]);
    let f = h - lo as f64;
    Some(if f == 0.0 || a == b {
        a
    } else if f == 0.5 {
        a / 2.0 + b / 2.0
    } else {
        a + (b - a) * f
    })
}

#[cfg(test)]
mod tests {
    use super::quantile;

    #[test]
    fn the_median_of_an_even_count_is_the_mean_of_the_middle_two() {
        assert_eq!(quantile(&[], 0.5), None);
        assert_eq!(quantile(&[3.0], 0.95), Some(3.0));
        assert_eq!(quantile(&[1.0, 2.0, 10.0], 0.5), Some(2.0));
        assert_eq!(quantile(&[1.0, 2.0, 10.0, 11.0], 0.5), Some(6.0));
        let v: Vec<f64> = (0..=20).map(f64::from).collect();
        assert_eq!(quantile(&v, 0.05), Some(1.0));
        assert_eq!(quantile(&v, 0.95), Some(19.0));
        assert_eq!(quantile(&v, 0.0), Some(0.0));
        assert_eq!(quantile(&v, 1.0), Some(20.0));
        // Between two values: linear (10 values: 5 % lies at 0.45 of the way from the first).
        let v: Vec<f64> = (0..10).map(|i| f64::from(i) * 10.0).collect();
        assert!((quantile(&v, 0.05).unwrap() - 4.5).abs() < 1e-12);
    }
}
