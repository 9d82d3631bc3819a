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
//! everything when the vertex is degenerate. Since t_k grows with c - s, an edge closed at some s stays
//! closed below it.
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
mod tests {
    use super::*;
    use crate::feasibility::vectormap::{MaxForce, Workspace, bound_at, max_force};
    use crate::lp::clarabel::Clarabel;
    use crate::lp::simplex::Simplex;
    use nalgebra::DMatrix;

    /// A random limb-like problem: m dofs, n muscles, entries in [-1, 1], a few
    /// activation floors and ceilings; xorshift so the test needs no crate.
    fn random_problem(seed: &mut u64, m: usize, n: usize) -> (ForceProblem, DVector<f64>) {
        let mut next = || uniform(seed);
        let a = DMatrix::from_fn(m, n, |_, _| next());
        let tau = DVector::from_fn(m, |_, _| next());
        let (mut lower, mut upper) = (vec![0.0; n], vec![1.0; n]);
        for k in 0..n {
            match next() {
                x if x > 0.8 => lower[k] = 0.2,
                x if x < -0.8 => upper[k] = 0.5,
                _ => {}
            }
        }
        let p = ForceProblem {
            a,
            jv_t: DMatrix::zeros(m, 3),
            lower,
            upper,
            muscles: (0..n).map(|k| format!("m{k}")).collect(),
        };
        (p, tau)
    }

    /// Every bound `bounds_at` gives at s equals the bound LP's at the same force:
    /// clarabel (interior point, ~1e-8 residuals) within 1e-7 and a cold two-phase
    /// simplex within 1e-9. Returns how many bounds it gave and how many it left.
    fn check_against_lps(
        p: &ForceProblem,
        tau: &DVector<f64>,
        face: &mut OptimalFace,
        s: f64,
    ) -> (usize, usize) {
        let mut ws = Workspace::new(p);
        let (mut given, mut left) = (0, 0);
        if !face.bounds_at(p, s) {
            assert!(face.lower.iter().chain(&face.upper).all(|v| v.is_nan()));
            return (0, 2 * p.n_muscles());
        }
        for j in 0..p.n_muscles() {
            for upper in [false, true] {
                let got = if upper { face.upper[j] } else { face.lower[j] };
                if got.is_nan() {
                    left += 1;
                    continue;
                }
                given += 1;
                let lp = |solver: &mut dyn crate::lp::LpSolver, ws: &mut Workspace| {
                    bound_at(p, tau, s, j, upper, usize::MAX, solver, ws)
                };
                // Clarabel may stop short (AlmostSolved) on a thin slab; the cold
                // simplex must always agree.
                let clarabel = lp(&mut Clarabel::new(), &mut ws).ok().flatten();
                let cold = lp(&mut Simplex::new(), &mut ws).unwrap().unwrap();
                assert!(
                    clarabel.is_none_or(|c| (got - c).abs() <= 1e-7) && (got - cold).abs() <= 1e-9,
                    "s = {s}, muscle {j} upper {upper}: closed form {got}, clarabel \
                     {clarabel:?}, simplex {cold}"
                );
            }
        }
        (given, left)
    }

