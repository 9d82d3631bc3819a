//! The `optimum` kind: the minimum-effort activation producing a fraction
//! `alpha` of the maximum force in one direction.

use serde::{Deserialize, Serialize};
use serde_json::{Map, Value, json};
use utoipa::ToSchema;

use super::fields::{LimitsRequest, Vec3, array, limits, load_model, unit};
use super::results::WithProvenance;
use super::{Definition, Job, JobKind, read_request};
use crate::control::Control;
use crate::feasibility::{ForceProblem, OptimumParams, optimum, params};
use crate::jobs::run::{RunError, engine_error, whole};
use crate::jobs::spec::{Inputs, JobSize};
use crate::lp::LpSolver;
use crate::lp::clarabel::Clarabel;
use crate::model::fields::{Invalid, Reader, child};
use crate::store::codec::ResultDoc;

pub struct Kind;

/// Default level: the maximum force itself.
pub const DEFAULT_ALPHA: f64 = 1.0;

/// An `optimum` job: the optimal activation for a force of `alpha` times the
/// maximum in `direction`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
#[schema(as = OptimumRequest)]
pub struct Request {
    /// Model id.
    pub model: String,
    /// Force direction (normalised).
    pub direction: Vec3,
    /// Fraction of the maximum force, in [0, 1] (default 1).
    #[schema(minimum = 0, maximum = 1, default = 1.0)]
    pub alpha: Option<f64>,
    pub activation_limits: Option<LimitsRequest>,
}

fn check(r: &mut Reader, obj: &Map<String, Value>) {
    params::reject_unknown(
        r,
        obj,
        "",
        &["model", "direction", "alpha", "activation_limits"],
    );
    params::model_id(r, obj, "");
    if let Some(v) = r.required(obj, "direction", "") {
        crate::sphere::unit_vector(r, v, &child("", "direction"));
    }
    if let Some(a) = obj.get("alpha").filter(|v| !v.is_null()) {
        r.number_where(a, "/alpha", "in [0, 1]", |x| (0.0..=1.0).contains(&x));
    }
    params::limits(r, obj, "");
}

#[derive(Debug)]
struct Optimum {
    problem: ForceProblem,
    params: OptimumParams,
}

impl Definition for Kind {
    const NAME: &'static str = "optimum";
    const SUMMARY: &'static str =
        "The minimum-effort activation for a fraction alpha of the maximum force in one direction";
    type Request = Request;
    type Result = WithProvenance<crate::feasibility::Optimum>;
}

#[async_trait::async_trait]
impl JobKind for Kind {
    fn example(&self, model: &str, _motion: &str) -> Value {
        json!({"model": model, "direction": [-1, 0, 0], "alpha": 0.9})
    }

    fn defaults(&self) -> Value {
        json!({"alpha": DEFAULT_ALPHA, "activation_limits": {}})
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
        let params = OptimumParams {
            model: req.model.clone(),
            direction: unit(req.direction),
            alpha: req.alpha.unwrap_or(DEFAULT_ALPHA),
            activation_limits: limits(&req.activation_limits),
        };
        let problem = ForceProblem::new(&model, &params.activation_limits)?;
        let canonical = Request {
            model: req.model,
            direction: array(&params.direction),
            alpha: Some(params.alpha),
            activation_limits: Some(req.activation_limits.unwrap_or_default()),
        };
        Ok((json!(canonical), Box::new(Optimum { problem, params })))
    }
}

impl Job for Optimum {
    fn kind(&self) -> &'static str {
        Kind::NAME
    }

    fn size(&self) -> JobSize {
        JobSize::default()
    }

    fn total_work(&self) -> u64 {
        1
    }

    fn run(&self, control: &Control) -> Result<ResultDoc, RunError> {
        let mut solver = Clarabel::new();
        let p = &self.params;
        let o = optimum(&self.problem, &p.direction, p.alpha, &mut solver)
            .map_err(|e| engine_error(e, false))?;
        control.advance(1);
        Ok(whole(json!(o), solver.describe()))
    }
}
