//! Muscle redundancy along a motion, frame by frame. At frame k, with
//! A_k = R_k diag(F_k) (dofs x muscles) and the net task tau_k (the task's
//! generalized forces less the passive fibre forces' moments R_k f_k):
//!
//! - capacity: c_k = max s  s.t.  A_k a = s tau_k, lo <= a <= hi, s >= 0 (an
//!   LP; the paper's c(d) for the task's own direction in joint space); the
//!   frame is feasible when c_k >= 1 - [`CAPACITY_TOLERANCE`];
//! - where feasible, each selected muscle's range
//!   [min a_j, max a_j] over {a : A_k a = tau_k, lo <= a <= hi} (2 LPs each),
//!   and the static-optimization pattern
//!   argmin sum_j a_j^p over the same set (OpenSim's activation exponent p,
//!   2 by default, in [[`MIN_EXPONENT`], [`MAX_EXPONENT`]]; separable and
//!   strictly convex: by Newton's method on its dual, `min_power_dual`;
//!   clarabel where Newton does not converge: for p = 2 its QP, otherwise
//!   the power-cone program of [`super::power_cone`]);
//! - where not, the closest achievable moments in the least-squares sense,
//!   A_k a* with a* = argmin |A_k a - tau_k|^2 over the limits (a QP), the
//!   shortfall r_k = A_k a* - tau_k and the dofs where |r_ik| exceeds
//!   [`SHORTFALL_TOLERANCE`] (1 + |tau_ik|).
//!
//! Frames are independent and solved in parallel. Pure computation: no I/O.

use nalgebra::{DMatrix, DVector};
use rayon::prelude::*;

use super::power_cone::min_power_conic;
use super::problem::ForceProblem;
use super::vectormap::{MaxForce, Workspace, bound_at, max_force};
use crate::control::{Cancelled, Control};
use crate::lp::choice::{SolverChoice, make_solver};
use crate::lp::clarabel::Clarabel;
use crate::lp::{BoxLp, LpError, LpSolver, LpStatus};

/// A frame is feasible when its capacity is at least 1 - 1e-9: an exactly
/// producible task at the edge of the set may come out a rounding short of 1.
pub const CAPACITY_TOLERANCE: f64 = 1e-9;
/// A dof falls short when |shortfall| > 1e-6 (1 + |tau|) (N m or N).
pub const SHORTFALL_TOLERANCE: f64 = 1e-6;
/// The range of the activation exponent p: below 1.5 the optimum tends to
/// the LP's vertices (p = 1 has no unique one) and the dual's curvature
/// (a^(2-p)) vanishes; above 3, a(z) = z^(1/(p-1)) amplifies rounding in
/// the multipliers by da/dz = a^(2-p)/(p-1) (2.5e5 at a = 0.01, p = 5),
/// beyond what double precision resolves at `DUAL_TOLERANCE`: Newton
/// stalls there (measured on leg-sized problems). OpenSim's SO uses 2 by
/// default; 3 is the other exponent in common use.
pub const MIN_EXPONENT: f64 = 1.5;
pub const MAX_EXPONENT: f64 = 3.0;

/// One frame's problem.
#[derive(Debug, Clone)]
pub struct Frame {
    /// A_k and the activation limits.
    pub problem: ForceProblem,
    /// tau_k: the task less the passive moments, one per dof.
    pub tau: DVector<f64>,
    /// F_k (N), one per muscle.
    pub strengths: Vec<f64>,
    /// f_k, the passive fibre forces along the tendons (N), one per muscle.
    pub passive: Vec<f64>,
}

/// How a frame ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, utoipa::ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum FrameStatus {
    /// The task is produced within the limits; ranges and optimum are given.
    Feasible,
    /// It is not (capacity below 1): the shortfall is given.
    Infeasible,
    /// Capacity reached 1 but the set is so thin that a range LP or the QP
    /// found it empty (solver round-off): no ranges or optimum.
    Unresolved,
}

