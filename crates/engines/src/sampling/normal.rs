//! Standard normal draws on the counter-based streams of `numerics::splitmix`, by the
//! ziggurat method (Marsaglia & Tsang 2000, 128 layers): most draws cost one
//! 64-bit random word, a multiply and a compare, which keeps the k normals of a
//! hit-and-run direction cheaper than the chord computation.

use std::sync::LazyLock;

use crate::numerics::splitmix::{GAMMA, mix64};

/// Layers of the ziggurat.
const LAYERS: usize = 128;
/// Right edge of the base layer for 128 layers (Marsaglia & Tsang 2000).
const R: f64 = 3.442_619_855_899;
/// Area of each layer, V = R f(R) + integral_R^inf f(x) dx, f(x) = exp(-x^2 / 2).
const V: f64 = 9.912_563_035_262_17e-3;

fn f(x: f64) -> f64 {
    (-0.5 * x * x).exp()
}

/// Layer edges x[0..=128] (x[0] = V / f(R), the base layer's virtual width; x[1] = R;
/// x[128] = 0) and f at each.
struct Tables {
    x: [f64; LAYERS + 1],
    fx: [f64; LAYERS + 1],
}

static TABLES: LazyLock<Tables> = LazyLock::new(|| {
    let mut x = [0.0; LAYERS + 1];
    x[0] = V / f(R);
    x[1] = R;
    for i in 1..LAYERS - 1 {
        // Equal areas: x[i+1] solves x[i] (f(x[i+1]) - f(x[i])) = V.
        x[i + 1] = (-2.0 * (V / x[i] + f(x[i])).ln()).sqrt();
    }
    x[LAYERS] = 0.0;
    let mut fx = [0.0; LAYERS + 1];
    for i in 0..=LAYERS {
        fx[i] = f(x[i]);
    }
    Tables { x, fx }
});

/// One chain's random stream: draw `d` is output `d` of SplitMix64 seeded with `key`
/// (the same generator as `numerics::splitmix::uniform`), drawn in order.
#[derive(Debug, Clone)]
pub struct Stream {
    key: u64,
    counter: u64,
}

impl Stream {
    pub fn new(key: u64) -> Self {
        Stream { key, counter: 0 }
    }

    #[inline(always)]
    pub fn bits(&mut self) -> u64 {
        self.counter += 1;
        mix64(self.key.wrapping_add(self.counter.wrapping_mul(GAMMA)))
    }

    /// Uniform on [0, 1) with 53 random bits.
    #[inline(always)]
    pub fn uniform(&mut self) -> f64 {
        (self.bits() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
    }

    /// Uniform on {0, ..., n - 1} (n < 2^32; multiply-shift, bias below 2^-21).
    #[inline(always)]
    pub fn index(&mut self, n: usize) -> usize {
        (((self.bits() >> 32) * n as u64) >> 32) as usize
    }

    /// A standard normal draw.
    #[inline]
    pub fn normal(&mut self) -> f64 {
        let t = &*TABLES;
        loop {
            let bits = self.bits();
            let i = (bits & (LAYERS as u64 - 1)) as usize;
            // Symmetric on (-1, 1) from the top 53 bits (disjoint from the index bits).
            let u = 2.0 * ((bits >> 11) as f64 * (1.0 / (1u64 << 53) as f64)) - 1.0;
            let x = u * t.x[i];
            if x.abs() < t.x[i + 1] {
                return x;
            }
            if i == 0 {
                return self.tail(u < 0.0);
            }
            if t.fx[i + 1] + (t.fx[i] - t.fx[i + 1]) * self.uniform() < f(x) {
                return x;
            }
        }
    }

    /// A draw from the normal tail beyond R (Marsaglia 1964).
    #[cold]
    fn tail(&mut self, negative: bool) -> f64 {
        loop {
            let x = -(1.0 - self.uniform()).ln() / R;
            let y = -(1.0 - self.uniform()).ln();
            if 2.0 * y >= x * x {
                return if negative { -(R + x) } else { R + x };
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tables_close_at_zero() {
        // The last computed edge is the top layer's: its area x[127] (1 - f(x[127]))
        // must be V, up to the rounding of R and V.
        let t = &*TABLES;
        let top = t.x[LAYERS - 1] * (1.0 - t.fx[LAYERS - 1]);
        assert!((top - V).abs() < 1e-9 * V.max(1.0) * 1e3, "{top} vs {V}");
    }

    #[test]
    fn normal_moments_and_probabilities() {
        let mut s = Stream::new(0xABCD);
        let n = 1_000_000;
        let (mut m1, mut m2, mut m4, mut within1, mut beyond_r) = (0.0, 0.0, 0.0, 0u64, 0u64);
        for _ in 0..n {
            let x = s.normal();
            m1 += x;
            m2 += x * x;
            m4 += x * x * x * x;
            within1 += (x.abs() < 1.0) as u64;
            beyond_r += (x.abs() > R) as u64;
        }
        let nf = n as f64;
        // Standard errors: mean 1e-3, variance sqrt(2/n) = 1.4e-3, 4th moment sqrt(96/n) = 9.8e-3.
        assert!((m1 / nf).abs() < 5e-3);
        assert!((m2 / nf - 1.0).abs() < 7e-3);
        assert!((m4 / nf - 3.0).abs() < 5e-2);
        // P(|x| < 1) = erf(1/sqrt 2) = 0.682689492; SE 4.7e-4.
        assert!((within1 as f64 / nf - 0.682_689_492).abs() < 2.5e-3);
        // P(|x| > R) = erfc(R / sqrt 2) = 5.7629e-4 (the ziggurat's tail branch); SE 2.4e-5.
        assert!(
            (beyond_r as f64 / nf - 5.7629e-4).abs() < 1.2e-4,
            "{beyond_r}"
        );
    }

    #[test]
    fn streams_are_reproducible_and_indices_uniform() {
        let (mut a, mut b) = (Stream::new(5), Stream::new(5));
        assert!((0..100).all(|_| a.normal().to_bits() == b.normal().to_bits()));
        let mut counts = [0u32; 7];
        for _ in 0..70_000 {
            counts[a.index(7)] += 1;
        }
        // 10,000 expected each, SD 93.
        assert!(
            counts.iter().all(|&c| (c as i32 - 10_000).abs() < 500),
            "{counts:?}"
        );
    }
}
