//! Activation bounds near maximal force in closed form, from the optimal vertex of
//! the max-force LP, wherever they need no bound LP.
//!
//! Near alpha = 1 the bound LPs ask for min / max a_j over
//!   F(s) = {a : A a = s tau, lo <= a <= hi},  s just below c = c(d),
//! a slice of P = {(a, c') : A a - c' tau = 0, lo <= a <= hi} under its top
//! vertex (a*, c). Let the vertex be primal non-degenerate: the m - 1 muscles
//! strictly inside their limits (set B) and c' form a basis, M = [A_B, -tau]. A
//! muscle k at a limit (set N) leaves it by sigma_k t (sigma_k = +1 at lo_k, -1 at
//! hi_k) while the basis follows, M [da_B; dc] = -sigma_k A_k; let f_k = -dc_k, the
//! force lost per unit of activation (f_k >= 0 since a* is optimal). Solving the
//! equations for the basis gives, at every point of P,
//!   c' = c - sum_{k in N} f_k |a_k - a*_k|,
//! so on F(s) no muscle k with f_k > 0 moves further than t_k = (c - s) / f_k off
//! its limit, and it moves exactly that far at the edge point
//!   v_k = a* + t_k (sigma_k e_k + da_B),
//! which is in F(s) when it is within the limits (the edge is *open* at s). Hence:
//! * the far bound of k (off its limit) is a*_k + sigma_k t_k when edge k is open
//!   (and round-off in flat f_h cannot move it by more than `FAR_ERROR`);
//! * the near bound of every k in N is its limit a*_k when another edge is open
//!   (its point keeps a_k there);
//! * when every edge is open and no f_k is 0, F(s) is the slice of the vertex's
//!   tangent cone, conv{v_k}, so every bound is over the v_k.
//!
//! Along a *flat* edge (f_k = 0: the optimum is a whole face, as when one
//! joint's strength alone limits the force and the muscles not crossing it are
//! free) c does not fall. When the basics stay strictly inside their limits all
//! the way to k's far limit, at the face point w_k = a* + (hi_k - lo_k)
//! (sigma_k e_k + da_B), the far bound of k is that limit wherever an open
//! descending edge h can take w_k down to F(s) (w_k + t_h (sigma_h e_h + da_B^h)
//! within the limits); the near bound is its limit as above. The other flat
//! muscles' far bounds and, then, the basic ones are left to the LPs, as is
//! everything when the vertex is degenerate. Since t_k grows with c - s, an
//! edge closed at some s stays closed below it.
//!
//! M^-1 also re-solves the max-force LP along a nearby tau (the next direction of
//! a sweep) on the same basis, as the simplex's no-pivot path would: a_B and c from
//! M's new last column, optimal when a_B stays inside its limits and every f_k >= 0
//! (`advance`); the LP runs only where the basis changes.

use nalgebra::DVector;

use super::problem::ForceProblem;
use crate::lp::dense::{self, mat_vec, with_const_m};

/// |f_k| <= FLAT c: the edge is flat (f_k is 0 but for round-off; on the paper's
/// cat the computed flat f_k are below 1e-16 c and the others above 3e-5 c).
/// f_k < -FLAT c: a* is not optimal after all, and nothing is in closed form.
const FLAT: f64 = 1e-12;

/// Largest error accepted in a far bound (activation units). Round-off makes flat
/// f_h up to |f_h| instead of 0, which could let a_k move a further
/// sum_flat |f_h| (hi_h - lo_h) / f_k; the far bound of k is used only when that
/// is at most FAR_ERROR.
const FAR_ERROR: f64 = 1e-10;

/// Largest residual |A a - c tau|_i accepted from `advance`, relative to
/// 1 + sum_k |A_ik a_k| + |c tau_i|, row by row (the simplex's `CHECK_TOL`,
/// which scales every row by the largest of them: this is stricter).
const RESIDUAL: f64 = 1e-9;

/// An edge of the optimum's tangent cone along which c falls.
#[derive(Debug, Clone, Copy)]
struct Edge {
    /// k, the muscle leaving its limit, and sigma_k.
    muscle: usize,
    sigma: f64,
    /// f_k > 0.
    fall: f64,
    /// The edge point v_k is within the limits for t_k <= this.
    open_until: f64,
}

