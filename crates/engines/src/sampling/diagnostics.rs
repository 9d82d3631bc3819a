//! Convergence diagnostics of several chains of one scalar (Gelman et al.,
//! Bayesian Data Analysis, 3rd ed., section 11.4-11.5; Vehtari et al. 2021):
//! split-R-hat and the effective sample size with Geyer's initial monotone
//! sequence, the estimators Stan reports (without rank normalisation).

/// Splits each chain into its first and second halves (a middle draw of an odd
/// chain is dropped), all cut to the shortest half.
fn split<'a>(chains: &[&'a [f64]]) -> Vec<&'a [f64]> {
    let half = chains.iter().map(|c| c.len() / 2).min().unwrap_or(0);
    chains
        .iter()
        .flat_map(|c| [&c[..half], &c[c.len() - half..]])
        .collect()
}

fn mean(x: &[f64]) -> f64 {
    x.iter().sum::<f64>() / x.len() as f64
}

/// Within-chain variance W and the pooled estimate var+ = (N-1)/N W + B/N of
/// equal-length chains.
fn variances(chains: &[&[f64]]) -> (f64, f64) {
    let n = chains[0].len() as f64;
    let m = chains.len() as f64;
    let means: Vec<f64> = chains.iter().map(|c| mean(c)).collect();
    let grand = mean(&means);
    let b = n / (m - 1.0) * means.iter().map(|x| (x - grand).powi(2)).sum::<f64>();
    let w = chains
        .iter()
        .zip(&means)
        .map(|(c, mu)| c.iter().map(|x| (x - mu).powi(2)).sum::<f64>() / (n - 1.0))
        .sum::<f64>()
        / m;
    (w, (n - 1.0) / n * w + b / n)
}

/// Split-R-hat = sqrt(var+ / W) over the split chains; 1 for a constant, NaN
/// with fewer than 4 draws per chain.
pub fn split_rhat(chains: &[&[f64]]) -> f64 {
    let halves = split(chains);
    if halves.is_empty() || halves[0].len() < 2 {
        return f64::NAN;
    }
    let (w, var_plus) = variances(&halves);
    if w <= 0.0 {
        return if var_plus <= 0.0 { 1.0 } else { f64::INFINITY };
    }
    (var_plus / w).sqrt()
}

/// Effective sample size of all draws of the split chains:
///   ESS = M N / tau,  tau = -1 + 2 sum_{t=0}^{2K+1} rho_t,
///   rho_t = 1 - (W - mean_m acov_m(t)) / var+,
/// summed while the pair sums rho_{2t} + rho_{2t+1} stay positive and made
/// monotone (Geyer 1992). The draws' count for a constant, NaN with too few.
pub fn ess(chains: &[&[f64]]) -> f64 {
    let halves = split(chains);
    if halves.is_empty() || halves[0].len() < 4 {
        return f64::NAN;
    }
    let n = halves[0].len();
    let m = halves.len();
    let total = (n * m) as f64;
    let (w, var_plus) = variances(&halves);
    if var_plus <= 0.0 {
        return total;
    }
    let acov: Vec<Vec<f64>> = halves.iter().map(|c| autocovariance(c)).collect();
    let mean_acov = |t: usize| acov.iter().map(|a| a[t]).sum::<f64>() / m as f64;
    let rho = |t: usize| 1.0 - (w - mean_acov(t)) / var_plus;
    let mut r = vec![0.0; n];
    r[0] = 1.0;
    r[1] = rho(1);
    let mut t = 0;
    while t + 3 < n {
        let (even, odd) = (rho(t + 2), rho(t + 3));
        if even + odd < 0.0 {
            break;
        }
        r[t + 2] = even;
        r[t + 3] = odd;
        t += 2;
    }
    let max_t = t;
    // Monotone: each pair sum no larger than the previous one.
    let mut u = 1;
    while u + 2 <= max_t {
        let prev = r[u - 1] + r[u];
        if r[u + 1] + r[u + 2] > prev {
            r[u + 1] = prev / 2.0;
            r[u + 2] = prev / 2.0;
        }
        u += 2;
    }
    let tau = -1.0 + 2.0 * r[..=max_t + 1].iter().sum::<f64>();
    total / tau.max(1.0 / total.log10().max(1.0))
}

