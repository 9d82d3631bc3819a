//! Which entries of an LP's solution sit exactly at a bound, as bits: a sweep marks
//! from them the activation bounds a solved LP's point already attains
//! (`feasibility::vectormap`), and a simplex knows them from its basis without
//! comparing all of x.

/// Columns one `AtBounds` covers.
pub const WORD: usize = 64;

/// Bit k of `lower` (`upper`) is set when x_k == lower_k (x_k == upper_k) exactly,
/// for up to `WORD` columns (longer vectors take one per `WORD` columns).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct AtBounds {
    pub lower: u64,
    pub upper: u64,
}

impl AtBounds {
    /// The bits of `x` against `lower` and `upper`, compared entry by entry; None
    /// for more than `WORD` entries.
    pub fn of(x: &[f64], lower: &[f64], upper: &[f64]) -> Option<Self> {
        if x.len() > WORD || lower.len() < x.len() || upper.len() < x.len() {
            return None;
        }
        let mut at = AtBounds::default();
        for (k, ((x, lo), up)) in x.iter().zip(lower).zip(upper).enumerate() {
            at.insert(k, x == lo, x == up);
        }
        Some(at)
    }

    /// Sets column k's lower bit when `at_lower` and its upper bit when `at_upper`
    /// (leaving set bits set).
    #[inline]
    pub fn insert(&mut self, k: usize, at_lower: bool, at_upper: bool) {
        self.lower |= u64::from(at_lower) << k;
        self.upper |= u64::from(at_upper) << k;
    }

    /// Clears both bits of column k.
    #[inline]
    pub fn remove(&mut self, k: usize) {
        self.lower &= !(1 << k);
        self.upper &= !(1 << k);
    }

    /// Whether column k's upper (`upper`) or lower bit is set.
    #[inline]
    pub fn has(&self, k: usize, upper: bool) -> bool {
        (if upper { self.upper } else { self.lower }) >> k & 1 != 0
    }

    /// The bits set in both.
    pub fn and(self, other: AtBounds) -> AtBounds {
        AtBounds {
            lower: self.lower & other.lower,
            upper: self.upper & other.upper,
        }
    }

    /// The bits set in either.
    pub fn or(self, other: AtBounds) -> AtBounds {
        AtBounds {
            lower: self.lower | other.lower,
            upper: self.upper | other.upper,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bits_match_the_entrywise_compares() {
        let n = WORD;
        let lower: Vec<f64> = (0..n)
            .map(|j| if j % 5 == 0 { -1.0 } else { 0.0 })
            .collect();
        let upper: Vec<f64> = (0..n).map(|j| if j % 7 == 0 { 2.0 } else { 1.0 }).collect();
        let x: Vec<f64> = (0..n)
            .map(|j| match j % 3 {
                0 => lower[j],
                1 => upper[j],
                _ => 0.5,
            })
            .collect();
        let at = AtBounds::of(&x, &lower, &upper).expect("64 columns fit");
        for j in 0..n {
            assert_eq!(at.has(j, false), x[j] == lower[j], "lower bit {j}");
            assert_eq!(at.has(j, true), x[j] == upper[j], "upper bit {j}");
        }
        assert_eq!(at.lower.count_ones(), 22);
        assert!(AtBounds::of(&[0.0; WORD + 1], &[0.0; WORD + 1], &[1.0; WORD + 1]).is_none());
        let mut other = AtBounds::default();
        other.insert(63, true, false);
        other.insert(2, false, true);
        let both = at.or(other);
        assert!(both.has(63, false) && both.has(2, true));
        other.remove(63);
        assert!(!other.has(63, false) && other.has(2, true));
        assert_eq!(
            both.and(other),
            AtBounds {
                lower: 0,
                upper: 1 << 2
            }
        );
    }
}
