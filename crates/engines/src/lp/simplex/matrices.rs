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
    /// Scratch: the columns in which the matrix asked about differs from the
    /// recent entry and from the older one.
    from_recent: Vec<usize>,
    from_older: Vec<usize>,
}

impl Matrices {
    /// The most recently used matrix.
    pub(super) fn recent(&self) -> &CachedA {
        &self.entries[self.recent]
    }

    /// The generation of `a` (m x n, column-major), caching a copy if it is new.
    /// One pass per cached matrix of a's shape finds the columns where it
    /// differs; a new matrix is checked for non-finite values in those columns
    /// only (the rest equal an accepted matrix's) and written over the older
    /// entry column by column where that holds a's shape (a sweep's max-force
    /// matrices differ in their last column only).
    pub(super) fn generation_of(&mut self, a: &[f64], m: usize, n: usize) -> Result<u64, LpError> {
        let (r, k) = (self.recent, 1 - self.recent);
        let fits = |e: &CachedA| e.generation != 0 && (e.m, e.n) == (m, n) && e.a.len() == a.len();
        let (recent_fits, older_fits) = (fits(&self.entries[r]), fits(&self.entries[k]));
        if recent_fits {
            differing_columns(&self.entries[r].a, a, m, &mut self.from_recent);
            if self.from_recent.is_empty() {
                return Ok(self.entries[r].generation);
            }
        }
        if older_fits {
            differing_columns(&self.entries[k].a, a, m, &mut self.from_older);
            if self.from_older.is_empty() {
                self.recent = k;
                return Ok(self.entries[k].generation);
            }
        }
        // The base for column updates: the cached matrix of the same shape, the
        // most recent first, and the columns in which a differs from it.
        let (base, changed) = match (recent_fits, older_fits) {
            (true, _) => (self.entries[r].generation, &self.from_recent),
            (false, true) => (self.entries[k].generation, &self.from_older),
            (false, false) => (0, &self.from_recent),
        };
        let finite = |j: usize| a[j * m..(j + 1) * m].iter().all(|v| v.is_finite());
        let all_finite = if base == 0 {
            (0..n).all(finite)
        } else {
            changed.iter().all(|&j| finite(j))
        };
        if !all_finite {
            return Err(LpError::NotConverged(
                "A contains a non-finite value".into(),
            ));
        }
        let mut kept = std::mem::take(&mut self.entries[k].changed);
        kept.clear();
        if base != 0 {
            kept.extend_from_slice(changed);
        }
        self.generation += 1;
        let e = &mut self.entries[k];
        (e.changed, e.base) = (kept, base);
        if older_fits {
            for &j in &self.from_older {
                e.a[j * m..(j + 1) * m].copy_from_slice(&a[j * m..(j + 1) * m]);
                for i in 0..m {
                    e.at[i * n + j] = a[j * m + i];
                }
            }
        } else {
            e.a.clear();
            e.a.extend_from_slice(a);
            e.at.clear();
            e.at.resize(m * n, 0.0);
            for j in 0..n {
                for i in 0..m {
                    e.at[i * n + j] = a[j * m + i];
                }
            }
        }
        (e.m, e.n, e.generation) = (m, n, self.generation);
        self.recent = k;
        Ok(self.generation)
    }
}

/// The columns (m values each) in which `old` and `new` differ bitwise, into `out`.
/// A sweep's matrices are equal or differ in their last column only (the
/// max-force LPs' -tau_d), so that case is one vectorised pass over the rest
/// and one over the last column; otherwise column by column.
fn differing_columns(old: &[f64], new: &[f64], m: usize, out: &mut Vec<usize>) {
    out.clear();
    let m = m.max(1);
    let last = old.len().saturating_sub(m);
    if same_bits(&old[..last], &new[..last]) {
        if !same_bits(&old[last..], &new[last..]) {
            out.push(last / m);
        }
        return;
    }
    let columns = old.chunks_exact(m).zip(new.chunks_exact(m));
    for (j, (o, c)) in columns.enumerate() {
        if !same_bits(o, c) {
            out.push(j);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::differing_columns;

    /// Every set of changed columns of a 3 x 5 matrix (the last alone, none,
    /// others with or without the last) is found, as a plain column-by-column
    /// comparison finds it; -0.0 differs from 0.0 bitwise.
    #[test]
    fn differing_columns_are_those_a_plain_comparison_finds() {
        let (m, n) = (3, 5);
        let old: Vec<f64> = (0..m * n).map(|k| k as f64 * 0.5).collect();
        let mut out = vec![];
        for mask in 0u32..(1 << n) {
            let mut new = old.clone();
            for j in (0..n).filter(|j| mask & (1 << j) != 0) {
                new[j * m + (j % m)] = if old[j * m + (j % m)] == 0.0 {
                    -0.0
                } else {
                    7.0
                };
            }
            differing_columns(&old, &new, m, &mut out);
            let expected: Vec<usize> = (0..n).filter(|j| mask & (1 << j) != 0).collect();
            assert_eq!(out, expected, "mask {mask:b}");
        }
    }
}