/// A flat edge along which its muscle reaches its far limit on the optimal face.
#[derive(Debug, Clone, Copy)]
struct FullFlat {
    muscle: usize,
    sigma: f64,
    /// |f_k| (hi_k - lo_k): how far from c round-off in f_k may leave w_k.
    slip: f64,
}

/// The edges of the max-force optimum's tangent cone, for `bounds_at`. Buffers
/// are reused from direction to direction.
#[derive(Debug, Clone)]
pub struct OptimalFace {
    /// c(d) of the vertex held; 0 when none is (`set_vertex` or `advance` declined:
    /// the other fields may then hold a partial computation, and are not read).
    force: f64,
    /// The optimal activation a* of the vertex held.
    at: Vec<f64>,
    /// B: the muscles strictly inside their limits at a*.
    basic: Vec<usize>,
    /// Per muscle, whether it is in B.
    is_basic: Vec<bool>,
    /// The edges with f_k > FLAT c.
    edges: Vec<Edge>,
    /// Per edge, the basics' rates da_B (|B| values each).
    rates: Vec<f64>,
    /// The flat edges open over their muscle's whole range.
    full_flats: Vec<FullFlat>,
    /// Per full flat edge, the basics at its far point w_k (|B| values each).
    flat_far: Vec<f64>,
    /// Per muscle, its index in `edges` (usize::MAX if it has none).
    edge_of: Vec<usize>,
    /// Muscles at a limit along flat edges.
    flats: usize,
    /// sum over flat edges of |f_h| (hi_h - lo_h): how far round-off in the flat
    /// f_h could move a far bound, times f_k.
    flat_slack: f64,
    /// Per edge, t_k at the last `bounds_at`, NaN where the edge is closed.
    reach: Vec<f64>,
    /// M (row-major, m x m), scratch (inversion destroys a copy of M) and M^-1.
    basis: Vec<f64>,
    work: Vec<f64>,
    inverse: Vec<f64>,
    /// M^-1 A_k of the edge being read, or `advance`'s [a_B; c] (m).
    y: Vec<f64>,
    /// `advance`'s residual scale, sum_k |A_ik a_k| + |c tau_i| (m).
    scale: Vec<f64>,
    /// [min, max] of a_j over F(s), per muscle, from the last `bounds_at`; NaN
    /// where the LPs must decide.
    pub lower: Vec<f64>,
    pub upper: Vec<f64>,
}

impl OptimalFace {
    pub fn new(p: &ForceProblem) -> Self {
        let (m, n) = p.a.shape();
        OptimalFace {
            force: 0.0,
            at: vec![0.0; n],
            basic: Vec::with_capacity(n),
            is_basic: vec![false; n],
            edges: Vec::with_capacity(n),
            rates: Vec::with_capacity(n * m),
            full_flats: Vec::with_capacity(n),
            flat_far: Vec::with_capacity(n * m),
            edge_of: vec![usize::MAX; n],
            flats: 0,
            flat_slack: 0.0,
            reach: Vec::with_capacity(n),
            basis: vec![0.0; m * m],
            work: vec![0.0; m * m],
            inverse: vec![0.0; m * m],
            y: vec![0.0; m],
            scale: vec![0.0; m],
            lower: vec![f64::NAN; n],
            upper: vec![f64::NAN; n],
        }
    }

    /// Reads the vertex (a*, c) of the max-force LP along tau; returns whether it
    /// is simple (primal non-degenerate, optimal), else `bounds_at` always declines.
    /// a* must come from a vertex solver: the muscles at a limit equal it exactly.
    pub fn set_vertex(
        &mut self,
        p: &ForceProblem,
        tau: &DVector<f64>,
        at: &[f64],
        force: f64,
    ) -> bool {
        self.clear();
        let m = p.a.nrows();
        if !(force.is_finite() && force > 0.0) || m == 0 {
            return false;
        }
        self.at.copy_from_slice(at);
        self.basic.clear();
        for (k, b) in self.is_basic.iter_mut().enumerate() {
            *b = at[k] != p.lower[k] && at[k] != p.upper[k];
            if *b {
                self.basic.push(k);
            }
        }
        self.basic.len() == m - 1 && self.factor(p, tau) && self.read_edges(p, force)
    }

