//! The `motion_vectormap` request: the typed request with its schema, and
//! what the schema cannot say.

use serde::{Deserialize, Serialize};
use utoipa::ToSchema;

use crate::jobs::kinds::fields::{DirectionsRequest, LimitsRequest, check_name};
use crate::jobs::kinds::motion_frames::{FramesRequest, check_muscles};
use crate::jobs::kinds::request::Validate;
use crate::jobs::kinds::sweep::request::AlphaList;
use crate::lp::choice::SolverChoice;
use crate::model::fields::Reader;

/// A `motion_vectormap` job: per frame of the motion, the maximum endpoint
/// force in each direction from the frame's moment arms, strengths and
/// endpoint Jacobian, and optionally the range over directions of the
/// listed muscles' activation bounds at each alpha and the volume of the
/// frame's feasible force polytope.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
#[schema(as = MotionVectormapRequest)]
pub struct Request {
    /// Model id.
    pub model: String,
    /// Motion id: its frames are the postures analysed; it must carry
    /// per-frame endpoint Jacobians (`musclefeas-opensim motion --endpoint
    /// BODY`) unless the model's moment arms and Jacobian hold at every posture.
    pub motion: String,
    /// The directions, the same at every frame.
    pub directions: DirectionsRequest,
    /// Which frames (default: every frame of the motion).
    pub frames: Option<FramesRequest>,
    /// Muscles whose activation bounds are computed (default `[]`: the
    /// maximum force only).
    pub muscles: Option<Vec<String>>,
    /// Alphas in (0, 1] of the bounds, at most 101 (default 0.5, 0.6, ...,
    /// 1.0 when muscles are listed).
    pub alphas: Option<AlphaList>,
    /// Also each frame's feasible force polytope volume, N^3 (default false).
    pub volume: Option<bool>,
    pub activation_limits: Option<LimitsRequest>,
    /// LP solver (default `fast`).
    pub solver: Option<SolverChoice>,
}

/// What the schema cannot say: names without control characters, each
/// muscle once, non-zero directions, ordered limits, `from <= to`.
impl Validate for Request {
    fn validate(&self, r: &mut Reader) {
        check_name(r, &self.model, "/model");
        check_name(r, &self.motion, "/motion");
        self.directions.check(r, "/directions");
        check_muscles(r, self.muscles.as_deref());
        if let Some(l) = &self.activation_limits {
            l.check(r, "/activation_limits");
        }
        if let Some(f) = &self.frames {
            f.check(r, "/frames");
        }
    }
}
