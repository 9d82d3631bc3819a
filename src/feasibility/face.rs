//! The activation bounds near maximal force in closed form, from the optimal
//! vertex of the max-force LP, with no bound LP.
//!
//! Near alpha = 1 the bound LPs ask for min / max a_j over
//!   F(s) = {a : A a = s tau, lo <= a <= hi},  s just below c = c(d),
//! a sliver of P = {(a, c') : A a - c' tau = 0, lo <= a <= hi} under its top
//! vertex (a*, c). Let the vertex be simple: the m - 1 muscles strictly inside
//! their limits (set B) and c' form a basis, M = [A_B, -tau] (m x m). P lies in
//! the vertex's tangent cone, whose edges are one per muscle k at a limit: a_k
//! leaves it by sigma_k t (sigma_k = +1 at lo_k, -1 at hi_k) and the basis follows,
//!   M [da_B; dc] = -sigma_k A_k.
//! If c' falls along every edge (dc_k < 0), the cone's slice at c' = s is the
//! simplex with vertices v_k = a* + t_k (sigma_k e_k + da_B), t_k = (c - s) / -dc_k.
//! If every v_k is within the limits, it lies in P (convexity), so
//! F(s) = conv{v_k} exactly and min / max a_j over F(s) are over the v_k.
//! Otherwise (a degenerate or non-unique optimum, or s so far below c that a v_k
//! leaves the limits) the closed form does not apply and the LPs decide.
//! Since t_k grows with c - s, once it fails at some s it fails below it too.

use nalgebra::{DMatrix, DVector};

use super::problem::ForceProblem;