    /// The max-force LP along a new tau, solved on the basis of the simple vertex
    /// held (the last `set_vertex` or `advance` that returned true): the same
    /// muscles B inside their limits, the others at the same limits a*_N, so
    ///   [a_B; c'] = M'^-1 (-A_N a*_N),  M' = [A_B, -tau'].
    /// The basis stays dual feasible: the last row y' of M'^-1 is normal to A_B, so
    /// y' = lambda y, and c' = lambda c, f'_k = lambda f_k; with c' > 0 no edge
    /// raises c' (`read_edges` still checks f'_k >= -FLAT c', against round-off).
    /// So when c' > 0 and every a_B is strictly inside its limits (and A a = c' tau'
    /// holds to `RESIDUAL`), (a, c') is a simple optimal vertex along tau': returns
    /// c', with the face set for it (as `set_vertex` would) and a in `activation`.
    /// None otherwise (the LP decides), with no vertex held. It is the simplex's
    /// no-pivot re-solve on this basis, on the factorisation the face needs anyway.
    /// Only a vertex solver's optimum is ever held (`set_vertex` needs the muscles
    /// off B exactly at their limits): after an interior-point solver's (clarabel,
    /// the reference), this declines and every max-force LP goes to that solver.
    pub fn advance(&mut self, p: &ForceProblem, tau: &DVector<f64>) -> Option<f64> {
        let m = p.a.nrows();
        if self.force <= 0.0 || self.basic.len() + 1 != m {
            return None;
        }
        self.clear();
        if !self.factor(p, tau) {
            return None;
        }
        let a = p.a.as_slice();
        let column = |k: usize| &a[k * m..(k + 1) * m];
        // rhs = -A_N a*_N (into `work`'s first row), then [a_B; c] = M^-1 rhs (`y`).
        let rhs = &mut self.work[..m];
        rhs.fill(0.0);
        for (k, &x) in self.at.iter().enumerate() {
            if !self.is_basic[k] && x != 0.0 {
                for (r, &aik) in rhs.iter_mut().zip(column(k)) {
                    *r -= aik * x;
                }
            }
        }
        with_const_m!(m, mat_vec(&self.inverse, &self.work, &mut self.y));
        let force = self.y[m - 1];
        if !(force.is_finite() && force > 0.0) {
            return None;
        }
        let inside =
            (self.basic.iter().zip(&self.y)).all(|(&b, &v)| p.lower[b] < v && v < p.upper[b]);
        if !inside {
            return None;
        }
        for (&b, &v) in self.basic.iter().zip(&self.y) {
            self.at[b] = v;
        }
        // A a - c tau, against the scale of its terms.
        let (res, scale) = (&mut self.work[..m], &mut self.scale);
        for (i, (r, sc)) in res.iter_mut().zip(scale.iter_mut()).enumerate() {
            *r = -force * tau[i];
            *sc = r.abs();
        }
        for (k, &x) in self.at.iter().enumerate() {
            for ((r, sc), &aik) in res.iter_mut().zip(scale.iter_mut()).zip(column(k)) {
                let t = aik * x;
                *r += t;
                *sc += t.abs();
            }
        }
        let within = res
            .iter()
            .zip(scale.iter())
            .all(|(r, sc)| r.abs() <= RESIDUAL * (1.0 + sc));
        (within && self.read_edges(p, force)).then_some(force)
    }

    /// The activation of the vertex held (after `advance` returned a force).
    pub fn activation(&self) -> &[f64] {
        &self.at
    }

    /// Forgets the vertex and its edges.
    fn clear(&mut self) {
        self.force = 0.0;
        self.edges.clear();
        self.rates.clear();
        self.full_flats.clear();
        self.flat_far.clear();
        self.edge_of.fill(usize::MAX);
        self.flats = 0;
        self.flat_slack = 0.0;
    }