/// Autocovariances acov(t) = 1/N sum_i (x_i - mean)(x_{i+t} - mean), t < N,
/// by FFT of the series zero-padded to a power of two at least 2N.
pub fn autocovariance(x: &[f64]) -> Vec<f64> {
    let n = x.len();
    let size = (2 * n).next_power_of_two();
    let mu = mean(x);
    let mut re: Vec<f64> = x.iter().map(|v| v - mu).collect();
    re.resize(size, 0.0);
    let mut im = vec![0.0; size];
    fft(&mut re, &mut im, false);
    for (r, i) in re.iter_mut().zip(im.iter_mut()) {
        *r = *r * *r + *i * *i;
        *i = 0.0;
    }
    fft(&mut re, &mut im, true);
    re.truncate(n);
    for v in &mut re {
        *v /= (size * n) as f64;
    }
    re
}

/// In-place radix-2 FFT (Cooley-Tukey, bit-reversed order); `inverse` without the 1/N.
fn fft(re: &mut [f64], im: &mut [f64], inverse: bool) {
    let n = re.len();
    let mut j = 0;
    for i in 1..n {
        let mut bit = n >> 1;
        while j & bit != 0 {
            j ^= bit;
            bit >>= 1;
        }
        j |= bit;
        if i < j {
            re.swap(i, j);
            im.swap(i, j);
        }
    }
    let sign = if inverse { 1.0 } else { -1.0 };
    let mut len = 2;
    while len <= n {
        let angle = sign * 2.0 * std::f64::consts::PI / len as f64;
        let (w_im, w_re) = angle.sin_cos();
        for start in (0..n).step_by(len) {
            let (mut c_re, mut c_im) = (1.0, 0.0);
            for k in 0..len / 2 {
                let (a, b) = (start + k, start + k + len / 2);
                let t_re = re[b] * c_re - im[b] * c_im;
                let t_im = re[b] * c_im + im[b] * c_re;
                re[b] = re[a] - t_re;
                im[b] = im[a] - t_im;
                re[a] += t_re;
                im[a] += t_im;
                let next = c_re * w_re - c_im * w_im;
                c_im = c_re * w_im + c_im * w_re;
                c_re = next;
            }
        }
        len <<= 1;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sampling::normal::Stream;

    /// AR(1) chains x_t = phi x_{t-1} + e_t with stationary starts.
    fn ar1(phi: f64, chains: usize, n: usize, shift: f64) -> Vec<Vec<f64>> {
        let mut s = Stream::new(99);
        (0..chains)
            .map(|c| {
                let mut x = s.normal() / (1.0 - phi * phi).sqrt();
                (0..n)
                    .map(|_| {
                        x = phi * x + s.normal();
                        x + if c == 0 { shift } else { 0.0 }
                    })
                    .collect()
            })
            .collect()
    }

    #[test]
    fn autocovariance_matches_the_direct_sum() {
        let x: Vec<f64> = (0..37).map(|i| ((i * 7919) % 31) as f64 * 0.1).collect();
        let mu = mean(&x);
        let fast = autocovariance(&x);
        for t in [0, 1, 5, 36] {
            let direct: f64 = (0..x.len() - t)
                .map(|i| (x[i] - mu) * (x[i + t] - mu))
                .sum::<f64>()
                / x.len() as f64;
            assert!((fast[t] - direct).abs() < 1e-12, "lag {t}");
        }
    }

    #[test]
    fn ess_of_ar1_matches_its_closed_form() {
        // ESS / draws = (1 - phi) / (1 + phi): 1/3 for phi = 0.5, 1 for phi = 0.
        for (phi, expect) in [(0.5, 1.0 / 3.0), (0.0, 1.0), (0.9, 0.1 / 1.9)] {
            let c = ar1(phi, 4, 20_000, 0.0);
            let refs: Vec<&[f64]> = c.iter().map(Vec::as_slice).collect();
            let ratio = ess(&refs) / 80_000.0;
            // Relative SE of the estimate is a few per cent at 80,000 draws.
            assert!(
                (ratio / expect - 1.0).abs() < 0.1,
                "phi {phi}: {ratio} vs {expect}"
            );
            assert!((split_rhat(&refs) - 1.0).abs() < 0.01);
        }
    }

    #[test]
    fn rhat_flags_a_shifted_chain() {
        let c = ar1(0.5, 4, 2_000, 2.0);
        let refs: Vec<&[f64]> = c.iter().map(Vec::as_slice).collect();
        assert!(split_rhat(&refs) > 1.1, "{}", split_rhat(&refs));
        // A drifting chain is caught by the split: first half differs from the second.
        let trend: Vec<f64> = (0..2000).map(|i| i as f64 / 200.0).collect();
        assert!(split_rhat(&[&trend]) > 1.5);
    }
}
