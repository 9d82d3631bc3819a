//! The static-optimization problem min sum a^p over the feasible set as a
//! power-cone program (clarabel): the fallback of the motion optimum for
//! p != 2 and the unit tests' independent reference.

use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettingsBuilder, DefaultSolver, IPSolver, SolverStatus, SupportedConeT,
};
use nalgebra::{DMatrix, DVector};

use super::problem::ForceProblem;

/// min sum a_j^p s.t. A a = tau, lo <= a <= hi as a conic program for
/// clarabel's interior point (where the dual Newton of
/// [`super::motion`] stalls for p != 2, and its unit tests' reference): variables (a, t),
/// min sum t_j with (t_j, 1, a_j) in the power cone t^(1/p) 1^(1-1/p) >=
/// |a_j|, i.e. t_j >= a_j^p.
pub fn min_power_conic(p: &ForceProblem, tau: &DVector<f64>, exponent: f64) -> Option<Vec<f64>> {
    let (m, n) = p.a.shape();
    // Rows: m equalities, n upper, n lower, then 3 per power cone.
    let rows = m + 2 * n + 3 * n;
    let mut dense = DMatrix::<f64>::zeros(rows, 2 * n);
    let mut b = vec![0.0; rows];
    dense.view_mut((0, 0), (m, n)).copy_from(&p.a);
    b[..m].copy_from_slice(tau.as_slice());
    for j in 0..n {
        (dense[(m + j, j)], b[m + j]) = (1.0, p.upper[j]);
        (dense[(m + n + j, j)], b[m + n + j]) = (-1.0, -p.lower[j]);
        let c = m + 2 * n + 3 * j;
        dense[(c, n + j)] = -1.0;
        b[c + 1] = 1.0;
        dense[(c + 2, j)] = -1.0;
    }
    let (mut colptr, mut rowval, mut nzval) = (vec![0], vec![], vec![]);
    for col in dense.column_iter() {
        for (r, v) in col.iter().enumerate().filter(|(_, v)| **v != 0.0) {
            rowval.push(r);
            nzval.push(*v);
        }
        colptr.push(rowval.len());
    }
    let a_c = CscMatrix::new(rows, 2 * n, colptr, rowval, nzval);
    let mut cones = vec![
        SupportedConeT::ZeroConeT(m),
        SupportedConeT::NonnegativeConeT(2 * n),
    ];
    cones.extend((0..n).map(|_| SupportedConeT::PowerConeT(1.0 / exponent)));
    let cost: Vec<f64> = (0..2 * n).map(|i| f64::from(u8::from(i >= n))).collect();
    let settings = DefaultSettingsBuilder::default()
        .verbose(false)
        .tol_gap_abs(1e-12)
        .tol_gap_rel(1e-12)
        .tol_feas(1e-12)
        .max_iter(400)
        .build()
        .ok()?;
    let zero = CscMatrix::zeros((2 * n, 2 * n));
    let mut solver = DefaultSolver::new(&zero, &cost, &a_c, &b, &cones, settings).ok()?;
    solver.solve();
    if !matches!(
        solver.solution.status,
        SolverStatus::Solved | SolverStatus::AlmostSolved
    ) {
        return None;
    }
    let x = &solver.solution.x[..n];
    Some(
        (x.iter().zip(p.lower.iter().zip(&p.upper)))
            .map(|(x, (lo, hi))| x.clamp(*lo, *hi))
            .collect(),
    )
}
