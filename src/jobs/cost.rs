//! What a job costs, estimated at admission from its request and its model's
//! size, so that no single request holds a worker for hours or a process's
//! memory: a limit on LP counts or walk steps alone lets a 2,000-muscle model
//! through at 100 times the work of the 31-muscle cats.
//!
//! Each estimate is a sum of unit costs:
//!
//!   LP work      = sum over LPs of muscles x dofs (a warm-started simplex's few
//!                  pivots each cost O(muscles x dofs)); an exact bound curve
//!                  counts as muscles pivots;
//!   set-up work  = sampler tasks x muscles^3 (the Chebyshev centre and the
//!                  inscribed ellipsoid factorise dense muscles-sized systems);
//!   walk work    = walk steps x muscles (one step updates every free muscle);
//!   result values = f64 values the result holds (directions x muscles for an
//!                  activation per direction, samples x muscles for samples):
//!                  the memory a run holds and the bytes it stores.

use crate::model::fields::{FieldError, Invalid};

/// Most LP work per job: the 50-million-LP job on the 31-muscle, 7-dof cat
/// model is 1.1e10.
pub(crate) const MAX_LP_WORK: u64 = 20_000_000_000;
/// Most sampler set-up work per job: one task on 300 muscles. The Chebyshev
/// centre's interior-point solve stops on a cancel between iterations only,
/// and one iteration's sparse factorisation grows as muscles^3: minutes at
/// 1,000 muscles and about 7 s at 500 (measured on 2 cores shared with
/// several builds), so about a second at 300; the whole solve took 27 minutes
/// at 2,000 (issue #38).
pub(crate) const MAX_SETUP_WORK: u64 = 27_000_000;
/// Most walk work per job: 200 million steps (the walk-step limit) on 50 muscles.
pub(crate) const MAX_WALK_WORK: u64 = 10_000_000_000;
/// Most values in one result: 512 MiB of f64, half the 1 GB that SQLite and
/// PostgreSQL store in one value (results are stored compressed, and a run
/// holds its result once or twice while encoding it).
pub(crate) const MAX_RESULT_VALUES: u64 = 64 << 20;

/// Most LP work of a `motion_vectormap` job: its frames are independent
/// sweeps that split over workers a few frames at a time, so no worker holds
/// more than a chunk; the 211-frame walk (43 muscles, 7 dofs) with
/// 2,000 directions and all 43 muscles' bounds at 6 alphas (218 M LPs) is
/// 6.6e10.
pub(crate) const MAX_MOTION_LP_WORK: u64 = 80_000_000_000;

/// A job's estimated cost, each with the request field that scales it.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Cost {
    pub(crate) lp_work: (u64, &'static str),
    /// The LP work limit when not [`MAX_LP_WORK`].
    pub(crate) lp_limit: Option<u64>,
    pub(crate) setup_work: (u64, &'static str),
    pub(crate) walk_work: (u64, &'static str),
    pub(crate) result_values: (u64, &'static str),
}

/// `a * b`, saturating: an estimate past u64 is past every limit.
pub(crate) fn mul(factors: &[u64]) -> u64 {
    factors.iter().fold(1u64, |acc, &f| acc.saturating_mul(f))
}

/// LP work and result values of one sweep over one model: per direction the
/// max- and min-force LPs and 2 x alphas x selected bound LPs, each muscles x
/// dofs; an activation per direction and the bounds (with `exact` curves, each
/// of the 2 x selected curves per direction as muscles pivots more).
pub fn sweep(
    directions: usize,
    alphas: usize,
    selected: usize,
    muscles: usize,
    dofs: usize,
    exact: bool,
) -> (u64, u64) {
    let (d, a, m, n, k) = (
        directions as u64,
        alphas as u64,
        selected as u64,
        muscles as u64,
        dofs as u64,
    );
    let bounds = mul(&[2, a, m]);
    let lps = mul(&[d, bounds.saturating_add(2)]);
    let mut work = mul(&[lps, n, k]);
    if exact {
        work = work.saturating_add(mul(&[d, 2, m, n, n, k]));
    }
    let values = mul(&[d, n.saturating_add(bounds).saturating_add(4)]);
    (work, values)
}

/// LP work and result values of a `motion_vectormap` job: [`sweep`] at each
/// of `frames` frames (without the activations per direction, which it does
/// not keep), and per frame its peak, counts and the range of each bound over
/// directions (4 values per muscle and alpha).
pub(crate) fn motion_sweep(
    frames: usize,
    directions: usize,
    alphas: usize,
    selected: usize,
    (muscles, dofs): (usize, usize),
) -> (u64, u64) {
    let (work, _) = sweep(directions, alphas, selected, muscles, dofs, false);
    let per_frame = mul(&[4, alphas as u64, selected as u64])
        .saturating_add(directions as u64)
        .saturating_add(8);
    (
        mul(&[work, frames as u64]),
        mul(&[per_frame, frames as u64]),
    )
}

impl Cost {
    /// Every estimate over its limit, as a field error naming the field that
    /// scales it, the estimate and the limit.
    pub fn check(&self) -> Result<(), Invalid> {
        let errors: Vec<FieldError> = [
            (
                self.lp_work,
                self.lp_limit.unwrap_or(MAX_LP_WORK),
                "LP work (LPs x muscles x dofs)",
            ),
            (self.setup_work, MAX_SETUP_WORK, "sampler set-up work (tasks x muscles^3)"),
            (self.walk_work, MAX_WALK_WORK, "walk work (walk steps x muscles)"),
            (self.result_values, MAX_RESULT_VALUES, "result size in values"),
        ]
        .into_iter()
        .filter(|((n, _), max, _)| n > max)
        .map(|((n, field), max, what)| {
            FieldError::new(
                field,
                format!(
                    "job too costly for this model: {what} would be {n:.3e}, the limit is {max:.3e}; \
                     ask for less or use a smaller model",
                    n = n as f64,
                    max = max as f64
                ),
            )
        })
        .collect();
        if errors.is_empty() {
            Ok(())
        } else {
            Err(Invalid(errors))
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn each_estimate_over_its_limit_names_its_field() {
        let ok = Cost {
            lp_work: (MAX_LP_WORK, "/directions"),
            lp_limit: None,
            setup_work: (MAX_SETUP_WORK, "/model"),
            walk_work: (MAX_WALK_WORK, "/samples"),
            result_values: (MAX_RESULT_VALUES, "/samples"),
        };
        ok.check().unwrap();
        let over = Cost {
            lp_work: (MAX_LP_WORK + 1, "/directions"),
            result_values: (mul(&[u64::MAX, 3]), "/samples"),
            ..ok
        };
        let Invalid(e) = over.check().unwrap_err();
        let paths: Vec<_> = e.iter().map(|e| e.path.as_str()).collect();
        assert_eq!(paths, ["/directions", "/samples"]);
        assert!(e[0].message.contains("2.000e10"), "{}", e[0].message);
        assert_eq!(mul(&[u64::MAX, 3]), u64::MAX);
    }
}
