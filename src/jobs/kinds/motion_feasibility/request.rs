//! The `motion_feasibility` request: the typed request with its schema, and
//! what the schema cannot say.

use serde::{Deserialize, Serialize};
use utoipa::ToSchema;

use crate::feasibility::motion::{MAX_EXPONENT, MIN_EXPONENT};
use crate::jobs::kinds::fields::{LimitsRequest, check_name};
pub use crate::jobs::kinds::motion_frames::FramesRequest;
use crate::jobs::kinds::motion_frames::check_muscles;
use crate::jobs::kinds::request::Validate;
use crate::jobs::kinds::sampler::SamplesRequest;
use crate::lp::choice::SolverChoice;
use crate::model::fields::Reader;

/// A `motion_feasibility` job: per frame of the motion, whether the model's
/// muscles can produce the task, each muscle's activation range and the
/// static-optimization pattern.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
#[schema(as = MotionFeasibilityRequest)]
pub struct Request {
    /// Model id.
    pub model: String,
    /// Motion id: its frames are the postures analysed (with per-frame
    /// moment arms, strengths and passive forces where it has them).
    pub motion: String,
    /// Task id (`POST /v1/tasks`): the generalized forces (or endpoint force)
    /// to produce, interpolated to each frame's time.
    pub task: String,
    /// Muscles whose ranges and optimum are reported, in the model's order
    /// (default: every muscle; all muscles act either way).
    #[schema(min_items = 1)]
    pub muscles: Option<Vec<String>>,
    pub activation_limits: Option<LimitsRequest>,
    /// Which frames (default: every frame of the motion).
    pub frames: Option<FramesRequest>,
    /// The static optimum's activation exponent p: it minimises sum_j a_j^p
    /// (OpenSim StaticOptimization's `activation_exponent`), 1.5 <= p <= 3
    /// (default 2).
    #[schema(minimum = 1.5, maximum = 3.0)]
    pub exponent: Option<f64>,
    /// LP solver of the capacity and range LPs (default `fast`); the
    /// quadratic programs are solved by clarabel.
    pub solver: Option<SolverChoice>,
    /// Uniform samples of each feasible frame's activation set, summarised
    /// per frame and muscle (mean, p05, p50, p95, split-R-hat, ESS): the
    /// result's `samples`. Absent: no sampling.
    pub samples: Option<SamplesRequest>,
}

/// Default samples per frame (over all chains).
pub const DEFAULT_SAMPLES: usize = 1_000;

/// What the schema cannot say: ids and muscle names without control
/// characters, distinct muscles, a range with `from <= to`, an exponent in
/// [1.5, 3], at least 2 samples per chain.
impl Validate for Request {
    fn validate(&self, r: &mut Reader) {
        check_name(r, &self.model, "/model");
        check_name(r, &self.motion, "/motion");
        check_name(r, &self.task, "/task");
        check_muscles(r, self.muscles.as_deref());
        if let Some(l) = &self.activation_limits {
            l.check(r, "/activation_limits");
        }
        if let Some(p) = self.exponent
            && !(MIN_EXPONENT..=MAX_EXPONENT).contains(&p)
        {
            r.error(
                "/exponent",
                format!("expected {MIN_EXPONENT} <= exponent <= {MAX_EXPONENT}, found {p}"),
            );
        }
        if let Some(f) = &self.frames {
            f.check(r, "/frames");
        }
        if let Some(s) = &self.samples {
            s.check(r, "/samples/samples", DEFAULT_SAMPLES);
        }
    }
}
