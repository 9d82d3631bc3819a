//! Reference LP/QP backend: clarabel (interior point), the cross-check for the
//! fast simplex path.
//!
//! Clarabel's form is min 1/2 x^T P x + q^T x s.t. A_c x + s = b_c, s in K. Ours maps as
//!   A x = b            -> rows of the zero cone,
//!   x_i <= upper_i     -> +e_i^T x + s = upper_i, s >= 0   (finite uppers only),
//!   x_i >= lower_i     -> -e_i^T x + s = -lower_i, s >= 0  (finite lowers only).
//! A is stored densely (structural zeros kept), so a later LP with the same shape and
//! the same finite-bound pattern reuses the factorised solver through `update_A`,
//! `update_b` and `update_q` instead of being set up again.

use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettings, DefaultSettingsBuilder, DefaultSolver, IPSolver, SolverStatus, SupportedConeT,
};
use serde_json::json;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

use super::{BoxLp, LpError, LpSolver, LpStatus};

/// Tolerances chosen so max force agrees with a simplex to ~1e-9 relative and
/// bounds to ~1e-7 absolute on the cat models (at 1e-8 the alpha = 1 bound LPs,
/// whose feasible set has no interior, err by ~1e-5).
pub const TOLERANCE: f64 = 1e-10;

/// Largest residual and relative gap at which a stalled ("almost solved") solve is
/// still accepted.
pub const ACCEPT: f64 = 1e-8;

/// What [`Clarabel::sibling`] makes new backends from (the stop flag), to be
/// shared across threads.
#[derive(Clone)]
pub struct Sibling(Option<Arc<AtomicBool>>);

impl Sibling {
    pub fn make(&self) -> Clarabel {
        Clarabel {
            stop: self.0.clone(),
            ..Clarabel::new()
        }
    }
}

/// The clarabel backend; keeps one solver for the last problem shape.
pub struct Clarabel {
    settings: DefaultSettings<f64>,
    cached: Option<Cached>,
    /// When set, every interior-point iteration reads it and a solve stops
    /// (`LpError::NotConverged`) once it is true: one iteration on a large QP
    /// takes a second, a whole solve many minutes.
    stop: Option<Arc<AtomicBool>>,
}

struct Cached {
    key: ShapeKey,
    solver: DefaultSolver<f64>,
}

/// What must match for a solver to be reused: sizes, which bounds are finite,
/// and whether the problem is an LP or a QP with a given diagonal.
#[derive(PartialEq)]
struct ShapeKey {
    m: usize,
    n: usize,
    finite_lower: Vec<bool>,
    finite_upper: Vec<bool>,
    p_diag: Option<Vec<u64>>,
}

impl Default for Clarabel {
    fn default() -> Self {
        Self::new()
    }
}

impl Clarabel {
    pub fn new() -> Self {
        let settings = DefaultSettingsBuilder::default()
            .verbose(false)
            .presolve_enable(false)
            .tol_gap_abs(TOLERANCE)
            .tol_gap_rel(TOLERANCE)
            .tol_feas(TOLERANCE)
            .tol_infeas_abs(TOLERANCE)
            .tol_infeas_rel(TOLERANCE)
            .tol_ktratio(1e-8)
            .max_iter(400)
            .build()
            .expect("valid clarabel settings");
        Clarabel {
            settings,
            cached: None,
            stop: None,
        }
    }

    /// A solver whose solves stop once `stop` is true (e.g. [`Control::flag`]).
    ///
    /// [`Control::flag`]: crate::control::Control::flag
    pub fn stopping_on(stop: Arc<AtomicBool>) -> Self {
        Clarabel {
            stop: Some(stop),
            ..Self::new()
        }
    }

    /// A new backend with this one's settings and stop flag and no cached
    /// solver: its answers do not depend on what this one solved before.
    pub fn sibling(&self) -> Sibling {
        Sibling(self.stop.clone())
    }

