//! A sweep that reports each bound's range over directions instead of its
//! value per direction (the motion map's reduction): per selected muscle j and
//! alpha, min_d and max_d of lower_j(d) and of upper_j(d). A bound LP whose
//! value cannot move either end of its range so far is not solved. With x any
//! activation that produces the direction's force at this alpha,
//!
//!   lo_j <= lower_j(d) <= x_j     and     x_j <= upper_j(d) <= hi_j,
//!
//! so lower_j(d) cannot raise the greatest lower bound when some such x has x_j
//! at or below it, nor lower the least when that is lo_j already (upper_j(d)
//! likewise). The x known at (d, alpha): each bound LP's optimum there, and
//! the larger alphas' points carried down by convexity: with a0 = 0 an
//! activation (of zero force), x at force t along d gives (s/t) x at force s,
//! the max-force optimum (t = c(d)) first. Under activation floors only the
//! alpha's own optima count.
//!
//! A bound LP that ends optimal while its range's other end (the least lower
//! or greatest upper bound, which no known point can settle) is off its limit
//! leaves a certificate for the next directions: with y its dual and
//! r = c - A^T y for its cost c = +-e_j, weak duality gives, for every b,
//!
//!   min { c^T x : A x = b, lo <= x <= hi }  >=  y^T b + sum_i min(r_i lo_i, r_i hi_i),
//!
//! a plane under lower_j (over upper_j, from c = -e_j) that touches it at the
//! LP's own b. Where that plane puts the bound inside its range, the bound LP
//! is not solved.
//!
//! Where zero force is feasible, a chunk first finds every direction's max
//! force and walks the vertices of those force points' hull (`cover`) before
//! the other directions: once it has, no other direction can raise a greatest
//! lower bound or lower a least upper one, so there a bound LP is solved only
//! while the range's other end is off its limit, and a direction with no such
//! end left is not walked at all.
//!
//! The ranges prune more the more directions they have seen, so a ranges
//! sweep takes its directions in chunks of `RANGES_CHUNK`, not `SWEEP_CHUNK`
//! (a motion map's threads share out its frames). Each chunk keeps its own
//! ranges and the merge takes the least of the least values and the greatest of
//! the greatest, so which LPs are solved depends on the chunk alone: the same
//! numbers for any thread count or split of the job. A value enters its range
//! when its alpha ends `Ok`, as the ranges count only such alphas.

use super::map::{DirectionStatus, Vectormap};
use super::spec::SweepSpec;
use crate::feasibility::problem::ForceProblem;
use crate::lp::LpSolver;

/// Values per (muscle, alpha) range: the least and greatest lower bound, then
/// the least and greatest upper bound.
pub const RANGE_VALUES: usize = 4;

/// Directions one solver takes in order in a ranges sweep (fixed, so the
/// numbers do not depend on the thread count).
pub const RANGES_CHUNK: usize = 4096;

/// A chunk's ranges so far and the box around the activations known at the
/// (direction, alpha) being walked.
pub(super) struct Ranges {
    n_sel: usize,
    /// Per `(ai * n_sel + mi) * RANGE_VALUES` (alpha-major, as a direction's
    /// bounds are laid out), as `RANGE_VALUES` says; +inf (least) and -inf
    /// (greatest) before any value.
    values: Vec<f64>,
    /// Per muscle, the least and greatest x_j over the activations known at
    /// this direction and alpha (+inf and -inf when none is).
    least: Vec<f64>,
    most: Vec<f64>,
    /// The force along d those activations produce, N.
    force: f64,
    /// Per alpha, whether every hull vertex walked so far (`cover`) ended
    /// that alpha `Ok`: its range's values count all the vertices.
    vertices_ok: Vec<bool>,
    /// Whether the walk is past the hull's vertices: the greatest lower and
    /// least upper bounds of the alphas `vertices_ok` can no longer move.
    inside_hull: bool,
    /// Inside the hull, per covered alpha the bounds (selected muscle,
    /// upper) whose other range end (least lower, greatest upper) was off its
    /// limit on entering: the only ones a direction there can move.
    open: Vec<Option<Vec<(usize, bool)>>>,
    /// Per bound `2 (ai * n_sel + mi) + upper`, its certificate's (y, h) in
    /// `m + 1` values, g(b) = y^T b + h, where `certified` (see the module's doc).
    certificates: Vec<f64>,
    certified: Vec<bool>,
    /// The rows m, and room for a dual y.
    m: usize,
    y: Vec<f64>,
    /// Bound LPs not solved because their value could not move a range.
    pub(super) pruned: u64,
}