/// What one frame gives.
#[derive(Debug, Clone, PartialEq)]
pub struct FrameResult {
    pub status: FrameStatus,
    /// c_k; None when unbounded (every multiple of tau_k is producible, as
    /// for tau_k = 0).
    pub capacity: Option<f64>,
    /// Per selected muscle, where feasible.
    pub lower: Option<Vec<f64>>,
    pub upper: Option<Vec<f64>>,
    /// The min sum a_j^p activation of every muscle, where feasible.
    pub optimum: Option<Vec<f64>>,
    /// A_k a* - tau_k (zero where feasible), one per dof.
    pub shortfall: Vec<f64>,
    /// LPs and QPs solved.
    pub solves: u64,
}

/// Why a frame could not be analysed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum MotionError {
    #[error(transparent)]
    Cancelled(#[from] Cancelled),
    #[error("frame {frame}: {error}")]
    Solver { frame: usize, error: LpError },
}

/// Every frame, in parallel, each with a fresh LP solver of `choice` and a
/// fresh clarabel: a solver starts from the basis of its last solve, so one
/// shared by the frames a thread happens to take would make a frame's last
/// bits depend on the thread count and the scheduling. `selected` are the
/// muscles whose ranges are computed, `exponent` the optimum's p. Progress:
/// one unit per frame.
pub fn analyse(
    frames: &[Frame],
    selected: &[usize],
    exponent: f64,
    choice: SolverChoice,
    control: &Control,
) -> Result<Vec<FrameResult>, MotionError> {
    frames
        .par_iter()
        .enumerate()
        .map(|(k, f)| {
            control.check()?;
            let (mut lp, mut qp) = (make_solver(choice), Clarabel::new());
            let r = analyse_frame(f, selected, exponent, lp.as_mut(), &mut qp)
                .map_err(|error| MotionError::Solver { frame: k, error })?;
            control.advance(1);
            Ok(r)
        })
        .collect()
}

/// One frame (see the module's equations).
pub fn analyse_frame(
    f: &Frame,
    selected: &[usize],
    exponent: f64,
    lp: &mut dyn LpSolver,
    qp: &mut Clarabel,
) -> Result<FrameResult, LpError> {
    let p = &f.problem;
    let mut ws = Workspace::new(p);
    let capacity = match max_force(p, &f.tau, lp, &mut ws)? {
        MaxForce::Ok { force, .. } => Some(force),
        MaxForce::Infeasible => Some(0.0),
        MaxForce::Unbounded => None,
    };
    let mut out = FrameResult {
        status: FrameStatus::Infeasible,
        capacity,
        lower: None,
        upper: None,
        optimum: None,
        shortfall: vec![0.0; p.n_dofs()],
        solves: 1,
    };
    if capacity.is_some_and(|c| c < 1.0 - CAPACITY_TOLERANCE) {
        out.shortfall = least_squares_shortfall(p, &f.tau, qp)?;
        out.solves += 1;
        return Ok(out);
    }
    out.status = FrameStatus::Unresolved;
    let Some(a) = static_optimum(p, &f.tau, exponent, qp)? else {
        return Ok(out);
    };
    let (mut lower, mut upper) = (vec![], vec![]);
    for (s, &j) in selected.iter().enumerate() {
        for (up, bounds) in [(false, &mut lower), (true, &mut upper)] {
            out.solves += 1;
            match bound_at(
                p,
                &f.tau,
                1.0,
                j,
                up,
                1 + 2 * s + usize::from(up),
                lp,
                &mut ws,
            ) {
                Ok(Some(v)) => bounds.push(v),
                Ok(None) | Err(LpError::NotConverged(_)) => return Ok(out),
                Err(e) => return Err(e),
            }
        }
    }
    out.status = FrameStatus::Feasible;
    out.lower = Some(lower);
    out.upper = Some(upper);
    out.optimum = Some(a);
    out.solves += 1;
    Ok(out)
}