    /// M = [A_B, -tau] for the basic muscles `basic`, and M^-1; false when M is
    /// singular or its inverse too far from exact (|M M^-1 - I| > 1e-10: a basis
    /// too ill-conditioned to trust the signs of f_k).
    fn factor(&mut self, p: &ForceProblem, tau: &DVector<f64>) -> bool {
        let m = p.a.nrows();
        let a = p.a.as_slice();
        for (col, &b) in self.basic.iter().enumerate() {
            for (i, &v) in a[b * m..(b + 1) * m].iter().enumerate() {
                self.basis[i * m + col] = v;
            }
        }
        for (i, &t) in tau.iter().enumerate() {
            self.basis[i * m + m - 1] = -t;
        }
        self.work.copy_from_slice(&self.basis);
        if !dense::invert(m, &mut self.work, &mut self.inverse, 1e-13) {
            return false;
        }
        let (basis, inverse) = (&self.basis, &self.inverse);
        with_const_m!(m, near_inverse(basis, inverse, &mut self.work))
    }

    /// The edges of the vertex (a*, c) = (`at`, force) on the factored basis:
    /// f_k per muscle k at a limit, and how far each edge stays open. False when
    /// some f_k < -FLAT c (a* is not optimal: nothing is in closed form).
    fn read_edges(&mut self, p: &ForceProblem, force: f64) -> bool {
        let m = p.a.nrows();
        let a = p.a.as_slice();
        let column = |k: usize| &a[k * m..(k + 1) * m];
        let inverse = &self.inverse;
        let at = &self.at;
        for (k, (&x, (&lo, &hi))) in at.iter().zip(p.lower.iter().zip(&p.upper)).enumerate() {
            if self.is_basic[k] || lo == hi {
                continue;
            }
            let sigma = if x == lo { 1.0 } else { -1.0 };
            // y = M^-1 A_k sigma_k, so [da_B; dc] = -y and f_k = y_c: the last row.
            with_const_m!(m, mat_vec(inverse, column(k), &mut self.y));
            let y = |i: usize| sigma * self.y[i];
            let fall = y(m - 1);
            if fall.is_nan() || fall < -FLAT * force {
                return false;
            }
            if fall <= FLAT * force {
                self.flats += 1;
                self.flat_slack += fall.abs() * (hi - lo);
                // w_k: the basics, da_B = -y per unit of a_k, after the whole range.
                let start = self.flat_far.len();
                let mut inside = true;
                for (&b, i) in self.basic.iter().zip(0..) {
                    let v = at[b] - (hi - lo) * y(i);
                    inside &= p.lower[b] < v && v < p.upper[b];
                    self.flat_far.push(v);
                }
                if inside {
                    self.full_flats.push(FullFlat {
                        muscle: k,
                        sigma,
                        slip: fall.abs() * (hi - lo),
                    });
                } else {
                    self.flat_far.truncate(start);
                }
                continue;
            }
            // The edge is open while t <= the first t where a_k or a basic reaches
            // a limit.
            let mut open_until = hi - lo;
            for (&b, i) in self.basic.iter().zip(0..) {
                let rate = -y(i);
                self.rates.push(rate);
                let room = if rate > 0.0 {
                    p.upper[b] - at[b]
                } else {
                    p.lower[b] - at[b]
                };
                if rate != 0.0 {
                    open_until = open_until.min(room / rate);
                }
            }
            self.edge_of[k] = self.edges.len();
            self.edges.push(Edge {
                muscle: k,
                sigma,
                fall,
                open_until,
            });
        }
        self.force = force;
        true
    }

