//! The `fiber_velocity` request, its one declaration: the typed request with
//! its schema, and what the schema cannot say.

use serde::{Deserialize, Serialize};
use utoipa::ToSchema;

use crate::jobs::kinds::fields::check_name;
use crate::jobs::kinds::request::Validate;
use crate::model::fields::Reader;
use crate::velocity::ConvergenceQuantity;

/// A `fiber_velocity` job: the model's fibre velocities along the motion.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
#[schema(as = FiberVelocityRequest)]
pub struct Request {
    /// Model id (its muscles need optimal fibre lengths).
    pub model: String,
    /// Motion id (its degrees of freedom are the model's).
    pub motion: String,
    /// The Monte Carlo over moment arms and fibre lengths; absent or null:
    /// nominal velocities only.
    pub monte_carlo: Option<MonteCarloRequest>,
    /// Threshold on |normalised velocity|, fibre lengths per second, > 0 (default 5).
    #[schema(exclusive_minimum = 0, default = 5.0)]
    pub threshold: Option<f64>,
    /// Muscle of the convergence test (default: the muscle with the largest
    /// nominal value of `convergence_quantity`).
    pub convergence_muscle: Option<String>,
    /// Per-iteration quantity of the convergence test (default `peak_lengthening`).
    pub convergence_quantity: Option<ConvergenceQuantity>,
}

/// Monte Carlo parameters: each non-zero moment arm and each optimal fibre
/// length scaled by independent U[1 - s, 1 + s) factors.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct MonteCarloRequest {
    /// Iterations, 1 to 10,000,000 (default 1000).
    #[schema(minimum = 1, maximum = 10_000_000, default = 1000)]
    pub iterations: Option<u64>,
    /// Moment-arm spread in [0, 1) (default 0.25).
    #[schema(minimum = 0, exclusive_maximum = 1, default = 0.25)]
    pub moment_arm_spread: Option<f64>,
    /// Fibre-length spread in [0, 0.9] (default 0: off).
    #[schema(minimum = 0, maximum = 0.9, default = 0.0)]
    pub fiber_length_spread: Option<f64>,
    /// Seed, 0 to 2^53 - 1 (default 0).
    #[schema(minimum = 0, maximum = 9_007_199_254_740_991_u64, default = 0)]
    pub seed: Option<u64>,
}

/// What the schema cannot say: ids and the muscle without control characters.
impl Validate for Request {
    fn validate(&self, r: &mut Reader) {
        check_name(r, &self.model, "/model");
        check_name(r, &self.motion, "/motion");
        if let Some(m) = &self.convergence_muscle {
            check_name(r, m, "/convergence_muscle");
        }
    }
}
