//! Exact bound curves over alpha: along a direction d, each muscle's lower and
//! upper feasible activation are piecewise-linear functions of the force fraction,
//!
//!   lower_j(alpha) = min a_j,  upper_j(alpha) = max a_j
//!   s.t. A a = alpha c(d) tau_d,  lo <= a <= hi,
//!
//! for alpha in [max(alpha_min, c_min(d) / c(d)), 1], returned as their breakpoints
//! (parametric right-hand-side LP, `lp::parametric`), so users see exactly where
//! redundancy is lost instead of sampling 10 % steps. The point at alpha = 1 is the
//! bound on the max-force LP's optimal face, evaluated from the last optimal basis
//! (no LP is solved at alpha = 1, whose feasible set has no interior). With
//! activation floors (c_min(d) > 0) the curves start just above c_min(d) / c(d), at
//! (1 + 1e-9) c_min(d) / c(d), the first alpha whose set has an interior.

use rayon::prelude::*;

use super::problem::ForceProblem;
use super::vectormap::{Workspace, force_range, sweep_chunks, zero_force_feasible};
use crate::control::{Cancelled, Control};
use crate::lp::BoxLp;
use crate::lp::parametric::value_curve;
use crate::lp::simplex::Simplex;
use crate::sphere::Directions;

/// Breakpoints (alpha, activation), alpha ascending; empty where not computed.
pub type Curve = Vec<(f64, f64)>;

/// Relative margin above c_min(d) / c(d) where curves start under activation floors.
pub const FLOOR_MARGIN: f64 = 1e-9;

/// Curves of the chosen muscles in every direction.
#[derive(Debug, Clone, PartialEq)]
pub struct BoundCurves {
    pub alpha_min: f64,
    /// Muscle indices, as in the request.
    pub muscles: Vec<usize>,
    /// c(d_k) (NaN where the max-force LP failed or is infeasible).
    pub max_force: Vec<f64>,
    /// `lower[mi][k]`, `upper[mi][k]`: curves of muscle `muscles[mi]` in direction k.
    pub lower: Vec<Vec<Curve>>,
    pub upper: Vec<Vec<Curve>>,
    /// Curves the parametric solver could not certify (left empty).
    pub failures: u64,
}

/// Computes the curves on [alpha_min, 1] in parallel over the sweep's coherent
/// chunks (one warm-started simplex per chunk). Advances `control` by one per direction.
pub fn bound_curves(
    p: &ForceProblem,
    dirs: &Directions,
    muscles: &[usize],
    alpha_min: f64,
    control: &Control,
) -> Result<BoundCurves, Cancelled> {
    let n_m = muscles.len();
    let zero_feasible = zero_force_feasible(p, &mut Simplex::new()).unwrap_or(false);
    type Out = (usize, f64, Vec<Curve>, Vec<Curve>, u64);
    let chunks: Vec<Vec<Out>> = sweep_chunks(dirs)
        .par_iter()
        .map(|chunk| {
            let mut solver = Simplex::new();
            let mut ws = Workspace::new(p);
            let mut out = Vec::with_capacity(chunk.len());
            let mut cost = vec![0.0; p.n_muscles()];
            for &k in chunk {
                control.check()?;
                let tau = p.tau(&dirs.0[k]);
                let min_slot = 1 + 2 * n_m;
                let range = force_range(p, &tau, zero_feasible, &mut solver, min_slot, &mut ws);
                let (start, force) = match range {
                    Ok(Some((least, force))) => {
                        let floor = if least > 0.0 {
                            (1.0 + FLOOR_MARGIN) * least / force
                        } else {
                            0.0
                        };
                        (alpha_min.max(floor), force)
                    }
                    _ => {
                        out.push((
                            k,
                            f64::NAN,
                            vec![vec![]; n_m],
                            vec![vec![]; n_m],
                            2 * n_m as u64,
                        ));
                        control.advance(1);
                        continue;
                    }
                };
                let b1: Vec<f64> = tau.iter().map(|t| force * t).collect();
                let (mut lower, mut upper, mut failures) =
                    (Vec::with_capacity(n_m), Vec::with_capacity(n_m), 0);
                for (mi, &j) in muscles.iter().enumerate() {
                    for sign in [1.0, -1.0] {
                        // One curve is many pivots on a large model: a cancel
                        // must not wait for the direction's 2 x muscles curves.
                        control.check()?;
                        cost.fill(0.0);
                        cost[j] = sign;
                        let lp = BoxLp {
                            a: &p.a,
                            b: &b1,
                            cost: &cost,
                            lower: &p.lower,
                            upper: &p.upper,
                        };
                        let slot = 1 + 2 * mi + usize::from(sign < 0.0);
                        // Floors that leave only alpha = 1 (c_min = c) leave no curve.
                        let curve = if start < 1.0 {
                            value_curve(&mut solver, slot, &lp, start, 1.0)
                        } else {
                            Ok(vec![])
                        };
                        let curve: Curve = match curve {
                            // min of sign * a_j: the upper bound is minus the minimum of -a_j.
                            Ok(c) => c.into_iter().map(|(a, v)| (a, sign * v)).collect(),
                            Err(_) => {
                                failures += 1;
                                vec![]
                            }
                        };
                        if sign > 0.0 {
                            lower.push(curve)
                        } else {
                            upper.push(curve)
                        }
                    }
                }
                out.push((k, force, lower, upper, failures));
                control.advance(1);
            }
            Ok(out)
        })
        .collect::<Result<_, Cancelled>>()?;
    let n = dirs.len();
    let mut bc = BoundCurves {
        alpha_min,
        muscles: muscles.to_vec(),
        max_force: vec![f64::NAN; n],
        lower: vec![vec![vec![]; n]; n_m],
        upper: vec![vec![vec![]; n]; n_m],
        failures: 0,
    };
    for (k, force, lower, upper, failures) in chunks.into_iter().flatten() {
        bc.max_force[k] = force;
        bc.failures += failures;
        for (mi, (lo, hi)) in lower.into_iter().zip(upper).enumerate() {
            bc.lower[mi][k] = lo;
            bc.upper[mi][k] = hi;
        }
    }
    Ok(bc)
}
