//! The slot numbers of a direction's LPs, under which a warm-starting solver
//! keeps each LP's basis from one direction to the next, and their inverse.

/// Slot numbers of the LPs of one direction (for warm-starting solvers):
/// `MAX_FORCE_SLOT` the max-force LP, then the bound LPs, then the min-force LP.
pub(super) const MAX_FORCE_SLOT: usize = 0;

/// The slot of the bound LP of selected muscle `mi` at alpha index `ai`.
pub(super) fn bound_slot(ai: usize, mi: usize, n_sel: usize, upper: bool) -> usize {
    1 + 2 * (ai * n_sel + mi) + usize::from(upper)
}

/// The min-force LP's slot, after every bound LP's.
pub(super) fn min_force_slot(n_alphas: usize, n_sel: usize) -> usize {
    bound_slot(n_alphas, 0, n_sel, false)
}

/// Which LP of a direction a sweep solves in a slot (the inverse of the slot
/// numbering above), for accounting per kind of LP (`benches/lp.rs`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SweepLp {
    MaxForce,
    /// The min (`upper` false) or max of selected muscle `muscle` at alpha index `alpha`.
    Bound {
        alpha: usize,
        muscle: usize,
        upper: bool,
    },
    MinForce,
    /// A slot the sweep does not use (the zero-force LPs of its set-up: no warm start).
    Other,
}

impl SweepLp {
    /// The LP in `slot` of a sweep with `n_alphas` alphas and `n_sel` selected muscles.
    pub fn of_slot(slot: usize, n_alphas: usize, n_sel: usize) -> Self {
        let bounds = 2 * n_alphas * n_sel;
        match slot {
            MAX_FORCE_SLOT => SweepLp::MaxForce,
            s if s <= bounds => SweepLp::Bound {
                alpha: (s - 1) / 2 / n_sel,
                muscle: (s - 1) / 2 % n_sel,
                upper: (s - 1) % 2 == 1,
            },
            s if s == min_force_slot(n_alphas, n_sel) => SweepLp::MinForce,
            _ => SweepLp::Other,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `SweepLp::of_slot` inverts the slot numbering of a direction's LPs.
    #[test]
    fn slot_roles_invert_the_numbering() {
        let (n_alphas, n_sel) = (3, 5);
        assert_eq!(
            SweepLp::of_slot(MAX_FORCE_SLOT, n_alphas, n_sel),
            SweepLp::MaxForce
        );
        let mut seen = std::collections::BTreeSet::new();
        for alpha in 0..n_alphas {
            for muscle in 0..n_sel {
                for upper in [false, true] {
                    let slot = bound_slot(alpha, muscle, n_sel, upper);
                    assert!(seen.insert(slot), "slot {slot} used twice");
                    let role = SweepLp::Bound {
                        alpha,
                        muscle,
                        upper,
                    };
                    assert_eq!(SweepLp::of_slot(slot, n_alphas, n_sel), role);
                }
            }
        }
        let min = min_force_slot(n_alphas, n_sel);
        assert_eq!(SweepLp::of_slot(min, n_alphas, n_sel), SweepLp::MinForce);
        assert_eq!(SweepLp::of_slot(min + 1, n_alphas, n_sel), SweepLp::Other);
        assert_eq!(
            SweepLp::of_slot(usize::MAX, n_alphas, n_sel),
            SweepLp::Other
        );
    }
}