    /// The bounds over F(s) known in closed form (0 <= s < c) into `lower` /
    /// `upper`, NaN for the rest; false when none is (and none will be at any
    /// smaller s).
    pub fn bounds_at(&mut self, p: &ForceProblem, s: f64) -> bool {
        self.lower.fill(f64::NAN);
        self.upper.fill(f64::NAN);
        let c = self.force;
        if !(c > 0.0 && (0.0..c).contains(&s)) {
            return false;
        }
        let nb = self.basic.len();
        self.reach.clear();
        let mut open = 0;
        for e in &self.edges {
            let t = (c - s) / e.fall;
            let within = t <= e.open_until;
            open += usize::from(within);
            self.reach.push(if within { t } else { f64::NAN });
        }
        if open == 0 {
            return false;
        }
        // F(s) = conv{v_k}: every bound is over the edge points.
        let whole = open == self.edges.len() && self.flats == 0;
        for j in 0..self.at.len() {
            if self.is_basic[j] {
                if whole {
                    (self.lower[j], self.upper[j]) = (f64::INFINITY, f64::NEG_INFINITY);
                }
                continue;
            }
            if p.lower[j] == p.upper[j] {
                (self.lower[j], self.upper[j]) = (self.at[j], self.at[j]);
                continue;
            }
            // The near bound, from the point of an open edge other than j's (every
            // edge point but v_j keeps a_j at its limit).
            let own_open = self.reach.get(self.edge_of[j]).is_some_and(|t| !t.is_nan());
            if open > usize::from(own_open) {
                if self.at[j] == p.lower[j] {
                    self.lower[j] = self.at[j];
                } else {
                    self.upper[j] = self.at[j];
                }
            }
        }
        for (e, (edge, &t)) in self.edges.iter().zip(&self.reach).enumerate() {
            if t.is_nan() || !(whole || self.flat_slack <= FAR_ERROR * edge.fall) {
                continue;
            }
            let k = edge.muscle;
            let vk = (self.at[k] + edge.sigma * t).clamp(p.lower[k], p.upper[k]);
            if edge.sigma > 0.0 {
                self.upper[k] = vk;
            } else {
                self.lower[k] = vk;
            }
            if whole && self.edges.len() == 1 {
                // F(s) is the single point v_k.
                (self.lower[k], self.upper[k]) = (vk, vk);
            }
            if whole {
                let rates = &self.rates[e * nb..(e + 1) * nb];
                for (&b, &rate) in self.basic.iter().zip(rates) {
                    let v = (self.at[b] + t * rate).clamp(p.lower[b], p.upper[b]);
                    self.lower[b] = self.lower[b].min(v);
                    self.upper[b] = self.upper[b].max(v);
                }
            }
        }
        for (f, flat) in self.full_flats.iter().enumerate() {
            let far = &self.flat_far[f * nb..(f + 1) * nb];
            if self.descends_from(p, far, flat.slip) {
                let k = flat.muscle;
                if flat.sigma > 0.0 {
                    self.upper[k] = p.upper[k];
                } else {
                    self.lower[k] = p.lower[k];
                }
            }
        }
        true
    }

    /// Whether some open edge h (its reach t_h from the last `bounds_at`) takes
    /// a face point with basics `far` down to F(s) within the limits: the basics
    /// far + t da_B^h and a_h = a*_h + sigma_h t for every t within
    /// `slip` / f_h of t_h (round-off in the point's c). Linear in t, so the two
    /// ends decide.
    fn descends_from(&self, p: &ForceProblem, far: &[f64], slip: f64) -> bool {
        let nb = self.basic.len();
        self.edges
            .iter()
            .zip(&self.reach)
            .enumerate()
            .any(|(e, (edge, &t))| {
                let spread = slip / edge.fall;
                let h = edge.muscle;
                if t.is_nan() || t < spread || t + spread > p.upper[h] - p.lower[h] {
                    return false;
                }
                let rates = &self.rates[e * nb..(e + 1) * nb];
                [t - spread, t + spread].iter().all(|&t| {
                    (self.basic.iter().zip(far).zip(rates)).all(|((&b, &v), &rate)| {
                        let v = v + t * rate;
                        p.lower[b] < v && v < p.upper[b]
                    })
                })
            })
    }
}

/// Whether |M M^-1 - I| <= 1e-10 entrywise (m x m, row-major; m a literal at
/// the call, `with_const_m`): row i of the product, sum_k M_ik (row k of M^-1),
/// is accumulated in `row`.
#[inline(always)]
fn near_inverse(m: usize, mat: &[f64], inverse: &[f64], row: &mut [f64]) -> bool {
    let row = &mut row[..m];
    for i in 0..m {
        row.fill(0.0);
        for (&mik, inv_k) in mat[i * m..(i + 1) * m].iter().zip(inverse.chunks_exact(m)) {
            for (r, &v) in row.iter_mut().zip(inv_k) {
                *r += mik * v;
            }
        }
        row[i] -= 1.0;
        if row.iter().any(|e| e.is_nan() || e.abs() > 1e-10) {
            return false;
        }
    }
    true
}

#[cfg(test)]
mod tests;
