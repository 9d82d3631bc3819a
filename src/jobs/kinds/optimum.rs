//! The `optimum` kind: the minimum-effort activation producing a fraction
//! `alpha` of the maximum force in one direction.

use super::fields::{LimitsRequest, Vec3, array, check_direction, check_name, limits, unit};
use super::prelude::*;
use super::request::Validate;
use super::results::WithProvenance;
use super::whole_table::numbers;
use crate::feasibility::{ForceProblem, OptimumParams, optimum};
use crate::lp::LpSolver;
use crate::lp::clarabel::Clarabel;

pub(crate) struct Kind;

/// Default level: the maximum force itself.
pub(crate) const DEFAULT_ALPHA: f64 = 1.0;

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

/// What the schema cannot say: the id without control characters, a
/// non-zero direction, ordered limits.
impl Validate for Request {
    fn validate(&self, r: &mut Reader) {
        check_name(r, &self.model, "/model");
        check_direction(r, &self.direction, "/direction");
        if let Some(l) = &self.activation_limits {
            l.check(r, "/activation_limits");
        }
    }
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

    fn table(&self) -> Option<TableForm> {
        Some(table)
    }

    async fn prepare(
        &self,
        body: &Map<String, Value>,
        inputs: &dyn Inputs,
    ) -> Result<(Value, Box<dyn Job>), Invalid> {
        let req: Request = read_request(body)?;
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
        Ok(ResultDoc::whole(json!(o), solver.describe()))
    }
}

/// The rows of the table, as named in the JSON result.
const TABLE_ROWS: [&str; 4] = ["lower", "activation", "upper", "position"];

/// The result as a table: one column per (`?muscles=`-selected) muscle, four
/// rows ([`TABLE_ROWS`]): its least feasible activation, the optimum, its
/// greatest feasible activation and the optimum's position in that range.
fn table(r: &StoredResult, n: &Narrowing) -> Result<Table, RenderError> {
    if n.alphas.is_some() {
        return Err(Invalid::one(
            "?alphas",
            "an optimum is at one alpha; its table has no alphas",
        )
        .into());
    }
    let res = &r.meta["result"];
    let muscles: Vec<String> = serde_json::from_value(res["muscles"].clone()).unwrap_or_default();
    let rows: Vec<Vec<f64>> = TABLE_ROWS.iter().map(|k| numbers(&res[*k])).collect();
    let cols = n
        .muscle_indices(&muscles)?
        .into_iter()
        .map(|j| (muscles[j].clone(), rows.iter().map(|row| row[j]).collect()))
        .collect();
    Ok(Table::from_columns(cols))
}
