//! The `polytope` kind: the feasible force polytope of a model (its vertices,
//! faces and volume), optionally sliced by a plane through the origin.

use serde::{Deserialize, Serialize};
use serde_json::{Map, Value, json};
use utoipa::ToSchema;

use super::fields::{LimitsRequest, Vec3, array, limits, load_model, unit};
use super::results::{Triangle, Vec2};
use super::{Definition, Job, JobKind, read_request};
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

impl Definition for Kind {
    const NAME: &'static str = "polytope";
    const SUMMARY: &'static str = "The feasible force polytope of a model (vertices, faces, volume), optionally sliced by a plane";
    type Request = Request;
    type Result = PolytopeResult;
}

#[async_trait::async_trait]
impl JobKind for Kind {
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
        Kind::NAME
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

/// A `polytope` result: the feasible force set {J^-T R F a : a in limits} as a
/// convex polytope, N, and with `slice_normal` its slice by that plane.
#[derive(ToSchema)]
#[serde(deny_unknown_fields)]
pub struct PolytopeResult {
    /// Vertices, N, (n_vertices, 3).
    #[schema(value_type = Vec<Vec3>)]
    pub vertices: Vec<[f64; 3]>,
    /// Triangles of vertex indices, counter-clockwise seen from outside,
    /// (n_facets, 3).
    #[schema(value_type = Vec<Triangle>)]
    pub facets: Vec<[u64; 3]>,
    /// Outward unit normal per facet, (n_facets, 3): n . x <= offset on the set.
    #[schema(value_type = Vec<Vec3>)]
    pub normals: Vec<[f64; 3]>,
    /// Offset per facet, N, (n_facets).
    pub offsets: Vec<f64>,
    pub n_vertices: u64,
    pub n_facets: u64,
    /// Volume, N^3.
    pub volume: f64,
    /// The absolute tolerance (N) every facet was certified to.
    pub tolerance: f64,
    /// Largest excess h(n) - offset over the facets, N (a final support LP per
    /// facet): the polytope contains the true set grown by at most this.
    pub max_excess: f64,
    /// Support LPs solved.
    pub support_lps: u64,
    /// Refinement rounds.
    pub rounds: u64,
    /// Units of `vertices` and `volume`.
    pub units: PolytopeUnits,
    /// With `slice_normal`: the polygon where the plane through the origin
    /// cuts the polytope.
    pub slice: Option<Slice>,
    pub provenance: super::results::Provenance,
}

/// The units of a polytope result.
#[derive(ToSchema)]
#[serde(deny_unknown_fields)]
pub struct PolytopeUnits {
    /// Of `vertices`: `N`.
    pub vertices: String,
    /// Of `volume`: `N^3`.
    pub volume: String,
}

/// A convex polygon in a plane through the origin, counter-clockwise about
/// `normal`.
#[derive(ToSchema)]
#[serde(deny_unknown_fields)]
pub struct Slice {
    /// The plane's unit normal.
    #[schema(value_type = Vec3)]
    pub normal: [f64; 3],
    /// In-plane basis, u x v = normal.
    #[schema(value_type = Vec3)]
    pub u: [f64; 3],
    #[schema(value_type = Vec3)]
    pub v: [f64; 3],
    /// Vertices in 3-D, N, (k, 3).
    #[schema(value_type = Vec<Vec3>)]
    pub vertices: Vec<[f64; 3]>,
    /// The same in (u, v) coordinates, N, (k, 2).
    #[schema(value_type = Vec<Vec2>)]
    pub planar: Vec<[f64; 2]>,
    /// Area, N^2.
    pub area: f64,
}
