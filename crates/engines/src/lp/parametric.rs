//! Exact optimal-value curves over a right-hand-side scale (parametric LP):
//!
//!   v(alpha) = min cost^T x  s.t.  A x = alpha b1,  lower <= x <= upper,
//!
//! for alpha in [alpha0, alpha1]: with cost = +-e_j and b1 = c(d) J^T [d; 0] these are a
//! muscle's activation bounds along a direction as functions of the force fraction.
//!
//! v is piecewise linear (convex for a minimum): on each interval where one basis B stays
//! optimal, x_B(alpha) = p + alpha u with u = B^-1 b1 (see `Simplex::affine_basis`), so
//! v(alpha) = v0 + alpha v1. From the optimal basis at alpha0, alpha increases until the
//! first basic variable reaches a bound,
//!   alpha* = min over i with u_i != 0 of the alpha where p_i + alpha u_i hits lower_i or upper_i,
//! which is a breakpoint; the dual simplex then re-optimises just past it (at
//! alpha* + h, h = [`STEP`] (alpha1 - alpha0), warm-started, so it pivots the crossing
//! variable out), and the sweep continues with the new basis. Breakpoints closer together
//! than h are merged (their values are still exact points of v), and a breakpoint within
//! h of alpha1 ends the curve: its last piece is evaluated at alpha1 itself, so a curve
//! whose feasible set shrinks to a face exactly at alpha1 (a bound at maximal force) gets
//! v(alpha1) from its basis, never from an LP solved at a backed-off alpha. If the LP
//! becomes infeasible past a breakpoint, the curve ends there (where that verdict is
//! ambiguous at alpha* + h it is taken at alpha* + 1000 h).

use super::simplex::Simplex;
use super::{BoxLp, LpError, LpSolver, LpStatus};

/// Relative step past a breakpoint at which the next basis is computed.
pub const STEP: f64 = 1e-9;
/// Largest number of breakpoints returned before giving up (NotConverged).
pub const MAX_BREAKPOINTS: usize = 10_000;

/// Breakpoints (alpha, v(alpha)) of the optimal value, from alpha0 to alpha1 (or to the
/// last feasible alpha), v linear between consecutive points. `lp.b` is b1. The solves
/// run in `slot` of `solver` (warm-started from, and overwriting, its state). Returns an
/// empty list if the LP is infeasible at alpha0, and `Err` if some solve is not
/// certified or v is unbounded.
pub fn value_curve(
    solver: &mut Simplex,
    slot: usize,
    lp: &BoxLp<'_>,
    alpha0: f64,
    alpha1: f64,
) -> Result<Vec<(f64, f64)>, LpError> {
    lp.check()?;
    if !(alpha0.is_finite() && alpha1.is_finite() && alpha0 <= alpha1) {
        return Err(LpError::Dimensions(format!(
            "need finite alpha0 <= alpha1, got {alpha0}, {alpha1}"
        )));
    }
    let n = lp.cost.len();
    let mut x = vec![0.0; n];
    let mut b = vec![0.0; lp.b.len()];
    let mut rows = Vec::with_capacity(lp.b.len());
    let h = STEP * (alpha1 - alpha0).max(f64::MIN_POSITIVE);
    let mut solve_at = |solver: &mut Simplex, alpha: f64| -> Result<LpStatus, LpError> {
        for (bi, b1) in b.iter_mut().zip(lp.b) {
            *bi = alpha * b1;
        }
        let at = BoxLp { b: &b, ..*lp };
        solver.solve(slot, &at, &mut x)
    };
    let mut curve = Vec::new();
    match solve_at(solver, alpha0)? {
        LpStatus::Optimal { objective } => curve.push((alpha0, objective)),
        LpStatus::Infeasible => return Ok(curve),
        LpStatus::Unbounded => return Err(LpError::NotConverged("unbounded".into())),
    }
    let mut alpha = alpha0;
    while alpha < alpha1 {
        if curve.len() > MAX_BREAKPOINTS {
            return Err(LpError::NotConverged("too many breakpoints".into()));
        }
        let (v0, v1) = solver
            .affine_basis(slot, lp, &mut rows)
            .ok_or_else(|| LpError::NotConverged("no basis after solve".into()))?;
        // First alpha > current where a basic variable reaches a bound.
        let mut next = alpha1;
        for &[p, u, lo, up] in &rows {
            let hit = if u > 0.0 && up.is_finite() {
                (up - p) / u
            } else if u < 0.0 && lo.is_finite() {
                (lo - p) / u
            } else {
                continue;
            };
            // A variable already at the bound it moves across (hit <= alpha, degenerate)
            // makes the current alpha itself the breakpoint.
            next = next.min(hit.max(alpha));
        }
        if next >= alpha1 - h {
            curve.push((alpha1, v0 + v1 * alpha1));
            break;
        }
        let last = curve.last().map_or(f64::NEG_INFINITY, |p| p.0);
        if next - last > 0.5 * h {
            curve.push((next, v0 + v1 * next));
        }
        // Re-optimise just past the breakpoint.
        // Within h of an end of feasibility the verdict can be ambiguous; then look
        // 1000 h further before deciding.
        let past = (next + h).min(alpha1);
        let status = match solve_at(solver, past) {
            Err(LpError::NotConverged(_)) => {
                let further = (next + 1e3 * h).min(alpha1);
                solve_at(solver, further).map(|st| (st, further))
            }
            other => other.map(|st| (st, past)),
        }?;
        match status {
            (LpStatus::Optimal { .. }, at) => alpha = at,
            (LpStatus::Infeasible, _) => break,
            (LpStatus::Unbounded, _) => return Err(LpError::NotConverged("unbounded".into())),
        }
    }
    Ok(curve)
}