/// argmin sum_j a_j^p s.t. A a = tau, lo <= a <= hi (clamped onto the
/// limits): [`min_power_dual`], else clarabel (for p = 2 its QP, otherwise
/// the power-cone program [`min_power_conic`]); None when clarabel finds the
/// set empty.
fn static_optimum(
    p: &ForceProblem,
    tau: &DVector<f64>,
    exponent: f64,
    qp: &mut Clarabel,
) -> Result<Option<Vec<f64>>, LpError> {
    match min_power_dual(p, tau, exponent) {
        Some(a) => Ok(Some(a)),
        None if exponent == 2.0 => min_squares_clarabel(p, tau, qp),
        None => Ok(min_power_conic(p, tau, exponent)),
    }
}

/// The same QP by clarabel's interior point, clamped onto the limits; None
/// when it finds the set empty.
fn min_squares_clarabel(
    p: &ForceProblem,
    tau: &DVector<f64>,
    qp: &mut Clarabel,
) -> Result<Option<Vec<f64>>, LpError> {
    let n = p.n_muscles();
    let lp = BoxLp {
        a: &p.a,
        b: tau.as_slice(),
        cost: &vec![0.0; n],
        lower: &p.lower,
        upper: &p.upper,
    };
    let mut a = vec![0.0; n];
    match qp.solve_qp(Some(&vec![2.0; n]), &lp, &mut a) {
        Ok(LpStatus::Optimal { .. }) => {}
        Ok(_) | Err(LpError::NotConverged(_)) => return Ok(None),
        Err(e) => return Err(e),
    }
    for (x, (lo, hi)) in a.iter_mut().zip(p.lower.iter().zip(&p.upper)) {
        *x = x.clamp(*lo, *hi);
    }
    Ok(Some(a))
}

/// Newton iterations of [`min_power_dual`] before it gives up.
const DUAL_ITERATIONS: usize = 80;
/// [`min_power_dual`] has converged when |A a - tau|_inf <= 1e-10 (1 + |tau|_inf).
const DUAL_TOLERANCE: f64 = 1e-10;

/// The static-optimization problem min (1/p) sum_j a_j^p s.t. A a = tau,
/// lo <= a <= hi (0 <= lo) through its dual (m unknowns instead of n): for
/// multipliers lambda the inner minimum over the box is separable,
/// a_j(lambda) = clamp(max(z_j, 0)^(1/(p-1)), lo_j, hi_j) with z = A^T lambda,
/// and d(lambda) = lambda^T tau + sum_j (a_j^p / p - a_j z_j) is concave with
/// gradient tau - A a(lambda) and generalized Hessian -A D A^T, D_jj =
/// da_j/dz_j = a_j^(2-p) / (p-1) for the muscles strictly inside their
/// limits and 0 for the others (p = 2: a = clamp(z), D = 1). Damped Newton
/// steps (A D A^T + mu I) dl = tau - A a (Armijo backtracking on d) from the
/// unconstrained minimum-norm multipliers; once the gradient vanishes, a is
/// feasible and satisfies the KKT conditions (stationarity holds by
/// construction), so it is the optimum. None when it has not converged in
/// [`DUAL_ITERATIONS`] (an empty or very thin set).
fn min_power_dual(p: &ForceProblem, tau: &DVector<f64>, exponent: f64) -> Option<Vec<f64>> {
    let (a, lo, hi) = (&p.a, &p.lower, &p.upper);
    let m = a.nrows();
    let tol = DUAL_TOLERANCE * (1.0 + tau.amax());
    let root = 1.0 / (exponent - 1.0);
    let at_lambda = |l: &DVector<f64>| -> (DVector<f64>, f64) {
        let z = a.tr_mul(l);
        let x = DVector::from_iterator(
            z.len(),
            (z.iter().zip(lo.iter().zip(hi)))
                .map(|(z, (lo, hi))| z.max(0.0).powf(root).clamp(*lo, *hi)),
        );
        let d = l.dot(tau)
            + (x.iter().zip(&z))
                .map(|(x, z)| x.powf(exponent) / exponent - x * z)
                .sum::<f64>();
        (x, d)
    };
    // mu: a relative floor under A D A^T's eigenvalues where few muscles are free.
    let mu = 1e-13 * (a.norm_squared() / m as f64).max(f64::MIN_POSITIVE);
    let regularized = |h: DMatrix<f64>| h + DMatrix::identity(m, m) * mu;
    let mut lambda = regularized(a * a.transpose()).cholesky()?.solve(tau);
    let (mut x, mut d) = at_lambda(&lambda);
    for _ in 0..DUAL_ITERATIONS {
        let g = tau - a * &x;
        if g.amax() <= tol {
            return Some(x.iter().copied().collect());
        }
        let mut ad = a.clone();
        for (j, mut col) in ad.column_iter_mut().enumerate() {
            if lo[j] < x[j] && x[j] < hi[j] {
                col *= x[j].powf(2.0 - exponent) * root;
            } else {
                col.fill(0.0);
            }
        }
        let step = regularized(&ad * a.transpose()).cholesky()?.solve(&g);
        let slope = g.dot(&step);
        let mut s = 1.0;
        loop {
            let trial = &lambda + &step * s;
            let (tx, td) = at_lambda(&trial);
            if td >= d + 1e-4 * s * slope || s < 1e-12 {
                (lambda, x, d) = (trial, tx, td);
                break;
            }
            s *= 0.5;
        }
    }
    None
}