impl Ranges {
    /// Empty ranges for `spec`'s muscles and alphas on problem `p`.
    pub(super) fn new(p: &ForceProblem, spec: &SweepSpec) -> Self {
        let (n, m, n_sel) = (p.n_muscles(), p.n_dofs(), spec.muscles.len());
        let n_bounds = 2 * n_sel * spec.alphas.len();
        let empty = [f64::INFINITY, f64::NEG_INFINITY];
        Ranges {
            n_sel,
            values: empty.repeat(2 * n_sel * spec.alphas.len()),
            least: vec![f64::INFINITY; n],
            most: vec![f64::NEG_INFINITY; n],
            force: 0.0,
            vertices_ok: vec![true; spec.alphas.len()],
            inside_hull: false,
            open: Vec::new(),
            certificates: vec![0.0; n_bounds * (m + 1)],
            certified: vec![false; n_bounds],
            m,
            y: vec![0.0; m],
            pruned: 0,
        }
    }

    /// A hull vertex's alpha `ai` ended with `status`.
    pub(super) fn vertex_walked(&mut self, ai: usize, status: DirectionStatus) {
        self.vertices_ok[ai] &= status == DirectionStatus::Ok;
    }

    /// The walk has passed every hull vertex (`cover`). The first call notes,
    /// per covered alpha, the open bounds of the selected `muscles` (limits
    /// `lower` and `upper`); later calls do nothing.
    pub(super) fn enter_hull(&mut self, muscles: &[usize], lower: &[f64], upper: &[f64]) {
        if self.inside_hull {
            return;
        }
        self.inside_hull = true;
        self.open = (0..self.vertices_ok.len())
            .map(|ai| {
                let at = ai * self.n_sel * RANGE_VALUES;
                let block = &self.values[at..at + self.n_sel * RANGE_VALUES];
                let ends = block.chunks_exact(RANGE_VALUES).zip(muscles).enumerate();
                self.covered(ai).then(|| {
                    ends.flat_map(|(mi, (v, &j))| {
                        [(mi, false, v[0] > lower[j]), (mi, true, v[3] < upper[j])]
                    })
                    .filter_map(|(mi, up, open)| open.then_some((mi, up)))
                    .collect()
                })
            })
            .collect();
    }

    /// The bounds of alpha `ai` that a direction inside the hull can move
    /// (`enter_hull`); None outside it or where the alpha is not covered.
    pub(super) fn open_bounds(&self, ai: usize) -> Option<&[(usize, bool)]> {
        self.open.get(ai)?.as_deref()
    }

    /// Whether alpha `ai`'s greatest lower and least upper bounds are final.
    fn covered(&self, ai: usize) -> bool {
        self.inside_hull && self.vertices_ok[ai]
    }

    /// Whether no bound at alpha `ai` of a direction inside the hull can move
    /// a range: the alpha is covered and each of its open bounds
    /// (`enter_hull`) has its other end at its limit by now (least lower
    /// bound at `lower`, greatest upper at `upper`, of the selected `muscles`;
    /// an end at its limit stays there).
    pub(super) fn alpha_settled(
        &self,
        ai: usize,
        muscles: &[usize],
        lower: &[f64],
        upper: &[f64],
    ) -> bool {
        self.open_bounds(ai).is_some_and(|open| {
            open.iter().all(|&(mi, up)| {
                let (at, j) = ((ai * self.n_sel + mi) * RANGE_VALUES, muscles[mi]);
                if up {
                    self.values[at + 3] >= upper[j]
                } else {
                    self.values[at] <= lower[j]
                }
            })
        })
    }

    /// Whether every alpha is settled (`alpha_settled`).
    pub(super) fn settled(&self, muscles: &[usize], lower: &[f64], upper: &[f64]) -> bool {
        (0..self.vertices_ok.len()).all(|ai| self.alpha_settled(ai, muscles, lower, upper))
    }

    /// A new direction: its max-force optimum `x` at force `c` (N).
    pub(super) fn start_direction(&mut self, x: &[f64], c: f64) {
        self.least.copy_from_slice(x);
        self.most.copy_from_slice(x);
        self.force = c;
    }

    /// The next alpha of the direction, at force `s` along d: the activations
    /// known at the larger force t carried down to (s/t) x when a = 0 is an
    /// activation (`zero_activation`), forgotten otherwise.
    pub(super) fn start_alpha(&mut self, s: f64, zero_activation: bool) {
        if zero_activation && self.force > 0.0 {
            let r = s / self.force;
            for (lo, hi) in self.least.iter_mut().zip(&mut self.most) {
                (*lo, *hi) = (r * *lo, r * *hi);
            }
        } else {
            self.least.fill(f64::INFINITY);
            self.most.fill(f64::NEG_INFINITY);
        }
        self.force = s;
    }

