//! Sample statistics of a campaign: percentiles with distribution-free confidence intervals,
//! the mean with its interval, and the percentile envelopes of the curves.
//!
//! - Percentile q of n finite values: linear interpolation between order statistics at the
//!   rank `1 + (n - 1) q` (Hyndman and Fan's definition 7, that of numpy's default).
//! - Its 95 % confidence interval: the order statistics `x_(l)` and `x_(u)` with
//!   `l = floor(n q - 1.96 sqrt(n q (1 - q)))` and `u = ceil(n q + 1.96 sqrt(n q (1 - q))) + 1`
//!   (1-based, clamped to 1..n): the number of values below the true percentile is binomial
//!   (n, q), and this is its normal approximation, distribution-free in the values themselves.
//!   With fewer than about 10 / min(q, 1 - q) values it is wider than nominal at the ends
//!   (clamped), never narrower.
//! - The mean's 95 % interval: `mean +- 1.96 s / sqrt(n)`, s the sample standard deviation.
//!
//! Everything is computed from the values in index order after a sort with `total_cmp`, so the
//! result depends on the set of values alone: a merged campaign gives the same bits as a
//! single one.

use rayon::prelude::*;

/// The percentiles every campaign reports, in percent.
pub const PERCENTILES: [f64; 5] = [1.0, 5.0, 50.0, 95.0, 99.0];

/// The normal quantile of the two-sided 95 % intervals.
const Z95: f64 = 1.959963984540054;

/// Statistics of one quantity over the runs that have it.
#[derive(Debug, Clone, PartialEq)]
pub struct Summary {
    /// Runs with a finite value.
    pub count: usize,
    pub mean: f64,
    /// Sample standard deviation (n - 1).
    pub std: f64,
    pub mean_ci: (f64, f64),
    pub min: f64,
    pub max: f64,
    /// At [`PERCENTILES`].
    pub percentiles: [f64; 5],
    pub percentile_ci_low: [f64; 5],
    pub percentile_ci_high: [f64; 5],
}

/// Percentile `q` (a fraction) of sorted finite values (NaN when there are none).
pub fn percentile_sorted(sorted: &[f64], q: f64) -> f64 {
    match sorted.len() {
        0 => f64::NAN,
        1 => sorted[0],
        n => {
            let h = (n - 1) as f64 * q;
            let lo = h.floor() as usize;
            let hi = (lo + 1).min(n - 1);
            sorted[lo] + (h - lo as f64) * (sorted[hi] - sorted[lo])
        }
    }
}

/// The 95 % confidence interval of percentile `q` from the order statistics (module doc).
pub fn percentile_ci_sorted(sorted: &[f64], q: f64) -> (f64, f64) {
    let n = sorted.len();
    if n == 0 {
        return (f64::NAN, f64::NAN);
    }
    let nf = n as f64;
    let half = Z95 * (nf * q * (1.0 - q)).sqrt();
    let l = ((nf * q - half).floor() as i64).clamp(1, n as i64) as usize;
    let u = ((nf * q + half).ceil() as i64 + 1).clamp(1, n as i64) as usize;
    (sorted[l - 1], sorted[u - 1])
}

/// The finite values, sorted.
pub fn sorted_finite(values: impl IntoIterator<Item = f64>) -> Vec<f64> {
    let mut v: Vec<f64> = values.into_iter().filter(|x| x.is_finite()).collect();
    v.sort_by(f64::total_cmp);
    v
}

/// Statistics of the finite values of `values` (the others are not counted).
pub fn summarize(values: &[f64]) -> Summary {
    let sorted = sorted_finite(values.iter().copied());
    let n = sorted.len();
    // Summed in index order (not sorted order) would differ between a shard's order and
    // another's only if the runs came in another order; they never do (index order).
    let finite: Vec<f64> = values.iter().copied().filter(|x| x.is_finite()).collect();
    // Summed as offsets from the first value: a metric that does not vary has exactly its
    // value as the mean and 0 as sigma (a plain sum rounds the mean off the value, above the max).
    let base = finite.first().copied().unwrap_or(f64::NAN);
    let mean = if n == 0 { f64::NAN } else { base + finite.iter().map(|x| x - base).sum::<f64>() / n as f64 };
    let std =
        if n < 2 { f64::NAN } else { (finite.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1) as f64).sqrt() };
    let half = if n < 2 { f64::NAN } else { Z95 * std / (n as f64).sqrt() };
    let mut percentiles = [f64::NAN; 5];
    let mut low = [f64::NAN; 5];
    let mut high = [f64::NAN; 5];
    for (k, p) in PERCENTILES.iter().enumerate() {
        percentiles[k] = percentile_sorted(&sorted, p / 100.0);
        (low[k], high[k]) = percentile_ci_sorted(&sorted, p / 100.0);
    }
    Summary {
        count: n,
        mean,
        std,
        mean_ci: (mean - half, mean + half),
        min: sorted.first().copied().unwrap_or(f64::NAN),
        max: sorted.last().copied().unwrap_or(f64::NAN),
        percentiles,
        percentile_ci_low: low,
        percentile_ci_high: high,
    }
}

