//! Counter-based random numbers: one independent stream per Monte Carlo
//! iteration, addressable by (seed, iteration, draw index), so results do not
//! depend on how iterations are split across threads.
//!
//! Both levels are SplitMix64 (Steele, Lea, Flood 2014; the generator Java's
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
    fn uniforms_look_uniform() {
        let key = iteration_key(7, 3);
        let n = 100_000;
        let mean: f64 = (0..n).map(|d| uniform(key, d)).sum::<f64>() / n as f64;
        // Standard error 1/sqrt(12 n) = 9e-4; 5 sigma.
        assert!((mean - 0.5).abs() < 4.6e-3, "{mean}");
        assert!((0..n).all(|d| (0.0..1.0).contains(&uniform(key, d))));
    }
}