    /// Adds a bound LP's optimum at this direction and alpha (comparisons
    /// rather than f64::min and max: x has no NaN, and these vectorise).
    pub(super) fn add_point(&mut self, x: &[f64]) {
        for ((lo, hi), &v) in self.least.iter_mut().zip(&mut self.most).zip(x) {
            *lo = if v < *lo { v } else { *lo };
            *hi = if v > *hi { v } else { *hi };
        }
    }

    /// Whether selected muscle `mi` (the model's `j`) has its lower (`upper`:
    /// upper) bound at alpha index `ai` and right-hand side `b` inside the
    /// range so far, whatever it is; `limit` is the muscle's lower (upper)
    /// limit. Inside the hull, the greatest lower (least upper) end is final;
    /// the other end, when off its limit, by a certificate.
    #[allow(clippy::too_many_arguments)]
    pub(super) fn cannot_move(
        &self,
        ai: usize,
        mi: usize,
        j: usize,
        upper: bool,
        limit: f64,
        b: &[f64],
    ) -> bool {
        let at = (ai * self.n_sel + mi) * RANGE_VALUES + if upper { 2 } else { 0 };
        let (least, greatest) = (self.values[at], self.values[at + 1]);
        let covered = self.covered(ai);
        let bound = 2 * (ai * self.n_sel + mi) + usize::from(upper);
        if upper {
            (covered || self.most[j] >= least)
                && (greatest >= limit || self.plane(bound, b).is_some_and(|g| -g <= greatest))
        } else {
            (covered || self.least[j] <= greatest)
                && (least <= limit || self.plane(bound, b).is_some_and(|g| g >= least))
        }
    }

    /// g(b) of bound `bound`'s certificate, if it has one: at most the LP's
    /// optimum at b (min a_j; for an upper bound min -a_j).
    fn plane(&self, bound: usize, b: &[f64]) -> Option<f64> {
        if !self.certified[bound] {
            return None;
        }
        let c = &self.certificates[bound * (self.m + 1)..(bound + 1) * (self.m + 1)];
        let yb: f64 = c[..self.m].iter().zip(b).map(|(y, b)| y * b).sum();
        Some(yb + c[self.m])
    }

    /// After bound LP `slot` (selected muscle `mi`, the model's `j`, at alpha
    /// `ai`, cost `cost`) ended optimal: keeps its certificate from the
    /// solver's dual while the range's other end is off its limit.
    #[allow(clippy::too_many_arguments)]
    pub(super) fn keep_certificate(
        &mut self,
        ai: usize,
        mi: usize,
        j: usize,
        upper: bool,
        p: &ForceProblem,
        solver: &dyn LpSolver,
        slot: usize,
        cost: &[f64],
    ) {
        let at = (ai * self.n_sel + mi) * RANGE_VALUES;
        let open = if upper {
            self.values[at + 3] < p.upper[j]
        } else {
            self.values[at] > p.lower[j]
        };
        let bound = 2 * (ai * self.n_sel + mi) + usize::from(upper);
        if !open || !solver.duals(slot, cost, &mut self.y) {
            return;
        }
        // h = sum_i min(r_i lo_i, r_i hi_i), r_i = c_i - A_i^T y (A column-major).
        let m = self.m;
        let columns = p.a.as_slice().chunks_exact(m);
        let h: f64 = columns
            .zip(cost)
            .zip(p.lower.iter().zip(&p.upper))
            .map(|((a_i, &c), (&lo, &hi))| {
                let r = c - a_i.iter().zip(&self.y).map(|(a, y)| a * y).sum::<f64>();
                (r * lo).min(r * hi)
            })
            .sum();
        let c = &mut self.certificates[bound * (m + 1)..(bound + 1) * (m + 1)];
        c[..m].copy_from_slice(&self.y);
        c[m] = h;
        self.certified[bound] = h.is_finite() && self.y.iter().all(|y| y.is_finite());
    }

    /// Takes alpha index `ai`'s bounds of this direction, `bounds[2 mi + upper]`
    /// (NaN where not solved), into the ranges when its status is `Ok`.
    pub(super) fn commit(&mut self, ai: usize, status: DirectionStatus, bounds: &[f64]) {
        if status != DirectionStatus::Ok {
            return;
        }
        let at = ai * self.n_sel * RANGE_VALUES;
        let block = &mut self.values[at..at + self.n_sel * RANGE_VALUES];
        // A NaN compares false: the range stays.
        for (range, &v) in block.chunks_exact_mut(2).zip(bounds) {
            range[0] = if v < range[0] { v } else { range[0] };
            range[1] = if v > range[1] { v } else { range[1] };
        }
    }

    /// Merges another chunk's ranges into these (least of least, greatest of
    /// greatest).
    pub(super) fn merge(&mut self, other: &Ranges) {
        for (pair, theirs) in self.values.chunks_mut(2).zip(other.values.chunks(2)) {
            pair[0] = pair[0].min(theirs[0]);
            pair[1] = pair[1].max(theirs[1]);
        }
        self.pruned += other.pruned;
    }
}

