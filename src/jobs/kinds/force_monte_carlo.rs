//! The `force_monte_carlo` kind: the distribution of the maximum force per
//! direction when moment arms (and optionally strengths) vary at random.

use super::fields::{DirectionsRequest, LimitsRequest, check_name, limits};
use super::prelude::*;
use super::request::Validate;
use super::results::WithProvenance;
use super::whole_table::{self, not_narrowed, vector_columns};
use crate::feasibility::ForceMonteCarlo as Distribution;
use crate::feasibility::montecarlo::MAX_CELLS;
use crate::feasibility::{ForceMonteCarloParams, ForceProblem, MonteCarloSpec, force_monte_carlo};
use crate::lp::choice::{SolverChoice, make_solver};
use crate::model::LimbModel;

mod chunks;

pub(crate) struct Kind;

/// Default seed of the random factors.
pub(crate) const DEFAULT_SEED: u64 = 1;

/// A `force_monte_carlo` job: `iterations` perturbed models, each moment arm
/// scaled by U[1 - s, 1 + s) with s = `moment_arm_spread` (and each maximum
/// force by `max_force_spread`), the maximum force of each in every direction.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
#[schema(as = ForceMonteCarloRequest)]
pub struct Request {
    /// Model id.
    pub model: String,
    pub directions: DirectionsRequest,
    /// Perturbed models, 1 to 100,000 (iterations x directions at most 20,000,000).
    #[schema(minimum = 1, maximum = 100_000)]
    pub iterations: usize,
    /// Moment-arm spread s in [0, 1).
    #[schema(minimum = 0, exclusive_maximum = 1)]
    pub moment_arm_spread: f64,
    /// Maximum-force spread in [0, 1) (default 0: strengths fixed).
    #[schema(minimum = 0, exclusive_maximum = 1, default = 0.0)]
    pub max_force_spread: Option<f64>,
    /// Seed of the random factors, an unsigned 64-bit integer (default 1).
    #[schema(minimum = 0, default = 1)]
    pub seed: Option<u64>,
    pub activation_limits: Option<LimitsRequest>,
}

/// What the schema cannot say: the id without control characters, non-zero
/// directions, ordered limits, and iterations x directions within
/// [`MAX_CELLS`].
impl Validate for Request {
    fn validate(&self, r: &mut Reader) {
        check_name(r, &self.model, "/model");
        self.directions.check(r, "/directions");
        if let Some(l) = &self.activation_limits {
            l.check(r, "/activation_limits");
        }
        let cells = self.iterations.saturating_mul(self.directions.count());
        if cells > MAX_CELLS {
            r.error(
                "/iterations",
                format!("iterations x directions = {cells} exceeds {MAX_CELLS}"),
            );
        }
    }
}

#[derive(Debug)]
struct ForceMonteCarlo {
    model: LimbModel,
    params: ForceMonteCarloParams,
}

impl Definition for Kind {
    const NAME: &'static str = "force_monte_carlo";
    const SUMMARY: &'static str =
        "The spread of the maximum force per direction under random moment arms and strengths";
    type Request = Request;
    type Result = WithProvenance<Report>;
}

#[async_trait::async_trait]
impl JobKind for Kind {
    fn example(&self, model: &str, _motion: &str) -> Value {
        json!({"model": model, "directions": {"fibonacci": 200}, "iterations": 100,
               "moment_arm_spread": 0.25})
    }

    fn defaults(&self) -> Value {
        json!({"max_force_spread": 0.0, "seed": DEFAULT_SEED, "activation_limits": {}})
    }

    fn table(&self) -> Option<TableForm> {
        Some(table)
    }

    /// In chunks of iterations (`chunks.rs` next to this file).
    fn chunked(&self) -> bool {
        true
    }