    /// Solves min 1/2 x^T diag(p) x + cost^T x under the same constraints as `lp`
    /// (p = None: the LP itself).
    pub fn solve_qp(
        &mut self,
        p_diag: Option<&[f64]>,
        lp: &BoxLp<'_>,
        x: &mut [f64],
    ) -> Result<LpStatus, LpError> {
        lp.check()?;
        let (m, n) = lp.a.shape();
        let key = ShapeKey {
            m,
            n,
            finite_lower: lp.lower.iter().map(|l| l.is_finite()).collect(),
            finite_upper: lp.upper.iter().map(|u| u.is_finite()).collect(),
            p_diag: p_diag.map(|p| p.iter().map(|v| v.to_bits()).collect()),
        };
        let (a_c, b_c, cones) = constraints(lp, &key);
        let reuse = self.cached.as_ref().is_some_and(|c| c.key == key);
        if reuse {
            let solver = &mut self.cached.as_mut().expect("checked").solver;
            let updated = solver
                .update_A(&a_c.nzval)
                .and_then(|_| solver.update_b(&b_c))
                .and_then(|_| solver.update_q(&lp.cost.to_vec()));
            if updated.is_err() {
                self.cached = None;
            }
        }
        if self.cached.as_ref().is_none_or(|c| c.key != key) {
            let p = match p_diag {
                Some(d) => diagonal(d),
                None => CscMatrix::zeros((n, n)),
            };
            let mut solver =
                DefaultSolver::new(&p, lp.cost, &a_c, &b_c, &cones, self.settings.clone())
                    .map_err(|e| LpError::Dimensions(e.to_string()))?;
            if let Some(stop) = &self.stop {
                let stop = stop.clone();
                solver.set_termination_callback(move |_| stop.load(Ordering::Relaxed));
            }
            self.cached = Some(Cached { key, solver });
        }
        let solver = &mut self.cached.as_mut().expect("set above").solver;
        solver.solve();
        let sol = &solver.solution;
        match sol.status {
            SolverStatus::Solved => {
                x.copy_from_slice(&sol.x);
                Ok(LpStatus::Optimal {
                    objective: sol.obj_val,
                })
            }
            SolverStatus::PrimalInfeasible => Ok(LpStatus::Infeasible),
            SolverStatus::DualInfeasible => Ok(LpStatus::Unbounded),
            // Stalled just short of the 1e-10 targets (typical on the interior-free
            // alpha = 1 bound LPs): accept only if residuals and gap meet ACCEPT.
            SolverStatus::AlmostSolved
                if sol.r_prim <= ACCEPT
                    && sol.r_dual <= ACCEPT
                    && (sol.obj_val - sol.obj_val_dual).abs()
                        <= ACCEPT * (1.0 + sol.obj_val.abs()) =>
            {
                x.copy_from_slice(&sol.x);
                Ok(LpStatus::Optimal {
                    objective: sol.obj_val,
                })
            }
            other => Err(LpError::NotConverged(format!(
                "clarabel status {other:?} after {} iterations (primal residual {:e}, dual {:e})",
                sol.iterations, sol.r_prim, sol.r_dual
            ))),
        }
    }
}

impl LpSolver for Clarabel {
    fn solve(&mut self, _slot: usize, lp: &BoxLp<'_>, x: &mut [f64]) -> Result<LpStatus, LpError> {
        self.solve_qp(None, lp, x)
    }

    fn describe(&self) -> serde_json::Value {
        json!({
            "name": "clarabel",
            "version": "0.11",
            "method": "interior point",
            "tolerance": TOLERANCE,
            "presolve": false,
        })
    }
}