/// r = A a* - tau with a* = argmin |A a - tau|^2 over the limits, as the QP
/// min sum_i r_i^2 s.t. [A, -I] [a; r] = tau, lo <= a <= hi, r free.
fn least_squares_shortfall(
    p: &ForceProblem,
    tau: &DVector<f64>,
    qp: &mut Clarabel,
) -> Result<Vec<f64>, LpError> {
    let (m, n) = p.a.shape();
    let mut aug = DMatrix::zeros(m, n + m);
    aug.columns_mut(0, n).copy_from(&p.a);
    aug.columns_mut(n, m).fill_with_identity();
    aug.columns_mut(n, m).neg_mut();
    let lower: Vec<f64> = (p.lower.iter().copied())
        .chain(std::iter::repeat_n(f64::NEG_INFINITY, m))
        .collect();
    let upper: Vec<f64> = (p.upper.iter().copied())
        .chain(std::iter::repeat_n(f64::INFINITY, m))
        .collect();
    let diag: Vec<f64> = std::iter::repeat_n(0.0, n)
        .chain(std::iter::repeat_n(2.0, m))
        .collect();
    let lp = BoxLp {
        a: &aug,
        b: tau.as_slice(),
        cost: &vec![0.0; n + m],
        lower: &lower,
        upper: &upper,
    };
    let mut x = vec![0.0; n + m];
    match qp.solve_qp(Some(&diag), &lp, &mut x)? {
        LpStatus::Optimal { .. } => {}
        other => {
            return Err(LpError::NotConverged(format!(
                "least-squares QP ended {other:?}"
            )));
        }
    }
    let a = DVector::from_iterator(
        n,
        (x[..n].iter().zip(p.lower.iter().zip(&p.upper))).map(|(x, (lo, hi))| x.clamp(*lo, *hi)),
    );
    Ok((&p.a * a - tau).iter().copied().collect())
}

