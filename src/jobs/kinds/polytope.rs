//! The `polytope` kind: the feasible force polytope of a model (its vertices,
//! faces and volume), optionally sliced by a plane through the origin.

use serde::{Deserialize, Serialize};
use serde_json::{Map, Value, json};
use utoipa::ToSchema;

use super::fields::{LimitsRequest, Vec3, array, limits, load_model, unit};
use super::{Job, JobKind, RequestSchema, read_request};
use crate::control::Control;
use crate::feasibility::params;
use crate::feasibility::polytope::{DEFAULT_TOLERANCE, TOLERANCE_RANGE, polytope_result};
use crate::feasibility::{ForceProblem, PolytopeParams, feasible_force_polytope};
use crate::jobs::run::{RunError, SolverChoice, engine_error, make_solver, whole};
use crate::jobs::spec::{Inputs, JobSize};
use crate::model::fields::{Invalid, Reader, child};
use crate::store::codec::ResultDoc;

pub struct Kind;

/// A `polytope` job: the feasible force polytope of `model`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
#[schema(as = PolytopeRequest)]
pub struct Request {
    /// Model id.
    pub model: String,
    /// Relative refinement tolerance, from 1e-12 to 1e-2 (default 1e-9).
    #[schema(minimum = 1e-12, maximum = 1e-2, default = 1e-9)]
    pub tolerance: Option<f64>,
    pub activation_limits: Option<LimitsRequest>,
    /// Normal of a plane through the origin to slice the polytope with (e.g.
    /// the sagittal plane); absent: no slice.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub slice_normal: Option<Vec3>,
}

fn check(r: &mut Reader, obj: &Map<String, Value>) {
    params::reject_unknown(
        r,
        obj,
        "",
        &["model", "tolerance", "activation_limits", "slice_normal"],
    );
    params::model_id(r, obj, "");
    let (lo, hi) = TOLERANCE_RANGE;
    if let Some(t) = obj.get("tolerance").filter(|v| !v.is_null()) {
        r.number_where(t, "/tolerance", &format!("from {lo:e} to {hi:e}"), |x| {
            (lo..=hi).contains(&x)
        });
    }
    params::limits(r, obj, "");
    if let Some(n) = obj.get("slice_normal").filter(|v| !v.is_null()) {
        crate::sphere::unit_vector(r, n, &child("", "slice_normal"));
    }
}

#[derive(Debug)]
struct Polytope {
    problem: ForceProblem,
    params: PolytopeParams,
}

#[async_trait::async_trait]
impl JobKind for Kind {
    fn name(&self) -> &'static str {
        "polytope"
    }

    fn summary(&self) -> &'static str {
        "The feasible force polytope of a model (vertices, faces, volume), optionally sliced by a plane"
    }

    fn request_schema(&self) -> RequestSchema {
        RequestSchema::of::<Request>()
    }

    fn example(&self, model: &str, _motion: &str) -> Value {
        json!({"model": model, "slice_normal": [0, 0, 1]})
    }

    fn defaults(&self) -> Value {
        json!({"tolerance": DEFAULT_TOLERANCE, "activation_limits": {}})
    }

    fn figures(&self) -> &'static [&'static str] {
        &["polytope"]
    }

    fn has_table(&self) -> bool {
        false
    }

    async fn prepare(
        &self,
        body: &Map<String, Value>,
        inputs: &dyn Inputs,
    ) -> Result<(Value, Box<dyn Job>), Invalid> {
        let req: Request = read_request(body, check)?;
        let model = load_model(&req.model, "/model", inputs).await?;
        let params = PolytopeParams {
            model: req.model.clone(),
            tolerance: req.tolerance.unwrap_or(DEFAULT_TOLERANCE),
            activation_limits: limits(&req.activation_limits),
            slice_normal: req.slice_normal.map(unit),
        };
        let problem = ForceProblem::new(&model, &params.activation_limits)?;
        let canonical = Request {
            model: req.model,
            tolerance: Some(params.tolerance),
            activation_limits: Some(req.activation_limits.unwrap_or_default()),
            slice_normal: params.slice_normal.as_ref().map(array),
        };
        let job = Polytope { problem, params };
        Ok((json!(canonical), Box::new(job)))
    }
}

impl Job for Polytope {
    fn kind(&self) -> &'static str {
        Kind.name()
    }

    fn size(&self) -> JobSize {
        JobSize::default()
    }

    /// The number of support LPs is known only at the end.
    fn total_work(&self) -> u64 {
        0
    }

    fn run(&self, control: &Control) -> Result<ResultDoc, RunError> {
        let make = || make_solver(SolverChoice::Fast);
        let poly = feasible_force_polytope(&self.problem, &self.params.spec(), &make, control)
            .map_err(|e| engine_error(e, control.check().is_err()))?;
        Ok(whole(
            polytope_result(&poly, self.params.slice_normal.as_ref()),
            make().describe(),
        ))
    }
}