/// The envelopes of curves on a common grid: `rows` runs of `cols` points each (row-major,
/// NaN where a run has no value); returns [`PERCENTILES`] x cols (row-major) and the number
/// of runs with a value at each point.
pub fn envelopes(values: &[f32], rows: usize, cols: usize) -> (Vec<f64>, Vec<usize>) {
    // Each time of the grid on its own (in parallel: the same bits in any order).
    let per_time: Vec<([f64; 5], usize)> = (0..cols)
        .into_par_iter()
        .map(|j| {
            let column = sorted_finite((0..rows).map(|i| f64::from(values[i * cols + j])));
            (PERCENTILES.map(|p| percentile_sorted(&column, p / 100.0)), column.len())
        })
        .collect();
    let mut out = vec![f64::NAN; PERCENTILES.len() * cols];
    for (j, (p, _)) in per_time.iter().enumerate() {
        for k in 0..PERCENTILES.len() {
            out[k * cols + j] = p[k];
        }
    }
    (out, per_time.iter().map(|(_, n)| *n).collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn percentiles_interpolate_between_order_statistics() {
        let v = sorted_finite([3.0, 1.0, f64::NAN, 2.0, 4.0, 5.0]);
        assert_eq!(v, [1.0, 2.0, 3.0, 4.0, 5.0]);
        assert_eq!(percentile_sorted(&v, 0.5), 3.0);
        assert_eq!(percentile_sorted(&v, 0.0), 1.0);
        assert_eq!(percentile_sorted(&v, 1.0), 5.0);
        // rank 1 + 4 * 0.95 = 4.8: 4 + 0.8 (5 - 4)
        assert!((percentile_sorted(&v, 0.95) - 4.8).abs() < 1e-15);
        assert!(percentile_sorted(&[], 0.5).is_nan());
    }

    #[test]
    fn the_percentile_interval_covers_the_true_percentile_about_95_percent_of_the_time() {
        // Uniform(0, 1): the true q-percentile is q. 400 samples of 500 values each from a
        // fixed generator (an LCG: the test needs no quality beyond uniformity).
        let mut state: u64 = 12345;
        let mut next = || {
            state = state.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            (state >> 11) as f64 / (1u64 << 53) as f64
        };
        for q in [0.05, 0.5, 0.95] {
            let mut covered = 0;
            let trials = 400;
            for _ in 0..trials {
                let v = sorted_finite((0..500).map(|_| next()));
                let (lo, hi) = percentile_ci_sorted(&v, q);
                covered += usize::from(lo <= q && q <= hi);
            }
            let rate = covered as f64 / trials as f64;
            // 95 % nominal; the discrete order statistics make it a little wider.
            assert!((0.92..=0.995).contains(&rate), "q {q}: coverage {rate}");
        }
    }

    #[test]
    fn summary_of_a_known_sample() {
        let s = summarize(&[1.0, 2.0, 3.0, 4.0, f64::NAN]);
        assert_eq!(s.count, 4);
        assert_eq!(s.mean, 2.5);
        assert!((s.std - (5.0f64 / 3.0).sqrt()).abs() < 1e-15);
        assert_eq!((s.min, s.max), (1.0, 4.0));
        assert_eq!(s.percentiles[2], 2.5);
        // A value that does not vary: its mean and no spread, exactly.
        let e1 = 0.0016151393688313273;
        let c = summarize(&[e1; 1000]);
        assert_eq!((c.mean, c.std, c.min, c.max), (e1, 0.0, e1, e1));
    }

    #[test]
    fn envelopes_skip_runs_without_a_value() {
        // Three runs of two points; the third ends before the second point.
        let v = [1.0f32, 10.0, 2.0, 20.0, 3.0, f32::NAN];
        let (env, count) = envelopes(&v, 3, 2);
        assert_eq!(count, [3, 2]);
        assert_eq!(env[2 * 2], 2.0); // median at the first point
        assert_eq!(env[2 * 2 + 1], 15.0); // median of 10 and 20
    }
}