/// v at `alpha` by linear interpolation of a curve from `value_curve` (None outside it).
pub fn interpolate(curve: &[(f64, f64)], alpha: f64) -> Option<f64> {
    let first = curve.first()?;
    if alpha < first.0 {
        return None;
    }
    if curve.len() == 1 || alpha == first.0 {
        return (alpha == first.0).then_some(first.1);
    }
    let k = curve.partition_point(|&(a, _)| a < alpha);
    if k == 0 {
        return Some(first.1);
    }
    let (a1, v1) = *curve.get(k)?;
    let (a0, v0) = curve[k - 1];
    if a1 <= a0 {
        return Some(v1);
    }
    Some(v0 + (v1 - v0) * (alpha - a0) / (a1 - a0))
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::DMatrix;

    /// min -x0 s.t. x0 + x1 = alpha * 2, 0 <= x <= 1: v = -2 alpha up to alpha = 0.5,
    /// then -1 (x0 saturates), infeasible beyond alpha = 1.
    /// min x0 s.t. x0 + 1000 x1 = 1001 alpha, 0 <= x <= 1: v = max(0, 1001 alpha - 1000),
    /// slope 1001, and the set is the single point (1, 1) at alpha = 1, where
    /// v(1) = 1 exactly (an LP at 1 - 1e-9 would give 1 - 1.001e-6).
    #[test]
    fn steep_curve_ends_exactly_at_its_face() {
        let a = DMatrix::from_row_slice(1, 2, &[1.0, 1000.0]);
        let lp = BoxLp {
            a: &a,
            b: &[1001.0],
            cost: &[1.0, 0.0],
            lower: &[0.0; 2],
            upper: &[1.0; 2],
        };
        let curve = value_curve(&mut Simplex::new(), 0, &lp, 0.5, 1.0).unwrap();
        let &(a_end, v_end) = curve.last().unwrap();
        assert_eq!(a_end, 1.0, "{curve:?}");
        assert!((v_end - 1.0).abs() < 1e-12, "{curve:?}");
        let kink = 1000.0 / 1001.0;
        assert!(
            curve
                .iter()
                .any(|&(x, v)| (x - kink).abs() < 1e-9 && v.abs() < 1e-9),
            "{curve:?}"
        );
        let v = interpolate(&curve, 0.9995).unwrap();
        assert!((v - (1001.0 * 0.9995 - 1000.0)).abs() < 1e-9, "{v}");
    }

    #[test]
    fn two_pieces_and_infeasible_end() {
        let a = DMatrix::from_row_slice(1, 2, &[1.0, 1.0]);
        let lp = BoxLp {
            a: &a,
            b: &[2.0],
            cost: &[-1.0, 0.0],
            lower: &[0.0; 2],
            upper: &[1.0; 2],
        };
        let curve = value_curve(&mut Simplex::new(), 0, &lp, 0.0, 2.0).unwrap();
        assert!((curve[0].0 - 0.0).abs() < 1e-12 && curve[0].1.abs() < 1e-12);
        let near = |a: f64| curve.iter().any(|&(x, _)| (x - a).abs() < 1e-6);
        assert!(near(0.5) && near(1.0), "{curve:?}");
        assert!(curve.last().unwrap().0 <= 1.0 + 1e-6, "{curve:?}");
        for (alpha, want) in [(0.25, -0.5), (0.5, -1.0), (0.75, -1.0)] {
            let v = interpolate(&curve, alpha).unwrap();
            assert!((v - want).abs() < 1e-9, "{alpha}: {v}");
        }
    }
}
