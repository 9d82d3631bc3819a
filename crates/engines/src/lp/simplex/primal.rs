//! The primal simplex (Dantzig pricing, Harris ratio test, bound flips) and the
//! two-phase cold start.

use super::bound_state::BoundState::{AtLower, AtUpper, Basic};
use super::core::{Core, End, NONE};
use super::settings::{
    AMBIGUOUS_TOL, CHECK_TOL, DEGENERATE_LIMIT, DUAL_TOL, PIVOT_TOL, not_converged, ptol,
};
use crate::lp::LpError;

impl Core<'_> {
    /// Phase 1 (minimise the sum of artificials from the artificial basis), phase 2.
    pub(super) fn two_phase(&mut self) -> Result<End, LpError> {
        let (m, n) = (self.m, self.n);
        {
            let (s, w) = (&mut *self.s, &mut *self.w);
            for j in 0..n {
                if s.status[j] == Basic {
                    s.status[j] = Self::default_status(w.lo[j], w.up[j]);
                }
            }
            for i in 0..m {
                s.basis[i] = n + i;
                s.status[n + i] = Basic;
            }
        }
        self.set_nonbasic_values();
        // rhs = b - N x_N decides the artificials' signs so they start >= 0.
        {
            let (s, w) = (&mut *self.s, &mut *self.w);
            w.rhs.copy_from_slice(self.b);
            for j in 0..n {
                let v = w.x[j];
                if v != 0.0 {
                    for i in 0..m {
                        w.rhs[i] -= self.a[j * m + i] * v;
                    }
                }
            }
            s.binv.fill(0.0);
            for i in 0..m {
                let sign = if w.rhs[i] >= 0.0 { 1.0 } else { -1.0 };
                s.art_sign[i] = sign;
                s.binv[i * m + i] = sign;
                w.up[n + i] = f64::INFINITY;
                w.cost[n + i] = 1.0;
            }
            for j in 0..n {
                w.cost[j] = 0.0;
            }
            s.updates = 0;
        }
        let dtol = self.dtol;
        self.dtol = DUAL_TOL * 2.0;
        self.compute_xb();
        let phase1 = self.primal();
        self.dtol = dtol;
        let phase1 = phase1?;
        // Restore phase-2 data before deciding anything.
        let infeasibility: f64 = (0..m).map(|i| self.w.x[n + i].max(0.0)).sum();
        {
            let w = &mut *self.w;
            w.cost[..n].copy_from_slice(self.cost_lp);
            for i in 0..m {
                w.up[n + i] = 0.0;
                w.cost[n + i] = 0.0;
            }
        }
        if phase1 != End::Optimal {
            return Err(not_converged("phase 1 did not finish"));
        }
        let scale = self.residual_scale();
        if infeasibility > CHECK_TOL * scale {
            if infeasibility <= AMBIGUOUS_TOL * scale {
                return Err(not_converged("phase 1 ended within a hair of feasibility"));
            }
            return Ok(End::Infeasible);
        }
        // Artificials left the basis at 0 or stay basic at ~0; now fixed to [0, 0].
        self.set_nonbasic_values();
        self.compute_xb();
        self.primal()
    }

    /// Primal simplex from a primal feasible basis (Dantzig pricing, Harris ratio test).
    pub(super) fn primal(&mut self) -> Result<End, LpError> {
        let (m, n) = (self.m, self.n);
        let nt = n + m;
        let mut degenerate = 0usize;
        let mut bland = false;
        self.rhs_fresh = false;
        // A bound flip keeps the basis, and so y and d: only pivots recompute them.
        let mut duals_fresh = false;
        loop {
            self.tick()?;
            if !duals_fresh {
                self.compute_duals();
                duals_fresh = true;
            }
            // Pricing: entering q and its direction (+1 increase, -1 decrease).
            let (mut q, mut best, mut dir) = (NONE, 0.0, 0.0);
            {
                let (s, w) = (&*self.s, &*self.w);
                for j in 0..nt {
                    let st = s.status[j];
                    if st == Basic || w.lo[j] == w.up[j] {
                        continue;
                    }
                    let dj = w.d[j];
                    let (inf, dj_dir) = match st {
                        AtLower => (-dj, 1.0),
                        AtUpper => (dj, -1.0),
                        _ => (dj.abs(), if dj > 0.0 { -1.0 } else { 1.0 }),
                    };
                    if inf > self.dtol && (q == NONE || inf > best) {
                        q = j;
                        best = inf;
                        dir = dj_dir;
                        if bland {
                            break;
                        }
                    }
                }
            }
            if q == NONE {
                return Ok(End::Optimal);
            }
            self.ftran(q);
            // Harris pass 1: largest step with bounds relaxed by their tolerance.
            let (s, w) = (&*self.s, &*self.w);
            let mut tmax = f64::INFINITY;
            for i in 0..m {
                let c = w.col[i];
                if c.abs() <= PIVOT_TOL {
                    continue;
                }
                let g = -dir * c;
                let jb = s.basis[i];
                let t = if g < 0.0 {
                    let l = w.lo[jb];
                    (w.x[jb] - l + ptol(l)) / -g
                } else {
                    let u = w.up[jb];
                    (u - w.x[jb] + ptol(u)) / g
                };
                if t < tmax {
                    tmax = t;
                }
            }
            // Pass 2: among steps within tmax the largest pivot (Bland: smallest index).
            let (mut r, mut t_r, mut piv) = (NONE, f64::INFINITY, 0.0);
            if tmax.is_finite() {
                for i in 0..m {
                    let c = w.col[i];
                    if c.abs() <= PIVOT_TOL {
                        continue;
                    }
                    let g = -dir * c;
                    let jb = s.basis[i];
                    let t = if g < 0.0 {
                        (w.x[jb] - w.lo[jb]) / -g
                    } else {
                        (w.up[jb] - w.x[jb]) / g
                    };
                    if t <= tmax {
                        let better = if bland {
                            r == NONE || jb < s.basis[r]
                        } else {
                            c.abs() > piv
                        };
                        if better {
                            r = i;
                            t_r = t.max(0.0);
                            piv = c.abs();
                        }
                    }
                }
            }
            let range = w.up[q] - w.lo[q];
            if r == NONE && !range.is_finite() {
                return Ok(End::Unbounded);
            }
            if r == NONE || range <= t_r {
                // Bound flip: q moves to its other bound, the basis stays.
                let (s, w) = (&mut *self.s, &mut *self.w);
                let step = dir * range;
                for i in 0..m {
                    w.x[s.basis[i]] -= step * w.col[i];
                }
                if dir > 0.0 {
                    s.status[q] = AtUpper;
                    w.x[q] = w.up[q];
                } else {
                    s.status[q] = AtLower;
                    w.x[q] = w.lo[q];
                }
                degenerate = 0;
                continue;
            }
            let t = t_r;
            {
                let (s, w) = (&mut *self.s, &mut *self.w);
                for i in 0..m {
                    w.x[s.basis[i]] -= dir * t * w.col[i];
                }
                w.x[q] += dir * t;
                let leaving = s.basis[r];
                if -dir * w.col[r] < 0.0 || w.lo[leaving] == w.up[leaving] {
                    s.status[leaving] = AtLower;
                    w.x[leaving] = w.lo[leaving];
                } else {
                    s.status[leaving] = AtUpper;
                    w.x[leaving] = w.up[leaving];
                }
            }
            self.pivot(r, q)?;
            duals_fresh = false;
            if t * best <= 1e-14 {
                degenerate += 1;
                if degenerate > DEGENERATE_LIMIT {
                    bland = true;
                }
            } else {
                degenerate = 0;
            }
        }
    }
}
