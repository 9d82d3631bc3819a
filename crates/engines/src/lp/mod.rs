//! Linear programs in the one form every analysis here needs:
//!
//! minimise cost^T x  subject to  A x = b,  lower <= x <= upper,
//!
//! with few equality rows (the dofs), box bounds (activations) and, in sweeps,
//! only b or the cost changing from one LP to the next. `LpSolver` is the one
//! interface; `clarabel` is the reference backend, `simplex` the fast one.

pub mod at_bounds;
pub(crate) mod avx2;
pub mod choice;
pub mod clarabel;
pub mod dense;
pub mod fallback;
pub mod parametric;
pub mod simplex;

use nalgebra::DMatrix;

pub use at_bounds::AtBounds;

/// One LP: min cost^T x s.t. A x = b, lower <= x <= upper (upper may be +inf).
#[derive(Debug, Clone, Copy)]
pub struct BoxLp<'a> {
    pub a: &'a DMatrix<f64>,
    pub b: &'a [f64],
    pub cost: &'a [f64],
    pub lower: &'a [f64],
    pub upper: &'a [f64],
}

/// How an LP ended when the solver finished normally.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum LpStatus {
    /// An optimum was found and written to the caller's `x`.
    Optimal { objective: f64 },
    /// No x satisfies the constraints.
    Infeasible,
    /// The objective is unbounded below.
    Unbounded,
}

/// The solver could not decide the LP; the result must not be trusted.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum LpError {
    #[error("LP solver did not converge: {0}")]
    NotConverged(String),
    #[error("LP has inconsistent dimensions: {0}")]
    Dimensions(String),
}

/// A reusable LP solver. `slot` names the LP's role within a sweep (e.g. "upper
/// bound of muscle 7 at alpha 0.9"); a warm-starting solver keeps per-slot state
/// so that the next LP in the same slot starts from the last one's basis.
/// Solvers without warm starts ignore it.
pub trait LpSolver: Send {
    /// Solves `lp`, writing the optimal x into `x` (length = columns of A).
    fn solve(&mut self, slot: usize, lp: &BoxLp<'_>, x: &mut [f64]) -> Result<LpStatus, LpError>;

    /// Solves `lp` like `solve`, for sweeps where only b moves. The caller promises
    /// that the last LP solved in `slot` (if any) had bitwise the same A, cost and
    /// bounds as `lp`, and the same of each of `seeds`' last LPs: slots of related
    /// LPs (e.g. the same bound at a neighbouring alpha) whose bases may fit `lp`
    /// too, the likeliest first. A warm-starting solver can then skip comparing the
    /// data and start from any of these bases. `sibling`: a slot whose last LP had
    /// the same A and bounds but another cost, e.g. another muscle's bound in the
    /// same direction and alpha, for a slot that has no basis of its own yet; with
    /// the same b too, its optimal basis is a primal feasible start. The sibling's
    /// LP may also have had more columns, A's first (the direction's max-force LP
    /// on [A | -tau_d] for its first bound LP): its basis on A's columns is then
    /// the start. The default ignores the promise, the seeds and the sibling.
    fn resolve_b(
        &mut self,
        slot: usize,
        seeds: &[usize],
        sibling: Option<usize>,
        lp: &BoxLp<'_>,
        x: &mut [f64],
    ) -> Result<LpStatus, LpError> {
        let _ = (seeds, sibling);
        self.solve(slot, lp, x)
    }

    /// Name and settings, for provenance.
    fn describe(&self) -> serde_json::Value;

    /// Which entries of the x that the last `solve` or `resolve_b` wrote (when it
    /// returned `Optimal`, for at most `at_bounds::WORD` columns) are exactly at
    /// their bounds, if the solver knows that without comparing x; None otherwise,
    /// and after any other outcome. The default knows nothing.
    fn at_bounds(&self) -> Option<AtBounds> {
        None
    }

    /// Whether the x that the last `solve` or `resolve_b` wrote (when it returned
    /// `Optimal`) is a vertex: each non-basic entry exactly at a bound, as a
    /// simplex gives, which the closed forms built on the optimal basis
    /// (`feasibility::face`) need. The default: not known to be.
    fn vertex(&self) -> bool {
        false
    }

    /// Writes to `y` (length = rows of A) the dual y^T = c_B^T B^-1 of the
    /// final basis of the last LP solved in `slot`, whose cost was `cost`;
    /// false, leaving `y` as it was, if the solver has none (no basis, or
    /// another solver answered). Any y gives a lower bound on the LP's
    /// optimum by weak duality (`feasibility::vectormap` uses it so); this one
    /// makes it tight at the LP's own b.
    fn duals(&self, slot: usize, cost: &[f64], y: &mut [f64]) -> bool {
        let _ = (slot, cost, y);
        false
    }

    /// How many LPs were handed to a fallback solver (0 for solvers without one).
    fn fallbacks(&self) -> u64 {
        0
    }
}

impl BoxLp<'_> {
    /// Checks dimensions once, so backends can index without surprises.
    pub fn check(&self) -> Result<(), LpError> {
        let (m, n) = self.a.shape();
        let ok = self.b.len() == m
            && self.cost.len() == n
            && self.lower.len() == n
            && self.upper.len() == n;
        if ok {
            Ok(())
        } else {
            Err(LpError::Dimensions(format!(
                "A is {m}x{n}, b {}, cost {}, lower {}, upper {}",
                self.b.len(),
                self.cost.len(),
                self.lower.len(),
                self.upper.len()
            )))
        }
    }

    /// Largest violation of A x = b and of the bounds, for checking solutions.
    pub fn violation(&self, x: &[f64]) -> f64 {
        let xv = nalgebra::DVector::from_column_slice(x);
        let r = self.a * &xv - nalgebra::DVector::from_column_slice(self.b);
        let eq = r.amax();
        let bounds = (0..x.len())
            .map(|i| (self.lower[i] - x[i]).max(x[i] - self.upper[i]).max(0.0))
            .fold(0.0, f64::max);
        eq.max(bounds)
    }
}