/// Stacks [A; I_upper; -I_lower] in CSC with A dense, and the matching b and cones.
fn constraints(
    lp: &BoxLp<'_>,
    key: &ShapeKey,
) -> (CscMatrix<f64>, Vec<f64>, Vec<SupportedConeT<f64>>) {
    let (m, n) = lp.a.shape();
    let n_up = key.finite_upper.iter().filter(|f| **f).count();
    let n_lo = key.finite_lower.iter().filter(|f| **f).count();
    let rows = m + n_up + n_lo;
    let mut colptr = Vec::with_capacity(n + 1);
    let mut rowval = Vec::with_capacity(m * n + n_up + n_lo);
    let mut nzval = Vec::with_capacity(m * n + n_up + n_lo);
    // Row index of variable i's upper/lower bound row.
    let mut up_row = m;
    let mut lo_row = m + n_up;
    colptr.push(0);
    for i in 0..n {
        for r in 0..m {
            rowval.push(r);
            nzval.push(lp.a[(r, i)]);
        }
        if key.finite_upper[i] {
            rowval.push(up_row);
            nzval.push(1.0);
            up_row += 1;
        }
        if key.finite_lower[i] {
            rowval.push(lo_row);
            nzval.push(-1.0);
            lo_row += 1;
        }
        colptr.push(rowval.len());
    }
    let mut b = lp.b.to_vec();
    b.extend((0..n).filter(|&i| key.finite_upper[i]).map(|i| lp.upper[i]));
    b.extend(
        (0..n)
            .filter(|&i| key.finite_lower[i])
            .map(|i| -lp.lower[i]),
    );
    let mut cones = vec![SupportedConeT::ZeroConeT(m)];
    if n_up + n_lo > 0 {
        cones.push(SupportedConeT::NonnegativeConeT(n_up + n_lo));
    }
    (CscMatrix::new(rows, n, colptr, rowval, nzval), b, cones)
}

fn diagonal(d: &[f64]) -> CscMatrix<f64> {
    let n = d.len();
    CscMatrix::new(n, n, (0..=n).collect(), (0..n).collect(), d.to_vec())
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::DMatrix;

    /// min -x0 - x1 s.t. x0 + 2 x1 = 2, 0 <= x <= 1: optimum x = (1, 0.5), objective -1.5.
    #[test]
    fn solves_small_lp_and_reuses_solver() {
        let a = DMatrix::from_row_slice(1, 2, &[1.0, 2.0]);
        let mut s = Clarabel::new();
        let mut x = [0.0; 2];
        for (b, want) in [(2.0, -1.5), (1.0, -1.0), (3.0, -2.0)] {
            let lp = BoxLp {
                a: &a,
                b: &[b],
                cost: &[-1.0, -1.0],
                lower: &[0.0; 2],
                upper: &[1.0; 2],
            };
            match s.solve(0, &lp, &mut x).unwrap() {
                LpStatus::Optimal { objective } => {
                    assert!((objective - want).abs() < 1e-8, "b={b}: {objective}")
                }
                other => panic!("{other:?}"),
            }
            assert!(lp.violation(&x) < 1e-8);
        }
        let lp = BoxLp {
            a: &a,
            b: &[4.0],
            cost: &[-1.0, -1.0],
            lower: &[0.0; 2],
            upper: &[1.0; 2],
        };
        assert_eq!(s.solve(0, &lp, &mut x).unwrap(), LpStatus::Infeasible);
    }

    /// min 1/2 (x0^2 + x1^2) s.t. x0 + x1 = 1: x = (0.5, 0.5).
    #[test]
    fn solves_diagonal_qp() {
        let a = DMatrix::from_row_slice(1, 2, &[1.0, 1.0]);
        let lp = BoxLp {
            a: &a,
            b: &[1.0],
            cost: &[0.0; 2],
            lower: &[0.0; 2],
            upper: &[1.0; 2],
        };
        let mut x = [0.0; 2];
        Clarabel::new()
            .solve_qp(Some(&[1.0, 1.0]), &lp, &mut x)
            .unwrap();
        assert!((x[0] - 0.5).abs() < 1e-8 && (x[1] - 0.5).abs() < 1e-8);
    }
}