/// The edges of the max-force optimum's tangent cone, for `bounds_at`. Buffers
/// are reused from direction to direction.
#[derive(Debug, Clone)]
pub struct OptimalFace {
    /// c(d); 0 when `edges` does not describe a simple vertex with a unique optimum.
    force: f64,
    /// The optimal activation a*.
    at: Vec<f64>,
    /// B: the muscles strictly inside their limits at a*.
    basic: Vec<usize>,
    /// Per edge: the muscle k leaving its limit, sigma_k, -dc_k.
    edges: Vec<(usize, f64, f64)>,
    /// Per edge, the basics' rates da_B (|B| values each).
    rates: Vec<f64>,
    /// M, its inverse and their product (to check the inverse).
    basis: DMatrix<f64>,
    inverse: DMatrix<f64>,
    product: DMatrix<f64>,
    y: DVector<f64>,
    /// [min, max] of a_j over F(s), per muscle, from the last `bounds_at` that held.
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
            edges: Vec::with_capacity(n),
            rates: Vec::with_capacity(n * m),
            basis: DMatrix::zeros(m, m),
            inverse: DMatrix::zeros(m, m),
            product: DMatrix::zeros(m, m),
            y: DVector::zeros(m),
            lower: vec![0.0; n],
            upper: vec![0.0; n],
        }
    }

    /// Reads the vertex (a*, c) of the max-force LP along tau; returns whether it
    /// is simple with a unique optimum (else `bounds_at` always declines).
    /// a* must come from a vertex solver: the muscles at a limit equal it exactly.
    pub fn set_vertex(
        &mut self,
        p: &ForceProblem,
        tau: &DVector<f64>,
        at: &[f64],
        force: f64,
    ) -> bool {
        self.force = 0.0;
        self.edges.clear();
        self.rates.clear();
        let (m, n) = p.a.shape();
        if !(force.is_finite() && force > 0.0) || m == 0 {
            return false;
        }
        self.at.copy_from_slice(at);
        self.basic.clear();
        self.basic
            .extend((0..n).filter(|&k| at[k] != p.lower[k] && at[k] != p.upper[k]));
        if self.basic.len() != m - 1 {
            return false;
        }
        for (col, &b) in self.basic.iter().enumerate() {
            self.basis.set_column(col, &p.a.column(b));
        }
        self.basis.set_column(m - 1, tau);
        self.basis.column_mut(m - 1).neg_mut();
        self.inverse.copy_from(&self.basis);
        if !self.inverse.try_inverse_mut() {
            return false;
        }
        // An inverse this far from exact means a basis too ill-conditioned to
        // trust the signs of dc_k.
        self.product.gemm(1.0, &self.basis, &self.inverse, 0.0);
        for i in 0..m {
            self.product[(i, i)] -= 1.0;
        }
        if self.product.amax().is_nan() || self.product.amax() > 1e-10 {
            return false;
        }
        let y = &mut self.y;
        for (k, (&a, (&lo, &hi))) in at.iter().zip(p.lower.iter().zip(&p.upper)).enumerate() {
            if a != lo && a != hi || lo == hi {
                continue;
            }
            let sigma = if a == lo { 1.0 } else { -1.0 };
            // y = M^-1 A_k sigma_k, so [da_B; dc] = -y.
            self.inverse.mul_to(&p.a.column(k), y);
            let fall = sigma * y[m - 1];
            if fall.is_nan() || fall <= 0.0 {
                return false;
            }
            self.edges.push((k, sigma, fall));
            self.rates
                .extend(y.iter().take(m - 1).map(|&yi| -sigma * yi));
        }
        if self.edges.is_empty() {
            return false;
        }
        self.force = force;
        true
    }

    /// [min, max] of a_j over F(s) for every muscle into `lower` / `upper`, when
    /// the closed form applies at s (0 <= s < c); false when the LPs must decide.
    pub fn bounds_at(&mut self, p: &ForceProblem, s: f64) -> bool {
        let c = self.force;
        if !(c > 0.0 && (0.0..c).contains(&s)) {
            return false;
        }
        let nb = self.basic.len();
        for j in 0..self.at.len() {
            // Fixed muscles, and muscles at a limit on every vertex but their own.
            self.lower[j] = self.at[j];
            self.upper[j] = self.at[j];
        }
        for &b in &self.basic {
            self.lower[b] = f64::INFINITY;
            self.upper[b] = f64::NEG_INFINITY;
        }
        let single = self.edges.len() == 1;
        for (e, &(k, sigma, fall)) in self.edges.iter().enumerate() {
            let t = (c - s) / fall;
            let (lo, hi) = (p.lower[k], p.upper[k]);
            let vk = self.at[k] + sigma * t;
            if !(lo <= vk && vk <= hi) {
                return false;
            }
            if single {
                (self.lower[k], self.upper[k]) = (vk, vk);
            } else {
                self.lower[k] = self.lower[k].min(vk);
                self.upper[k] = self.upper[k].max(vk);
            }
            for (&b, &rate) in self.basic.iter().zip(&self.rates[e * nb..(e + 1) * nb]) {
                let v = self.at[b] + t * rate;
                if !(p.lower[b] <= v && v <= p.upper[b]) {
                    return false;
                }
                self.lower[b] = self.lower[b].min(v);
                self.upper[b] = self.upper[b].max(v);
            }
        }
        true
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::feasibility::vectormap::{MaxForce, Workspace, bound_at, max_force};
    use crate::lp::clarabel::Clarabel;
    use crate::lp::simplex::Simplex;

    /// A random limb-like problem: m dofs, n muscles, entries in [-1, 1], a few
    /// activation floors and ceilings; xorshift so the test needs no crate.
    fn random_problem(seed: &mut u64, m: usize, n: usize) -> (ForceProblem, DVector<f64>) {
        let mut next = || {
            *seed ^= *seed << 13;
            *seed ^= *seed >> 7;
            *seed ^= *seed << 17;
            (*seed >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
        };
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

    /// Wherever the closed form applies, its [min, max] of every muscle equals the
    /// bound LPs' at the same force: clarabel (interior point, ~1e-8 residuals)
    /// within 1e-7 and a cold two-phase simplex within 1e-9. It must apply to most
    /// optima just below c (s = (1 - 1e-9) c) and decline somewhere further down.
    #[test]
    fn closed_form_bounds_equal_the_bound_lps() {
        let mut seed = 0x9e37_79b9_7f4a_7c15u64;
        let (mut vertices, mut applied, mut declined) = (0, [0usize; 4], [0usize; 4]);
        let fractions = [1.0 - 1e-9, 1.0 - 1e-5, 0.99, 0.8];
        for trial in 0..60 {
            let (m, n) = (2 + trial % 4, 8 + trial % 9);
            let (p, tau) = random_problem(&mut seed, m, n);
            let mut ws = Workspace::new(&p);
            let Ok(MaxForce::Ok { force, activation }) =
                max_force(&p, &tau, &mut Simplex::new(), &mut ws)
            else {
                continue;
            };
            let mut face = OptimalFace::new(&p);
            if !face.set_vertex(&p, &tau, &activation, force) {
                continue;
            }
            vertices += 1;
            for (f, &fraction) in fractions.iter().enumerate() {
                let s = fraction * force;
                if !face.bounds_at(&p, s) {
                    declined[f] += 1;
                    continue;
                }
                applied[f] += 1;
                for j in 0..n {
                    for upper in [false, true] {
                        let got = if upper { face.upper[j] } else { face.lower[j] };
                        let lp = |solver: &mut dyn crate::lp::LpSolver, ws: &mut Workspace| {
                            bound_at(&p, &tau, s, j, upper, usize::MAX, solver, ws)
                                .unwrap()
                                .unwrap()
                        };
                        let clarabel = lp(&mut Clarabel::new(), &mut ws);
                        let cold = lp(&mut Simplex::new(), &mut ws);
                        assert!(
                            (got - clarabel).abs() <= 1e-7 && (got - cold).abs() <= 1e-9,
                            "trial {trial} s = {fraction} c, muscle {j} upper {upper}: \
                             closed form {got}, clarabel {clarabel}, simplex {cold}"
                        );
                    }
                }
            }
        }
        println!(
            "{vertices} simple optima of 60; closed form at {fractions:?} c: applied {applied:?}, declined {declined:?}"
        );
        assert!(
            vertices >= 45,
            "only {vertices} of 60 optima were simple vertices"
        );
        assert!(applied[0] == vertices, "applied {applied:?} of {vertices}");
        assert!(declined[3] > 0, "never declined: {declined:?}");
    }

    /// A muscle that produces no torque can take any activation at maximal force:
    /// the optimum is not unique (c does not fall along its edge) and the closed
    /// form declines.
    #[test]
    fn a_non_unique_optimum_is_left_to_the_lps() {
        let mut seed = 7u64;
        let (mut p, tau) = random_problem(&mut seed, 3, 8);
        p.a.column_mut(5).fill(0.0);
        p.lower[5] = 0.0;
        p.upper[5] = 1.0;
        let mut ws = Workspace::new(&p);
        let Ok(MaxForce::Ok { force, activation }) =
            max_force(&p, &tau, &mut Simplex::new(), &mut ws)
        else {
            panic!("no max force");
        };
        let mut face = OptimalFace::new(&p);
        assert!(
            !(face.set_vertex(&p, &tau, &activation, force)
                && face.bounds_at(&p, force * (1.0 - 1e-9)))
        );
    }
}
