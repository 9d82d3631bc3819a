//! The solver's copies of the last two distinct constraint matrices, recognised
//! bitwise, so slots stay warm while a sweep alternates between two matrices.

use super::kernels::same_bits;
use crate::lp::LpError;

/// A copy of a constraint matrix (column-major) and its generation number.
#[derive(Debug, Default)]
pub(super) struct CachedA {
    pub(super) a: Vec<f64>,
    /// A row-major (at[i n + j] = A_ij), for the vectorised row products
    /// y^T A and rho^T A.
    pub(super) at: Vec<f64>,
    pub(super) m: usize,
    pub(super) n: usize,
    pub(super) generation: u64,
    /// The generation of the cached matrix of the same shape seen just before this
    /// one (else 0), and the columns in which the two differ: a basis built for `base`
    /// is brought to this matrix by column updates instead of a refactorisation
    /// (`Core::adopt_columns`).
    pub(super) base: u64,
    pub(super) changed: Vec<usize>,
}

/// The last two distinct matrices seen (a sweep alternates between the
/// max-force matrix and the bound LPs' fixed one), each with a generation
/// number; a slot's B^-1 is reused only if it was built for the same generation.
#[derive(Debug, Default)]
pub(super) struct Matrices {
    pub(super) entries: [CachedA; 2],
    /// Index into `entries` of the most recently used one.
    recent: usize,
    generation: u64,
}

impl Matrices {
    /// The most recently used matrix.
    pub(super) fn recent(&self) -> &CachedA {
        &self.entries[self.recent]
    }

    /// The generation of `a` (m x n, column-major), caching a copy if it is new.
    pub(super) fn generation_of(&mut self, a: &[f64], m: usize, n: usize) -> Result<u64, LpError> {
        for k in [self.recent, 1 - self.recent] {
            let e = &self.entries[k];
            if e.generation != 0 && e.m == m && e.n == n && same_bits(&e.a, a) {
                self.recent = k;
                return Ok(e.generation);
            }
        }
        if a.iter().any(|v| !v.is_finite()) {
            return Err(LpError::NotConverged(
                "A contains a non-finite value".into(),
            ));
        }
        // The base for column updates: the cached matrix of the same shape, the most
        // recent first (a sweep's max-force matrices differ from one direction to the
        // next in their last column only).
        let k = 1 - self.recent;
        let (mut changed, mut base) = (std::mem::take(&mut self.entries[k].changed), 0);
        changed.clear();
        let same_shape = [self.recent, k].into_iter().find(|&c| {
            let e = &self.entries[c];
            e.generation != 0 && (e.m, e.n) == (m, n)
        });
        if let Some(b) = same_shape {
            let old = &self.entries[b].a;
            for j in 0..n {
                if !same_bits(&old[j * m..(j + 1) * m], &a[j * m..(j + 1) * m]) {
                    changed.push(j);
                }
            }
            base = self.entries[b].generation;
        }
        self.generation += 1;
        let e = &mut self.entries[k];
        (e.changed, e.base) = (changed, base);
        e.a.clear();
        e.a.extend_from_slice(a);
        e.at.clear();
        e.at.resize(m * n, 0.0);
        for j in 0..n {
            for i in 0..m {
                e.at[i * n + j] = a[j * m + i];
            }
        }
        (e.m, e.n, e.generation) = (m, n, self.generation);
        self.recent = k;
        Ok(self.generation)
    }
}