    async fn prepare(
        &self,
        body: &Map<String, Value>,
        inputs: &dyn Inputs,
    ) -> Result<(Value, Box<dyn Job>), Invalid> {
        let req: Request = read_request(body)?;
        let model = load_model(&req.model, "/model", inputs).await?;
        let directions = req.directions.directions();
        let params = ForceMonteCarloParams {
            model: req.model.clone(),
            spec: MonteCarloSpec {
                iterations: req.iterations,
                moment_arm_spread: req.moment_arm_spread,
                max_force_spread: req.max_force_spread.unwrap_or(0.0),
                seed: req.seed.unwrap_or(DEFAULT_SEED),
            },
            activation_limits: limits(&req.activation_limits),
            directions,
        };
        // Validates the limits' muscle names and the Jacobian.
        ForceProblem::new(&model, &params.activation_limits)?;
        let canonical = Request {
            model: req.model,
            directions: DirectionsRequest::canonical(&params.directions),
            iterations: params.spec.iterations,
            moment_arm_spread: params.spec.moment_arm_spread,
            max_force_spread: Some(params.spec.max_force_spread),
            seed: Some(params.spec.seed),
            activation_limits: Some(req.activation_limits.unwrap_or_default()),
        };
        Ok((
            json!(canonical),
            Box::new(ForceMonteCarlo { model, params }),
        ))
    }
}

impl Job for ForceMonteCarlo {
    fn kind(&self) -> &'static str {
        Kind::NAME
    }

    fn size(&self) -> JobSize {
        JobSize {
            directions: (self.params.directions.len() as u64, "/directions"),
            iterations: (self.params.spec.iterations as u64, "/iterations"),
        }
    }

    /// One max-force LP per iteration and direction (and the nominal model's);
    /// the forces are held until their quantiles are taken.
    fn cost(&self) -> crate::jobs::cost::Cost {
        use crate::jobs::cost::mul;
        let lps = self.total_work();
        let (n, k) = (self.model.n_muscles() as u64, self.model.n_dofs() as u64);
        crate::jobs::cost::Cost {
            lp_work: (mul(&[lps, n, k]), "/iterations"),
            result_values: (lps, "/iterations"),
            ..Default::default()
        }
    }

    fn total_work(&self) -> u64 {
        (self.params.spec.iterations as u64 + 1) * self.params.directions.len() as u64
    }

    /// A unit is one max-force LP (an iteration's sample, in one direction).
    fn per_unit(&self) -> crate::telemetry::PerUnit {
        crate::telemetry::PerUnit {
            lps: 1.0,
            samples: 1.0 / self.params.directions.len().max(1) as f64,
        }
    }

    fn run(&self, control: &Control) -> Result<ResultDoc, RunError> {
        let make = || make_solver(SolverChoice::Fast);
        let p = &self.params;
        let mc = force_monte_carlo(
            &self.model,
            &p.activation_limits,
            &p.directions,
            &p.spec,
            &make,
            control,
        )
        .map_err(|e| engine_error(e, control.check().is_err()))?;
        Ok(result_doc(&mc))
    }

    fn split(&self) -> Option<&dyn Split> {
        Some(self)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_faulty_field_is_reported_with_its_path() {
        let body = json!({"model": "m", "directions": {"fibonacci": 10}, "iterations": 0,
                          "moment_arm_spread": 1.5, "seed": -1, "bogus": 1});
        let e = read_request::<Request>(body.as_object().unwrap()).unwrap_err();
        let mut paths: Vec<_> = e.0.iter().map(|f| f.path.as_str()).collect();
        paths.sort();
        assert_eq!(
            paths,
            ["/bogus", "/iterations", "/moment_arm_spread", "/seed"]
        );
    }
}