/// Whether dof i's shortfall `r` on the task `tau` counts.
pub fn falls_short(r: f64, tau: f64) -> bool {
    r.abs() > SHORTFALL_TOLERANCE * (1.0 + tau.abs())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Two muscles on one dof, r = [1, -1], F = [10, 10]: A = [10, -10].
    fn frame(tau: f64, lower: [f64; 2]) -> Frame {
        Frame {
            problem: ForceProblem::of_torques(
                DMatrix::from_row_slice(1, 2, &[10.0, -10.0]),
                lower.to_vec(),
                vec![1.0, 1.0],
                vec!["f".into(), "e".into()],
            ),
            tau: DVector::from_element(1, tau),
            strengths: vec![10.0, 10.0],
            passive: vec![0.0, 0.0],
        }
    }

    fn run(f: &Frame) -> FrameResult {
        let mut lp = make_solver(SolverChoice::Fast);
        analyse_frame(f, &[0, 1], 2.0, lp.as_mut(), &mut Clarabel::new()).unwrap()
    }

    /// tau = 4: 10 a_f - 10 a_e = 4, so a_f in [0.4, 1], a_e in [0, 0.6];
    /// capacity 10 / 4; the min sum of squares is a = (0.2, -0.2) clamped to
    /// the set: a_e >= 0 binds, a = (0.4, 0).
    #[test]
    fn closed_form_ranges_capacity_and_optimum() {
        let r = run(&frame(4.0, [0.0, 0.0]));
        assert_eq!(r.status, FrameStatus::Feasible);
        assert!((r.capacity.unwrap() - 2.5).abs() < 1e-9);
        let (lo, up, a) = (r.lower.unwrap(), r.upper.unwrap(), r.optimum.unwrap());
        for (got, want) in lo.iter().zip([0.4, 0.0]).chain(up.iter().zip([1.0, 0.6])) {
            assert!((got - want).abs() < 1e-9, "{got} vs {want}");
        }
        assert!((a[0] - 0.4).abs() < 1e-6 && a[1].abs() < 1e-6, "{a:?}");
    }

    /// tau = 12 exceeds 10 a_f <= 10: capacity 10/12, shortfall -2 (the best
    /// is 10); tau = 0 is unbounded and feasible with a = 0.
    #[test]
    fn infeasible_frames_report_the_shortfall_and_zero_is_unbounded() {
        let r = run(&frame(12.0, [0.0, 0.0]));
        assert_eq!(r.status, FrameStatus::Infeasible);
        assert!((r.capacity.unwrap() - 10.0 / 12.0).abs() < 1e-9);
        assert!((r.shortfall[0] + 2.0).abs() < 1e-6, "{:?}", r.shortfall);
        assert!(falls_short(r.shortfall[0], 12.0));
        assert!(r.lower.is_none() && r.optimum.is_none());
        let r = run(&frame(0.0, [0.0, 0.0]));
        assert_eq!((r.status, r.capacity), (FrameStatus::Feasible, None));
        // A floor a_e >= 0.5 makes tau = 6 need a_f >= 1.1: infeasible.
        let r = run(&frame(6.0, [0.0, 0.5]));
        assert_eq!(r.status, FrameStatus::Infeasible);
        assert!((r.capacity.unwrap() - 5.0 / 6.0).abs() < 1e-9);
    }

    /// xorshift in [0, 1).
    fn uniform(seed: &mut u64) -> f64 {
        *seed ^= *seed << 13;
        *seed ^= *seed >> 7;
        *seed ^= *seed << 17;
        (*seed >> 11) as f64 / (1u64 << 53) as f64
    }

    /// Leg-sized problems (7 dofs, 43 muscles, moment arms of both signs, a
    /// floor of `floor`) whose tasks put between none and most muscles on a
    /// limit: a known feasible a0 scaled from 0.05 to 0.95 of the limits.
    fn leg_cases(floor: f64, count: usize) -> Vec<(ForceProblem, DVector<f64>)> {
        let (m, n) = (7, 43);
        let mut seed = 0x2545_f491_4f6c_dd1du64;
        (0..count)
            .map(|case| {
                let a = DMatrix::from_fn(m, n, |_, _| (uniform(&mut seed) - 0.5) * 100.0);
                let level = 0.05 + 0.9 * (case as f64 / (count - 1) as f64);
                let a0 = DVector::from_fn(n, |_, _| floor + level * uniform(&mut seed));
                let tau = &a * a0;
                let names = (0..n).map(|j| format!("m{j}")).collect();
                let p = ForceProblem::of_torques(a, vec![floor; n], vec![1.0; n], names);
                (p, tau)
            })
            .collect()
    }

    /// `analyse` gives each frame the bits of that frame analysed alone,
    /// whatever the thread count: on 1 thread (every frame after another on
    /// one solver, before the fix) and on 3, leg-sized frames in an order
    /// that makes a solver's last basis differ from frame to frame.
    #[test]
    fn frames_do_not_depend_on_the_threads_that_ran_them() {
        let frames: Vec<Frame> = leg_cases(0.01, 12)
            .into_iter()
            .map(|(problem, tau)| Frame {
                strengths: vec![1.0; problem.n_muscles()],
                passive: vec![0.0; problem.n_muscles()],
                problem,
                tau,
            })
            .collect();
        let selected: Vec<usize> = (0..43).step_by(6).collect();
        let alone: Vec<FrameResult> = frames
            .iter()
            .map(|f| {
                let mut lp = make_solver(SolverChoice::Fast);
                analyse_frame(f, &selected, 2.0, lp.as_mut(), &mut Clarabel::new()).unwrap()
            })
            .collect();
        for threads in [1, 3] {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap();
            let control = Control::default();
            let got = pool
                .install(|| analyse(&frames, &selected, 2.0, SolverChoice::Fast, &control))
                .unwrap();
            assert!(got == alone, "{threads} threads");
        }
    }

    /// The dual Newton optimum (p = 2) equals clarabel's QP on leg-sized problems.
    #[test]
    fn dual_newton_equals_clarabel() {
        for (case, (p, tau)) in leg_cases(0.01, 40).iter().enumerate() {
            let got = min_power_dual(p, tau, 2.0).expect("converges");
            let want = min_squares_clarabel(p, tau, &mut Clarabel::new())
                .unwrap()
                .expect("clarabel finds the set");
            for (g, w) in got.iter().zip(&want) {
                assert!((g - w).abs() < 1e-6, "case {case}: {g} vs {w}");
            }
            let at_limit = got.iter().filter(|x| **x <= 0.01 || **x >= 1.0).count();
            assert!(
                case > 0 || at_limit > 0,
                "the first case has muscles at a limit"
            );
        }
    }

    /// For exponents across the range (OpenSim's 3 among them), with floors
    /// of 0 and 0.01: wherever the dual Newton converges its optimum is
    /// feasible (1e-9), its sum a^p is no larger than the conic program's
    /// (relative 1e-9: the conic point is feasible only to its tolerance),
    /// and the activations agree to 1e-6. For p = 2 it converges on every
    /// case; for p != 2 a(z) = z^(1/(p-1)) is not smooth at z = 0 and
    /// amplifies rounding in lambda, and Newton stalled on 1 of 8 cases at
    /// (floor 0, p 2.5) and (floor 0.01, p 3) (such frames fall back to it):
    /// the test prints how often and allows a quarter of the cases.
    #[test]
    fn dual_newton_equals_a_power_cone_program() {
        for floor in [0.0, 0.01] {
            for exponent in [MIN_EXPONENT, 2.0, 2.5, MAX_EXPONENT] {
                let (mut worst, mut stalled) = (0.0f64, 0);
                let cases = leg_cases(floor, 8);
                for (case, (p, tau)) in cases.iter().enumerate() {
                    let at = format!("floor {floor}, case {case}, p {exponent}");
                    let Some(got) = min_power_dual(p, tau, exponent) else {
                        stalled += 1;
                        continue;
                    };
                    let want = min_power_conic(p, tau, exponent).expect("the conic program solves");
                    let (gv, wv) = (
                        DVector::from_column_slice(&got),
                        DVector::from_column_slice(&want),
                    );
                    assert!(
                        (&p.a * &gv - tau).amax() <= 1e-9 * (1.0 + tau.amax()),
                        "{at}"
                    );
                    let cost = |v: &[f64]| v.iter().map(|a| a.abs().powf(exponent)).sum::<f64>();
                    assert!(
                        cost(&got) <= cost(&want) * (1.0 + 1e-9),
                        "{at}: {} > {}",
                        cost(&got),
                        cost(&want)
                    );
                    worst = worst.max((&gv - &wv).amax());
                }
                println!(
                    "floor {floor}, p {exponent}: worst |newton - conic| {worst:.1e}, \
                     {stalled} of {} stalled",
                    cases.len()
                );
                assert!(worst <= 1e-6, "floor {floor}, p {exponent}: {worst}");
                let allowed = if exponent == 2.0 { 0 } else { cases.len() / 4 };
                assert!(
                    stalled <= allowed,
                    "floor {floor}, p {exponent}: {stalled} stalled"
                );
            }
        }
    }
}