    /// The next xorshift number, uniform in [-1, 1).
    fn uniform(seed: &mut u64) -> f64 {
        *seed ^= *seed << 13;
        *seed ^= *seed >> 7;
        *seed ^= *seed << 17;
        (*seed >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
    }

    /// The max-force vertex of a problem, if it is simple.
    fn vertex(p: &ForceProblem, tau: &DVector<f64>) -> Option<(OptimalFace, f64)> {
        let mut ws = Workspace::new(p);
        let Ok(MaxForce::Ok { force, activation }) =
            max_force(p, tau, &mut Simplex::new(), &mut ws)
        else {
            return None;
        };
        let mut face = OptimalFace::new(p);
        face.set_vertex(p, tau, &activation, force)
            .then_some((face, force))
    }

    const FRACTIONS: [f64; 4] = [1.0 - 1e-9, 1.0 - 1e-5, 0.99, 0.8];

    /// `advance` re-solves the max-force LP on the vertex held, along a path of taus
    /// moved from the first by growing steps, each from the last: wherever it gives
    /// a force, that force is a cold simplex's within 1e-9 and clarabel's within 1e-7
    /// (relative), its activation produces it within the limits, and the face it
    /// leaves gives the bound LPs' values (`check_against_lps`); the next step
    /// advances from that face. Where it declines it holds no vertex, and the path
    /// goes on from the simplex's optimum (`set_vertex`). Along -tau the basis gives
    /// c < 0 and it declines.
    #[test]
    fn advanced_vertices_are_the_max_force_optima() {
        let mut seed = 0x5851_f42d_4c95_7f2du64;
        let (mut advanced, mut chained, mut declined, mut resumed) = (0, 0, 0, 0);
        for trial in 0..60 {
            let (m, n) = (2 + trial % 4, 8 + trial % 9);
            let (p, tau) = random_problem(&mut seed, m, n);
            let Some((mut face, _)) = vertex(&p, &tau) else {
                continue;
            };
            let mut back = face.clone();
            assert_eq!(back.advance(&p, &-&tau), None, "trial {trial}: along -tau");
            assert_eq!(back.advance(&p, &tau), None, "trial {trial}: a vertex held");
            let (mut current, mut from_advance) = (tau.clone(), false);
            for step in [1e-6, 1e-4, 1e-3, 1e-2, 3e-2, 0.1, 0.3] {
                let moved = DVector::from_fn(m, |i, _| current[i] + step * uniform(&mut seed));
                let mut ws = Workspace::new(&p);
                let mut lp = |solver: &mut dyn crate::lp::LpSolver| match max_force(
                    &p, &moved, solver, &mut ws,
                ) {
                    Ok(MaxForce::Ok { force, activation }) => (force, activation),
                    other => panic!("trial {trial}: max force {other:?}"),
                };
                let ((cold, at_cold), (clarabel, _)) =
                    (lp(&mut Simplex::new()), lp(&mut Clarabel::new()));
                current = moved.clone();
                let Some(force) = face.advance(&p, &moved) else {
                    declined += 1;
                    assert_eq!(face.advance(&p, &moved), None, "trial {trial}: held");
                    from_advance = false;
                    if face.set_vertex(&p, &moved, &at_cold, cold) {
                        resumed += 1;
                        continue;
                    }
                    break;
                };
                advanced += 1;
                chained += usize::from(from_advance);
                from_advance = true;
                assert!(
                    (force - cold).abs() <= 1e-9 * cold && (force - clarabel).abs() <= 1e-7 * cold,
                    "trial {trial}, step {step}: advanced {force}, simplex {cold}, clarabel \
                     {clarabel}"
                );
                let a = face.activation();
                let residual = &p.a * DVector::from_column_slice(a) - &moved * force;
                assert!(
                    residual.amax() <= 1e-9 * (1.0 + force),
                    "trial {trial}: {residual}"
                );
                for (k, &x) in a.iter().enumerate() {
                    assert!(
                        p.lower[k] <= x && x <= p.upper[k],
                        "trial {trial}: a_{k} = {x}"
                    );
                }
                for fraction in FRACTIONS {
                    check_against_lps(&p, &moved, &mut face, fraction * force);
                }
            }
        }
        println!(
            "advance: {advanced} vertices re-solved ({chained} from an advanced face), \
             {declined} declined ({resumed} resumed from the simplex's optimum)"
        );
        assert!(
            advanced >= 100 && chained >= 50 && declined >= 10 && resumed >= 5,
            "{advanced} re-solved ({chained} chained), {declined} declined ({resumed} resumed)"
        );
    }

    /// Random problems, whose optima are unique: wherever the closed form applies
    /// its bounds are the LPs'. Just below c it must give every bound of every
    /// simple vertex, and further down decline somewhere.
    #[test]
    fn closed_form_bounds_equal_the_bound_lps() {
        let mut seed = 0x9e37_79b9_7f4a_7c15u64;
        let (mut vertices, mut whole, mut declined) = (0, [0usize; 4], [0usize; 4]);
        for trial in 0..60 {
            let (m, n) = (2 + trial % 4, 8 + trial % 9);
            let (p, tau) = random_problem(&mut seed, m, n);
            let Some((mut face, force)) = vertex(&p, &tau) else {
                continue;
            };
            vertices += 1;
            for (f, &fraction) in FRACTIONS.iter().enumerate() {
                let (given, left) = check_against_lps(&p, &tau, &mut face, fraction * force);
                whole[f] += usize::from(left == 0);
                declined[f] += usize::from(given == 0);
            }
        }
        println!(
            "{vertices} simple optima of 60; at {FRACTIONS:?} c: every bound given \
             {whole:?}, none {declined:?}"
        );
        assert!(
            vertices >= 45,
            "only {vertices} of 60 optima were simple vertices"
        );
        assert!(whole[0] == vertices, "whole {whole:?} of {vertices}");
        assert!(declined[3] > 0, "never declined: {declined:?}");
    }

    /// Joint m - 1 alone limits the force when the muscles that do not cross it
    /// (`free` of them, strong) can balance any torque at the other joints: the
    /// optimum is then a whole face, along which those muscles move freely (flat
    /// edges). The far bounds of the muscles crossing that joint are still in closed
    /// form, and so is a free muscle's range when the face reaches both its limits;
    /// every bound given equals the LPs', and the rest are left to them.
    #[test]
    fn along_flat_edges_the_limits_the_face_reaches_are_given() {
        let mut seed = 0x2545_f491_4f6c_dd1du64;
        let (mut faces, mut given, mut left, mut far) = (0, 0, 0, 0);
        let (mut free_given, mut free_left) = (0, 0);
        for trial in 0..40 {
            let (m, n, free) = (3 + trial % 3, 12 + trial % 5, 6);
            let (mut p, mut tau) = random_problem(&mut seed, m, n);
            for k in 0..free {
                p.a[(m - 1, k)] = 0.0;
                for i in 0..m - 1 {
                    p.a[(i, k)] *= 20.0;
                }
            }
            tau[m - 1] = tau[m - 1].abs().max(0.2);
            let Some((mut face, force)) = vertex(&p, &tau) else {
                continue;
            };
            if face.flats == 0 {
                continue;
            }
            faces += 1;
            for fraction in FRACTIONS {
                let (g, l) = check_against_lps(&p, &tau, &mut face, fraction * force);
                given += g;
                left += l;
            }
            face.bounds_at(&p, FRACTIONS[0] * force);
            for k in 0..free {
                for v in [face.lower[k], face.upper[k]] {
                    assert!(
                        v.is_nan() || v == p.lower[k] || v == p.upper[k],
                        "trial {trial}: free muscle {k}'s bound {v} is not at a limit"
                    );
                }
                let both = !face.lower[k].is_nan() && !face.upper[k].is_nan();
                free_given += usize::from(both);
                free_left += usize::from(!both);
            }
            far += (free..n)
                .filter(|&k| {
                    let inside = |v: f64| p.lower[k] < v && v < p.upper[k];
                    inside(face.lower[k]) || inside(face.upper[k])
                })
                .count();
        }
        println!(
            "{faces} optima with flat edges: {given} bounds given ({far} just off a limit \
             at 1 - 1e-9), {left} left; free muscles with their whole range given at \
             1 - 1e-9: {free_given}, not: {free_left}"
        );
        assert!(faces >= 12, "only {faces} of 40 optima had flat edges");
        assert!(
            given > 0 && left > 0 && far > 0 && free_given > 0 && free_left > 0,
            "given {given} ({far}), left {left}, free {free_given} / {free_left}"
        );
    }

    /// A muscle that produces no torque can take any activation at maximal force:
    /// the optimum is not unique (a flat edge the basics need not follow), and
    /// that muscle's whole range [0, 1] is given, as are the others, equal to the
    /// LPs'.
    #[test]
    fn a_muscle_free_on_the_optimal_face_gets_its_whole_range() {
        let mut seed = 7u64;
        let (mut p, tau) = random_problem(&mut seed, 3, 8);
        p.a.column_mut(5).fill(0.0);
        p.lower[5] = 0.0;
        p.upper[5] = 1.0;
        let (mut face, force) = vertex(&p, &tau).expect("a simple vertex");
        let (given, _) = check_against_lps(&p, &tau, &mut face, force * (1.0 - 1e-9));
        assert!(given > 0);
        assert_eq!((face.lower[5], face.upper[5]), (0.0, 1.0));
    }
}