/// A ranges sweep's outcome (`ranges_in_order`).
#[derive(Debug, Clone, PartialEq)]
pub struct RangeSweep {
    /// The vectormap without its per-direction bounds: `lower` and `upper`
    /// are empty.
    pub map: Vectormap,
    /// Per `(mi * n_alphas + ai) * RANGE_VALUES`: min_d and max_d of the
    /// lower bound, then of the upper bound, over the directions where alpha
    /// ai is `Ok`; NaN where none is.
    pub ranges: Vec<f64>,
    /// Bound LPs not solved because their value could not move a range.
    pub pruned: u64,
    /// Of the map's `lp_count`, the max-force LPs solved a second time, to
    /// walk the bounds of a direction after the first pass found every
    /// direction's max force (`cover`).
    pub peaks_resolved: u64,
}

impl RangeSweep {
    pub(super) fn new(map: Vectormap, ranges: Ranges, peaks_resolved: u64) -> Self {
        let (n_sel, n_a) = (ranges.n_sel, map.alphas.len());
        let mut out = vec![f64::NAN; ranges.values.len()];
        for ai in 0..n_a {
            for mi in 0..n_sel {
                let from = (ai * n_sel + mi) * RANGE_VALUES;
                let to = (mi * n_a + ai) * RANGE_VALUES;
                for b in [0, 2] {
                    let (lo, hi) = (ranges.values[from + b], ranges.values[from + b + 1]);
                    if lo <= hi {
                        (out[to + b], out[to + b + 1]) = (lo, hi);
                    }
                }
            }
        }
        RangeSweep {
            map,
            ranges: out,
            pruned: ranges.pruned,
            peaks_resolved,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::feasibility::ActivationLimits;
    use crate::lp::clarabel::Clarabel;
    use crate::lp::simplex::Simplex;
    use crate::lp::{BoxLp, LpStatus};
    use crate::model::synthetic::synthetic_limb;
    use crate::numerics::splitmix::SplitMix64;

    /// A bound LP's certificate (from the simplex's dual) is a plane under
    /// min a_j (over max a_j) at every b = A x with x in the box, by clarabel's
    /// LPs to 1e-7, and touches it at the LP's own b.
    #[test]
    fn certificates_bound_the_lp_everywhere_and_touch_it_at_their_b() {
        let model = synthetic_limb(7, 5, 14);
        let p = ForceProblem::new(&model, &ActivationLimits::default()).unwrap();
        let (m, n) = (p.n_dofs(), p.n_muscles());
        let spec = SweepSpec {
            alphas: vec![1.0],
            muscles: (0..n).collect(),
        };
        let mut rng = SplitMix64::new(3);
        let point = |rng: &mut SplitMix64| -> Vec<f64> {
            let x: Vec<f64> = (0..n).map(|_| rng.next_f64()).collect();
            (0..m)
                .map(|i| (0..n).map(|j| p.a[(i, j)] * x[j]).sum())
                .collect()
        };
        let (mut simplex, mut reference) = (Simplex::new(), Clarabel::new());
        let optimum = |solver: &mut dyn LpSolver, b: &[f64], cost: &[f64]| -> f64 {
            let lp = BoxLp {
                a: &p.a,
                b,
                cost,
                lower: &p.lower,
                upper: &p.upper,
            };
            let mut x = vec![0.0; n];
            assert!(matches!(
                solver.solve(0, &lp, &mut x),
                Ok(LpStatus::Optimal { .. })
            ));
            cost.iter().zip(&x).map(|(c, x)| c * x).sum()
        };
        for (mi, upper) in [(0, false), (3, true), (9, false), (13, true)] {
            let mut r = Ranges::new(&p, &spec);
            // The other range end is open: no value yet.
            let mut cost = vec![0.0; n];
            cost[mi] = if upper { -1.0 } else { 1.0 };
            let b0 = point(&mut rng);
            let at_b0 = optimum(&mut simplex, &b0, &cost);
            r.keep_certificate(0, mi, mi, upper, &p, &simplex, 0, &cost);
            let bound = 2 * mi + usize::from(upper);
            let g0 = r.plane(bound, &b0).expect("a certificate");
            assert!((g0 - at_b0).abs() <= 1e-9, "at its b: {g0} vs {at_b0}");
            for _ in 0..20 {
                let b = point(&mut rng);
                let (g, lp) = (
                    r.plane(bound, &b).unwrap(),
                    optimum(&mut reference, &b, &cost),
                );
                assert!(
                    g <= lp + 1e-7,
                    "muscle {mi} upper {upper}: plane {g} above {lp}"
                );
            }
        }
    }
}
