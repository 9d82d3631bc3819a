//! Summaries of samples: moments, quantiles (numpy's default, linear between
//! order statistics), fixed-edge histograms and the correlation matrix.

/// The quantile levels reported, with their result keys.
pub const QUANTILES: [(&str, f64); 5] = [
    ("p05", 0.05),
    ("p25", 0.25),
    ("p50", 0.50),
    ("p75", 0.75),
    ("p95", 0.95),
];

/// Mean, sample SD (n - 1), extremes and the `QUANTILES` of one series.
#[derive(Debug, Clone, PartialEq)]
pub struct Marginal {
    pub mean: f64,
    pub sd: f64,
    pub min: f64,
    pub max: f64,
    pub quantiles: [f64; 5],
}

impl Marginal {
    pub fn of(x: &[f64]) -> Marginal {
        let n = x.len();
        let mean = x.iter().sum::<f64>() / n as f64;
        let var = x.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (n as f64 - 1.0);
        let mut sorted = x.to_vec();
        sorted.sort_unstable_by(f64::total_cmp);
        Marginal {
            mean,
            sd: var.max(0.0).sqrt(),
            min: sorted[0],
            max: sorted[n - 1],
            quantiles: QUANTILES.map(|(_, p)| quantile_sorted(&sorted, p)),
        }
    }
}

/// The p-quantile of sorted data: x\[h\] interpolated linearly at h = (n - 1) p
/// (Hyndman & Fan type 7, numpy's `quantile` default).
pub fn quantile_sorted(sorted: &[f64], p: f64) -> f64 {
    let h = (sorted.len() - 1) as f64 * p;
    let lo = h.floor() as usize;
    let hi = (lo + 1).min(sorted.len() - 1);
    sorted[lo] + (h - lo as f64) * (sorted[hi] - sorted[lo])
}

/// Counts of `x` in `bins` equal bins between `lo` and `hi` (values outside go to
/// the end bins; a zero-width range puts everything in the first bin). Returns
/// (edges, counts).
pub fn histogram(
    x: impl Iterator<Item = f64>,
    lo: f64,
    hi: f64,
    bins: usize,
) -> (Vec<f64>, Vec<u64>) {
    let width = (hi - lo) / bins as f64;
    let edges = (0..=bins).map(|i| lo + width * i as f64).collect();
    let mut counts = vec![0u64; bins];
    for v in x {
        let b = if width > 0.0 {
            (((v - lo) / width).floor().max(0.0) as usize).min(bins - 1)
        } else {
            0
        };
        counts[b] += 1;
    }
    (edges, counts)
}

/// Pearson correlations of the columns of row-major `samples` (rows x n); NaN
/// for a pair with a constant column.
pub fn correlation(samples: &[f64], n: usize) -> Vec<Vec<f64>> {
    let rows = samples.len() / n;
    let mut mean = vec![0.0; n];
    for row in samples.chunks_exact(n) {
        for (m, v) in mean.iter_mut().zip(row) {
            *m += v;
        }
    }
    mean.iter_mut().for_each(|m| *m /= rows as f64);
    // Upper triangle of the scatter matrix, accumulated row by row.
    let mut s = vec![0.0; n * n];
    let mut d = vec![0.0; n];
    for row in samples.chunks_exact(n) {
        for ((d, v), m) in d.iter_mut().zip(row).zip(&mean) {
            *d = v - m;
        }
        for i in 0..n {
            let di = d[i];
            let si = &mut s[i * n..(i + 1) * n];
            for j in i..n {
                si[j] += di * d[j];
            }
        }
    }
    (0..n)
        .map(|i| {
            (0..n)
                .map(|j| {
                    let (a, b) = (i.min(j), i.max(j));
                    let den = (s[i * n + i] * s[j * n + j]).sqrt();
                    if den > 0.0 {
                        (s[a * n + b] / den).clamp(-1.0, 1.0)
                    } else {
                        f64::NAN
                    }
                })
                .collect()
        })
        .collect()
}

/// Percent of `x` below `v`, counting ties as half (the mid-rank percentile).
pub fn percentile_of(x: &[f64], v: f64) -> f64 {
    let below = x.iter().filter(|&&s| s < v).count() as f64;
    let equal = x.iter().filter(|&&s| s == v).count() as f64;
    100.0 * (below + 0.5 * equal) / x.len() as f64
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quantiles_match_numpy() {
        // numpy.quantile([3, 1, 4, 1, 5, 9, 2, 6], [.05, .25, .5, .75, .95])
        //   = [1.0, 1.75, 3.5, 5.25, 7.95]
        let m = Marginal::of(&[3.0, 1.0, 4.0, 1.0, 5.0, 9.0, 2.0, 6.0]);
        let expect = [1.0, 1.75, 3.5, 5.25, 7.95];
        for (q, e) in m.quantiles.iter().zip(expect) {
            assert!((q - e).abs() < 1e-12, "{q} vs {e}");
        }
        assert_eq!((m.min, m.max, m.mean), (1.0, 9.0, 3.875));
        // numpy.std(..., ddof=1) = 2.748376...
        assert!((m.sd - 2.748_376_143_938_856).abs() < 1e-12);
    }

    #[test]
    fn histogram_bins_and_correlation() {
        let (edges, counts) = histogram([0.0, 0.1, 0.5, 0.99, 1.0, 2.0].into_iter(), 0.0, 1.0, 4);
        assert_eq!(edges, vec![0.0, 0.25, 0.5, 0.75, 1.0]);
        assert_eq!(counts, vec![2, 0, 1, 3]);
        // Columns x, 2x + 1, -x, constant.
        let rows: Vec<f64> = (0..10)
            .flat_map(|i| {
                let x = (i * i) as f64;
                [x, 2.0 * x + 1.0, -x, 3.0]
            })
            .collect();
        let c = correlation(&rows, 4);
        assert!((c[0][1] - 1.0).abs() < 1e-12 && (c[1][0] - 1.0).abs() < 1e-12);
        assert!((c[0][2] + 1.0).abs() < 1e-12);
        assert!(c[0][3].is_nan() && c[3][3].is_nan());
        assert_eq!(percentile_of(&[1.0, 2.0, 3.0, 4.0], 2.0), 37.5);
    }
}