/// A `force_monte_carlo` result: c(d) per direction over `iterations` models
/// with moment arms (and strengths) scaled by random factors. n directions,
/// N forces; null where no iteration had a number.
// Served with `provenance` as `ForceMonteCarloResult` (`WithProvenance`).
#[derive(Serialize, ToSchema)]
#[serde(deny_unknown_fields)]
#[schema(as = ForceMonteCarlo)]
pub(crate) struct Report {
    /// Unit directions d, (n, 3).
    #[schema(value_type = Vec<super::fields::Vec3>)]
    pub directions: Vec<[f64; 3]>,
    /// Latitude of each direction, degrees, (n).
    pub lat_deg: Vec<f64>,
    /// Longitude of each direction, degrees, (n).
    pub lon_deg: Vec<f64>,
    pub iterations: u64,
    /// Each non-zero moment arm scaled by U[1 - s, 1 + s).
    pub moment_arm_spread: f64,
    /// Each strength scaled by U[1 - s, 1 + s).
    pub max_force_spread: f64,
    pub seed: u64,
    /// c(d) of the unperturbed model, (n).
    pub nominal: Vec<Option<f64>>,
    /// Mean over the iterations, (n).
    pub mean: Vec<Option<f64>>,
    /// Standard deviation over the iterations, (n).
    pub sd: Vec<Option<f64>>,
    /// 5th percentile, (n).
    pub p05: Vec<Option<f64>>,
    /// 95th percentile, (n).
    pub p95: Vec<Option<f64>>,
    pub min: Vec<Option<f64>>,
    pub max: Vec<Option<f64>>,
    /// Iterations whose LP failed, per direction, (n).
    #[schema(value_type = Vec<u64>)]
    pub failures: Vec<usize>,
    /// Per iteration, the largest c(d) over the directions, (iterations).
    pub peak: Vec<Option<f64>>,
    /// Running mean of `peak`, (iterations).
    pub running_mean_peak: Vec<Option<f64>>,
    /// max |M_k - M_last| / M_last over the last 10 iterations' running means
    /// (the paper's convergence criterion); null with 10 iterations or fewer.
    #[schema(required = true)]
    pub(crate) convergence_last_10: Option<f64>,
    /// `"N"`.
    pub units: &'static str,
}

/// NaN (no number) as null.
fn number(x: f64) -> Option<f64> {
    x.is_finite().then_some(x)
}

fn numbers(v: &[f64]) -> Vec<Option<f64>> {
    v.iter().copied().map(number).collect()
}

impl From<&Distribution> for Report {
    fn from(mc: &Distribution) -> Self {
        let (lat_deg, lon_deg) = mc.directions.lat_lon_deg();
        Report {
            directions: mc.directions.as_arrays(),
            lat_deg,
            lon_deg,
            iterations: mc.spec.iterations as u64,
            moment_arm_spread: mc.spec.moment_arm_spread,
            max_force_spread: mc.spec.max_force_spread,
            seed: mc.spec.seed,
            nominal: numbers(&mc.nominal),
            mean: numbers(&mc.mean),
            sd: numbers(&mc.sd),
            p05: numbers(&mc.p05),
            p95: numbers(&mc.p95),
            min: numbers(&mc.min),
            max: numbers(&mc.max),
            failures: mc.failures.clone(),
            peak: numbers(&mc.peak),
            running_mean_peak: numbers(&mc.running_mean_peak),
            convergence_last_10: number(mc.convergence(10)),
            units: "N",
        }
    }
}

/// The per-direction columns of the table, as named in the JSON result.
const TABLE_COLUMNS: [&str; 10] = [
    "lat_deg", "lon_deg", "nominal", "mean", "sd", "p05", "p95", "min", "max", "failures",
];

/// The result as a table, one row per direction: `x, y, z`, then
/// [`TABLE_COLUMNS`] (forces in N; NaN where no iteration had a number). The
/// per-iteration `peak` and its running mean are in the JSON only.
fn table(r: &StoredResult, n: &Narrowing) -> Result<Table, RenderError> {
    not_narrowed(Kind::NAME, n)?;
    let res = &r.meta["result"];
    let mut cols = vector_columns(&res["directions"], &["x", "y", "z"]);
    cols.extend(
        TABLE_COLUMNS
            .iter()
            .map(|c| (c.to_string(), whole_table::numbers(&res[*c]))),
    );
    Ok(Table::from_columns(cols))
}

/// The result document of a force Monte Carlo (whole or merged from chunks).
fn result_doc(mc: &Distribution) -> ResultDoc {
    let report = serde_json::to_value(Report::from(mc)).expect("a report serialises");
    ResultDoc::whole(report, make_solver(SolverChoice::Fast).describe())
}
