//! A sweep's outcome: per direction its status, c(d), c_min(d), one
//! maximising activation and the selected muscles' bounds per alpha.

use nalgebra::DMatrix;

use crate::sphere::Directions;

/// The outcome of a direction, or of one alpha in a direction.
///
/// Per direction: `Ok` when c_min(d), c(d) and every bound LP solved (bounds of
/// infeasible alphas are absent by definition, not by failure); `Infeasible` when
/// no activation within the limits produces any force c d with c >= 0, not even
/// zero; `Unbounded` when J_v^T d = 0; `Failed` when some LP did not converge even
/// after its fallback (its numbers are NaN, never guessed).
/// Per alpha: `Infeasible` when alpha c(d) < c_min(d) (floors force more than
/// alpha c(d) along d); `Failed` when a bound LP of that alpha did not converge;
/// else the direction's status.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, utoipa::ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum DirectionStatus {
    Ok,
    /// No force along d within the limits (per alpha: not alpha c(d)).
    Infeasible,
    /// J_v^T d = 0: the structure, not the muscles, carries forces along d.
    Unbounded,
    /// A solver did not converge even after its fallback.
    Failed,
}

impl DirectionStatus {
    /// As a number in stored results: 0 ok, 1 infeasible, 2 unbounded, 3 failed.
    pub fn code(self) -> f64 {
        match self {
            DirectionStatus::Ok => 0.0,
            DirectionStatus::Infeasible => 1.0,
            DirectionStatus::Unbounded => 2.0,
            DirectionStatus::Failed => 3.0,
        }
    }

    /// The inverse of `code` (None for any other number).
    pub fn from_code(code: f64) -> Option<Self> {
        [
            DirectionStatus::Ok,
            DirectionStatus::Infeasible,
            DirectionStatus::Unbounded,
            DirectionStatus::Failed,
        ]
        .into_iter()
        .find(|s| s.code() == code)
    }
}

/// A whole vectormap, laid out for cheap narrowing by muscle and alpha.
#[derive(Debug, Clone, PartialEq)]
pub struct Vectormap {
    pub directions: Directions,
    /// c(d_k) in newtons (NaN where the status is not Ok).
    pub max_force: Vec<f64>,
    /// c_min(d_k) in newtons: the least force along d_k (0 without activation
    /// floors; NaN where c(d_k) is NaN or its LP failed).
    pub min_force: Vec<f64>,
    /// One maximising activation per direction, row k = direction k (n columns).
    pub activation_at_max: DMatrix<f64>,
    pub status: Vec<DirectionStatus>,
    pub alphas: Vec<f64>,
    /// alpha_status[ai * n_dirs + k]: the outcome of alpha ai in direction k.
    pub alpha_status: Vec<DirectionStatus>,
    /// Names of the muscles in `lower`/`upper`, in order.
    pub muscles: Vec<String>,
    /// lower[(mi * n_alphas + ai) * n_dirs + k]: min activation of muscle mi at alpha ai, direction k.
    pub lower: Vec<f64>,
    /// Same layout as `lower`, the maximum.
    pub upper: Vec<f64>,
    /// Number of LPs solved (the max-force LP once per direction, whether the
    /// solver or `OptimalFace::advance` solved it).
    pub lp_count: u64,
    /// Bounds known exactly without an LP (see `BoundPlan` and `face`).
    pub implied_bounds: u64,
    /// LPs the fast solver handed to its fallback.
    pub fallbacks: u64,
}

impl Vectormap {
    pub fn n_dirs(&self) -> usize {
        self.max_force.len()
    }

    /// The bound series of muscle `mi` at alpha `ai` (one value per direction).
    pub fn bound(&self, upper: bool, mi: usize, ai: usize) -> &[f64] {
        let n = self.n_dirs();
        let start = (mi * self.alphas.len() + ai) * n;
        let v = if upper { &self.upper } else { &self.lower };
        &v[start..start + n]
    }

    /// Widest alpha = 1 range over the bounded muscles per direction, i.e. how far
    /// the activation at maximal force is from unique (NaN if alpha 1 is absent).
    pub fn width_at_max(&self) -> Vec<f64> {
        let n = self.n_dirs();
        let Some(ai) = alpha_one(&self.alphas) else {
            return vec![f64::NAN; n];
        };
        let mut width = vec![0.0; n];
        for mi in 0..self.muscles.len() {
            let ranges = spread(self.bound(false, mi, ai), self.bound(true, mi, ai));
            widen(&mut width, ranges);
        }
        width
    }
}

/// The position of alpha = 1 among `alphas`, if it is one of them.
pub fn alpha_one(alphas: &[f64]) -> Option<usize> {
    alphas.iter().position(|&a| a == 1.0)
}

/// One muscle's ranges `upper[k] - lower[k]`, per direction k.
pub fn spread<'a>(lower: &'a [f64], upper: &'a [f64]) -> impl Iterator<Item = f64> + 'a {
    lower.iter().zip(upper).map(|(l, u)| u - l)
}

/// One muscle's step of `width_at_max`: `width[k] = max(width[k], spread[k])`,
/// a NaN range leaving `width[k]` as it was. Taken over the muscles in order
/// from 0, so a merge that widens muscle by muscle gives the same bits.
pub fn widen(width: &mut [f64], spread: impl IntoIterator<Item = f64>) {
    for (w, d) in width.iter_mut().zip(spread) {
        *w = f64::max(*w, d);
    }
}
