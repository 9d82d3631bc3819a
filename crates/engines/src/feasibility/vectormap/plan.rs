//! What a sweep learns once, at zero force, to spare bound LPs in every
//! direction.

use nalgebra::DVector;

use super::lps::{Workspace, activation_bound, zero_force_feasible};
use super::spec::SweepSpec;
use crate::control::{Cancelled, Control};
use crate::feasibility::problem::ForceProblem;
use crate::lp::at_bounds::WORD;
use crate::lp::{AtBounds, LpSolver};

/// How the bound LPs of a direction are walked: alphas from the largest down, and,
/// per selected muscle, whether its min (max) over the activations that produce
/// zero force reaches its lower (upper) limit.
///
/// With F(s) = {a : A a = s b1, lo <= a <= hi}, convexity gives, for 0 <= s <= t,
///   F(s) ⊇ (s/t) F(t) + (1 - s/t) F(0),
/// so the bound v(s) = min over F(s) of a_j is at most (s/t) v(t) + (1 - s/t) v(0).
/// When v(t) = lo_j and v(0) = lo_j, then v(s) = lo_j exactly (likewise the max at
/// hi_j): once a bound reaches its limit at some alpha, it is at that limit for every
/// smaller alpha, and those LPs need not be solved (most minima are 0 well below
/// alpha = 1; many maxima are 1).
pub(super) struct BoundPlan {
    /// Alpha indices by decreasing alpha.
    pub(super) descending: Vec<usize>,
    /// Whether zero force is feasible (then c_min = 0 everywhere, no LP needed).
    pub(super) zero_feasible: bool,
    /// Per muscle j (bit j % 64 of word j / 64): whether its min (`lower`) or max
    /// (`upper`) at zero force is at lo_j (hi_j); not for muscles without bounds in
    /// the sweep.
    pub(super) at_rest: Vec<AtBounds>,
    /// Whether a = 0 is within the activation limits (no muscle has a floor),
    /// an activation of zero force towards which a ranges sweep carries its
    /// points from one alpha to the next.
    pub(super) zero_activation: bool,
}

impl BoundPlan {
    /// Solves the 2 n_sel LPs at zero force (b = 0) with `solver`, without warm
    /// starts. A failed or infeasible LP only disables the shortcut for its bound.
    /// Checks `control` before each.
    pub(super) fn new(
        p: &ForceProblem,
        spec: &SweepSpec,
        solver: &mut dyn LpSolver,
        control: &Control,
    ) -> Result<Self, Cancelled> {
        let mut descending: Vec<usize> = (0..spec.alphas.len()).collect();
        descending.sort_by(|&a, &b| spec.alphas[b].total_cmp(&spec.alphas[a]));
        let mut ws = Workspace::new(p);
        let zero = DVector::zeros(p.n_dofs());
        let mut at_rest = vec![AtBounds::default(); p.n_muscles().div_ceil(WORD)];
        // A failed check solves c_min LPs that were not needed: numbers stay right.
        let zero_feasible = zero_force_feasible(p, solver).unwrap_or(false);
        for &j in &spec.muscles {
            for upper in [false, true] {
                control.check()?;
                let limit = if upper { p.upper[j] } else { p.lower[j] };
                let bound =
                    activation_bound(p, &zero, 0.0, 0.0, j, upper, usize::MAX, solver, &mut ws);
                let at = matches!(bound, Ok(Some(v)) if v == limit);
                at_rest[j / WORD].insert(j % WORD, at && !upper, at && upper);
            }
        }
        let zero_activation = p.lower.iter().all(|&lo| lo == 0.0);
        Ok(BoundPlan {
            descending,
            zero_feasible,
            at_rest,
            zero_activation,
        })
    }
}
