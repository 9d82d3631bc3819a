//! SplitMix64 random numbers (Steele, Lea, Flood 2014), the service's one
//! generator.
//!
//! Counter-based streams: one independent stream per Monte Carlo iteration,
//! addressable by (seed, iteration, draw index), so results do not depend on
//! how iterations are split across threads. Both levels are SplitMix64 (the generator Java's
//! `SplittableRandom` uses and xoshiro's recommended seeder): the key of iteration
//! `it` is output `it` of SplitMix64 seeded with `seed`, and draw `d` of that
//! iteration is output `d` of SplitMix64 seeded with the key. SplitMix64's output
//! `t` is `mix64(state + (t + 1) * GAMMA)`, so any draw is computed directly,
//! without generating the ones before it. No crate is needed for this.

/// SplitMix64's increment (the golden ratio in 64-bit fixed point).
pub const GAMMA: u64 = 0x9E37_79B9_7F4A_7C15;

/// SplitMix64's output function (a bijection on u64 with strong avalanche).
#[inline(always)]
pub fn mix64(mut z: u64) -> u64 {
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// The key of Monte Carlo iteration `it` (0-based) under `seed`.
#[inline(always)]
pub fn iteration_key(seed: u64, it: u64) -> u64 {
    mix64(seed.wrapping_add(it.wrapping_add(1).wrapping_mul(GAMMA)))
}

/// Draw `d` of the stream `key`: uniform on [0, 1) with 53 random bits.
#[inline(always)]
pub fn uniform(key: u64, d: u64) -> f64 {
    let bits = mix64(key.wrapping_add(d.wrapping_add(1).wrapping_mul(GAMMA))) >> 11;
    bits as f64 * (1.0 / (1u64 << 53) as f64)
}

/// A sequential SplitMix64 stream: state += GAMMA, output the
/// state through the mixer z = (z ^ z>>30) * 0xBF58476D1CE4E5B9,
/// z = (z ^ z>>27) * 0x94D049BB133111EB, z ^ z>>31.
#[derive(Debug, Clone)]
pub struct SplitMix64(u64);

impl SplitMix64 {
    pub fn new(state: u64) -> Self {
        SplitMix64(state)
    }

    /// The independent stream of `iteration` under `seed`: initial state
    /// mix64(seed) ^ mix64(iteration + golden), so nearby seeds and iterations
    /// give unrelated streams.
    pub fn stream(seed: u64, iteration: u64) -> Self {
        SplitMix64(mix64(seed) ^ mix64(iteration.wrapping_add(GAMMA)))
    }

    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(GAMMA);
        mix64(self.0)
    }

    /// Uniform in [0, 1) with 53 random bits.
    pub fn next_f64(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
    }

    /// Uniform factor in [1 - spread, 1 + spread).
    pub fn factor(&mut self, spread: f64) -> f64 {
        1.0 - spread + 2.0 * spread * self.next_f64()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn matches_reference_splitmix64() {
        // Reference: SplitMix64 seeded with 1234567 (Vigna's splitmix64.c), first output.
        let mut state: u64 = 1234567;
        state = state.wrapping_add(GAMMA);
        let expect = mix64(state);
        assert_eq!(expect, 6457827717110365317);
        assert_eq!(iteration_key(1234567, 0), expect);
    }

    #[test]
    fn splitmix_reference_values() {
        // First outputs of SplitMix64 seeded with 0 (reference implementation).
        let mut r = SplitMix64::new(0);
        assert_eq!(r.next_u64(), 0xE220_A839_7B1D_CDAF);
        assert_eq!(r.next_u64(), 0x6E78_9E6A_A1B9_65F4);
    }

    #[test]
    fn uniforms_look_uniform() {
        let key = iteration_key(7, 3);
        let n = 100_000;
        let mean: f64 = (0..n).map(|d| uniform(key, d)).sum::<f64>() / n as f64;
        // Standard error 1/sqrt(12 n) = 9e-4; 5 sigma.
        assert!((mean - 0.5).abs() < 4.6e-3, "{mean}");
        assert!((0..n).all(|d| (0.0..1.0).contains(&uniform(key, d))));
    }
}
