//! The `polytope` kind: the feasible force polytope of a model (its vertices,
//! faces and volume), optionally sliced by a plane through the origin.

use super::fields::{LimitsRequest, Vec3, array, check_direction, check_name, limits, unit};
use super::prelude::*;
use super::request::Validate;
use super::results::{Triangle, Vec2};
use super::whole_table::{not_narrowed, vector_columns};
use crate::feasibility::polytope::{DEFAULT_TOLERANCE, polytope_result};
use crate::feasibility::{ForceProblem, PolytopeParams, feasible_force_polytope};
use crate::figures::caption::{list, num};
use crate::figures::polytope::{LineOfAction, PolytopeData};
use crate::lp::choice::{SolverChoice, make_solver};
use crate::model::LimbModel;

pub(crate) struct Kind;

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

/// What the schema cannot say: the id without control characters, a
/// non-zero slice normal, ordered limits.
impl Validate for Request {
    fn validate(&self, r: &mut Reader) {
        check_name(r, &self.model, "/model");
        if let Some(n) = &self.slice_normal {
            check_direction(r, n, "/slice_normal");
        }
        if let Some(l) = &self.activation_limits {
            l.check(r, "/activation_limits");
        }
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

    fn figures(&self) -> &'static [Figure] {
        &FIGURES
    }

    fn table(&self) -> Option<TableForm> {
        Some(table)
    }

    /// The slice plane (when any) and the tolerance.
    fn caption(&self, params: &Value) -> Vec<String> {
        let mut parts = vec![];
        if let Some(n) = params["slice_normal"].as_array() {
            parts.push(format!("slice ⊥ ({})", list(n)));
        }
        parts.push(format!("tolerance {}", num(&params["tolerance"])));
        parts
    }

    async fn prepare(
        &self,
        body: &Map<String, Value>,
        inputs: &dyn Inputs,
    ) -> Result<(Value, Box<dyn Job>), Invalid> {
        let req: Request = read_request(body)?;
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
        Ok(ResultDoc::whole(
            polytope_result(&poly, self.params.slice_normal.as_ref()),
            make().describe(),
        ))
    }
}

/// The result as a table: its vertices, one row per vertex, `fx, fy, fz` in N
/// (the facets, normals and slice are in the JSON only).
fn table(r: &StoredResult, n: &Narrowing) -> Result<Table, RenderError> {
    not_narrowed(Kind::NAME, n)?;
    let cols = vector_columns(&r.meta["result"]["vertices"], &["fx", "fy", "fz"]);
    Ok(Table::from_columns(cols))
}

static FIGURES: [Figure; 1] = [Figure {
    name: "polytope",
    default_size: |_, _| (1000, 520),
    draw: |ctx, r, _, size| {
        let mut p = PolytopeData::from_json(&r.meta["result"]);
        p.lines = lines_of_action(ctx)?;
        let vertices = format!("N = {} vertices", p.vertices.len());
        Ok(crate::figures::polytope(
            &ctx.heading("Force polytope", Some(vertices)),
            &p,
            size,
        ))
    },
}];

/// The lines of action of the job's model within its `activation_limits`
/// (none when the model is gone or its J_v^T has rank below 3).
fn lines_of_action(ctx: &FigureContext) -> Result<Vec<LineOfAction>, Invalid> {
    let Some(body) = &ctx.model else {
        return Ok(vec![]);
    };
    let model = LimbModel::from_json_bytes(body)?;
    let limits_req: Option<LimitsRequest> =
        serde_json::from_value(ctx.params["activation_limits"].clone()).ok();
    let p = ForceProblem::new(&model, &limits(&limits_req))?;
    Ok(p.lines_of_action()
        .map(|f| {
            f.iter()
                .enumerate()
                .map(|(j, f)| LineOfAction {
                    muscle: p.muscles[j].clone(),
                    f: [f.x, f.y, f.z],
                    lo: p.lower[j],
                    hi: p.upper[j],
                })
                .collect()
        })
        .unwrap_or_default())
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
