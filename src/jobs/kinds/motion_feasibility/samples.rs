//! The `samples` member of a `motion_feasibility` result: per frame and
//! selected muscle the summaries of the uniform samples of the frame's
//! activation set, with the chains' diagnostics.

use serde::Serialize;
use serde_json::Value;
use utoipa::ToSchema;

use crate::feasibility::motion_samples::FrameSamples;
use crate::sampling::SamplerSpec;
use crate::sampling::report::{MuscleChains, convergence};
use crate::sampling::summary::QUANTILES;

/// Uniform samples of each feasible frame's set {a in [lo, hi] : A_k a =
/// tau_k}, K frames, s selected muscles. Null entries: a frame that is not
/// feasible (or whose set the sampler found empty); `rhat`, `ess` are also
/// null for a muscle held fixed and at a point.
#[derive(Debug, Clone, Serialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub(crate) struct MotionSamples {
    /// `ok` (sampled), `point` (the set is one activation: the summaries
    /// are its values), `empty` (no interior found), or null where the frame
    /// is not feasible, (K).
    pub status: Vec<Option<String>>,
    /// Samples per frame kept over all chains (0 where not walked), (K).
    pub n_samples: Vec<usize>,
    /// Dimension of the set walked (muscles free minus the rank of their
    /// moment rows), (K).
    pub dimension: Vec<Option<usize>>,
    /// Mean activation, (s x K).
    pub mean: Vec<Vec<Option<f64>>>,
    /// 5th, 50th and 95th percentiles (numpy's default, linear), (s x K).
    pub p05: Vec<Vec<Option<f64>>>,
    pub p50: Vec<Vec<Option<f64>>>,
    pub p95: Vec<Vec<Option<f64>>>,
    /// Split-R-hat of the chains, (s x K).
    pub rhat: Vec<Vec<Option<f64>>>,
    /// Effective sample size, (s x K).
    pub ess: Vec<Vec<Option<f64>>>,
    /// Every free muscle (of the model) with split-R-hat <= 1.01 and ESS >=
    /// 400, (K).
    pub converged: Vec<Option<bool>>,
    /// Per frame, the muscles failing those thresholds, named with their
    /// values, (K).
    pub warnings: Vec<Vec<String>>,
    /// max over the frame's samples of |A_k a - tau_k|, N m or N, (K).
    pub max_residual: Vec<Option<f64>>,
    /// The sampler: walk, start, burn-in, thinning, chains, streams (frame k
    /// draws from (seed, its posture index)), roundings.
    #[schema(value_type = Object)]
    pub sampler: Value,
    /// Samples per frame and seed, as requested.
    pub samples: usize,
    pub seed: u64,
}

/// A number, None for NaN.
fn finite(x: f64) -> Option<f64> {
    x.is_finite().then_some(x)
}

impl MotionSamples {
    /// The summaries of `frames` (one per frame, None where not feasible)
    /// for the `selected` model muscles; `model_muscles` names every muscle.
    pub fn new(
        spec: &SamplerSpec,
        frames: &[Option<FrameSamples>],
        selected: &[usize],
        model_muscles: &[String],
    ) -> Self {
        let per_muscle = |v: &dyn Fn(&MuscleChains) -> f64| -> Vec<Vec<Option<f64>>> {
            (selected.iter())
                .map(|&j| {
                    (frames.iter())
                        .map(|f| {
                            let m = f.as_ref()?.muscles.as_ref()?;
                            finite(v(&m[j]))
                        })
                        .collect()
                })
                .collect()
        };
        let quantile = |key: &str| {
            let q = QUANTILES
                .iter()
                .position(|(k, _)| *k == key)
                .expect("a level");
            per_muscle(&|m| m.marginal.quantiles[q])
        };
        let checks: Vec<Option<(bool, Vec<String>)>> = (frames.iter())
            .map(|f| {
                let f = f.as_ref()?;
                let m = f.muscles.as_ref()?;
                (f.status == crate::sampling::Status::Ok).then(|| {
                    let ess: Vec<f64> = m.iter().map(|x| x.ess).collect();
                    let rhat: Vec<f64> = m.iter().map(|x| x.rhat).collect();
                    convergence(model_muscles, &f.fixed, &ess, &rhat)
                })
            })
            .collect();
        MotionSamples {
            status: (frames.iter())
                .map(|f| f.as_ref().map(|f| f.status.name().to_string()))
                .collect(),
            n_samples: (frames.iter())
                .map(|f| f.as_ref().map_or(0, |f| f.n_samples))
                .collect(),
            dimension: (frames.iter())
                .map(|f| f.as_ref().map(|f| f.dimension))
                .collect(),
            mean: per_muscle(&|m| m.marginal.mean),
            p05: quantile("p05"),
            p50: quantile("p50"),
            p95: quantile("p95"),
            rhat: per_muscle(&|m| m.rhat),
            ess: per_muscle(&|m| m.ess),
            converged: checks.iter().map(|c| c.as_ref().map(|c| c.0)).collect(),
            warnings: (checks.into_iter())
                .map(|c| c.map(|c| c.1).unwrap_or_default())
                .collect(),
            max_residual: (frames.iter())
                .map(|f| f.as_ref().map(|f| f.max_residual))
                .collect(),
            sampler: spec.describe(),
            samples: spec.samples,
            seed: spec.seed,
        }
    }
}
