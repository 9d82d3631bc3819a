//! Figures of a finished job as PNG or SVG: `GET /v1/jobs/{id}/figures/{name}.{png|svg}`.
//! This module only picks data out of the stored result and checks the query;
//! drawing is `crate::figures`.

use axum::extract::State;
use axum::http::{HeaderValue, StatusCode, header};
use axum::response::{IntoResponse, Response};
use serde::Deserialize;
use serde_json::Value;

use super::jobs::find_succeeded;
use super::{ApiError, ApiPath, ApiQuery, AppState};
use crate::feasibility::ForceProblem;
use crate::figures::caption::caption;
use crate::figures::colour::Scale;
use crate::figures::curves::BoundCurves;
use crate::figures::polytope::{LineOfAction, PolytopeData};
use crate::figures::sphere::{MapPanel, Projection};
use crate::figures::svg::Heading;
use crate::figures::velocity::Velocities;
use crate::figures::{self, FigureError, Format};
use crate::jobs::kinds::fields::{LimitsRequest, limits as limits_of};
use crate::jobs::layout::{Bound, Field, Stat};
use crate::jobs::render::curves;
use crate::model::LimbModel;
use crate::model::fields::Invalid;
use crate::store::codec::StoredResult;
use crate::store::{DocKind, JobRecord};

/// Every figure `build` draws (each kind names its own, `JobKind::figures`).
pub const RENDERED: [&str; 13] = [
    "max_force",
    "activation_at_max",
    "width_at_max",
    "bounds",
    "bound_curves",
    "mean_max_force",
    "sd_max_force",
    "velocity_heatmap",
    "velocity_traces",
    "polytope",
    "sample_marginals",
    "sample_correlation",
    "sample_costs",
];

/// The figures drawn for a job kind (the dashboard offers these).
pub fn figures_for(kind: &str) -> Vec<&'static str> {
    crate::jobs::kinds::find(kind).map_or(vec![], |k| k.figures().to_vec())
}

#[derive(Debug, Default, Deserialize, utoipa::IntoParams)]
#[into_params(parameter_in = Query)]
pub struct FigureQuery {
    /// Width in pixels, 100..=4000 (default per figure; with only one of width and
    /// height given, the other keeps the default aspect ratio).
    width: Option<String>,
    /// Height in pixels, 100..=4000.
    height: Option<String>,
    /// Sphere maps: `mollweide` (default, equal-area) or `equirectangular`.
    projection: Option<String>,
    /// `bounds`, `activation_at_max`, `bound_curves`: the muscle (required).
    muscle: Option<String>,
    /// `bounds`: one alpha of the job (default: every alpha, as in the paper's Figure 4).
    alpha: Option<String>,
    /// `velocity_traces`, `velocity_heatmap`: comma-separated muscles (default all).
    muscles: Option<String>,
    /// `bound_curves`: index of the direction in the job's result (default 0).
    direction: Option<String>,
    /// `sample_*`: index of the task in an `activation_samples` job (default 0).
    task: Option<String>,
}

/// A figure of a succeeded job.
#[utoipa::path(get, path = "/v1/jobs/{id}/figures/{file}", tag = "figures",
    params(
        ("id" = String, Path, description = "Job id"),
        ("file" = String, Path, description = "`{name}.png` or `{name}.svg`; names: max_force, activation_at_max, width_at_max, bounds (vectormap); bound_curves (vectormap with \"alphas\": \"exact\": one direction's exact lower and upper bounds over alpha); mean_max_force, sd_max_force, bounds (vectormap_stats: means across models); velocity_heatmap, velocity_traces (fiber_velocity); polytope (polytope); sample_marginals, sample_correlation, sample_costs (activation_samples, ?task=K)"),
        FigureQuery),
    responses(
        (status = 200, description = "The figure (PNG rasterised from the same SVG, embedded font)",
            content((Vec<u8> = "image/png"), (String = "image/svg+xml"))),
        (status = 404, description = "Unknown job or figure name", body = super::error::Problem, content_type = "application/problem+json"),
        (status = 409, description = "The job has not succeeded", body = super::error::Problem, content_type = "application/problem+json"),
        (status = 422, description = "Unknown muscle, alpha or direction, bad size or projection, bound_curves of a job without exact curves, or a figure another kind of job draws", body = super::error::Problem, content_type = "application/problem+json")))]
pub async fn get_figure(
    State(state): State<AppState>,
    caller: super::auth::Caller,
    ApiPath((id, file)): ApiPath<(String, String)>,
    ApiQuery(q): ApiQuery<FigureQuery>,
) -> Result<Response, ApiError> {
    let unknown = || {
        ApiError::NotFound(format!(
            "no figure {file:?}; figures are {{name}}.png or {{name}}.svg with name one of {}",
            RENDERED.join(", ")
        ))
    };
    let (name, ext) = file.rsplit_once('.').ok_or_else(unknown)?;
    let format = Format::from_extension(ext).ok_or_else(unknown)?;
    let name = RENDERED
        .into_iter()
        .find(|n| *n == name)
        .ok_or_else(unknown)?;
    let _slot = state.reads.slot()?;
    let (job, stored) = find_succeeded(&state, &id, caller.scope()).await?;
    let head = Head::of(&state, &caller, job).await?;
    let body = tokio::task::spawn_blocking(move || -> Result<Vec<u8>, ApiError> {
        let svg = build(&head, &stored, name, &q)?;
        Ok(figures::encode(svg, format)?)
    })
    .await
    .map_err(|e| ApiError::Internal(e.to_string()))??;
    let mut resp = (StatusCode::OK, body).into_response();
    let h = resp.headers_mut();
    h.insert(
        header::CONTENT_TYPE,
        HeaderValue::from_static(format.content_type()),
    );
    Ok(resp)
}

/// The job a figure is drawn for, with the names of its inputs: each figure's
/// heading is its title over the job's caption line.
struct Head {
    job: JobRecord,
    names: Vec<(String, String)>,
    /// The body of the job's `model`, when it has one and it is still stored.
    model: Option<Vec<u8>>,
}

impl Head {
    /// Looks up the names of the job's models and motion (ids kept when not found).
    async fn of(
        state: &AppState,
        caller: &super::auth::Caller,
        job: JobRecord,
    ) -> Result<Head, ApiError> {
        let p = &job.params;
        let mut wanted: Vec<(DocKind, String)> = strings(&p["models"])
            .into_iter()
            .chain(p["model"].as_str().map(String::from))
            .map(|id| (DocKind::Model, id))
            .collect();
        wanted.extend(
            p["motion"]
                .as_str()
                .map(|m| (DocKind::Motion, m.to_string())),
        );
        let mut names = Vec::new();
        let mut model = None;
        for (kind, id) in wanted {
            if let Some(d) = state.store.get_document(kind, &id, caller.scope()).await? {
                if kind == DocKind::Model && p["model"] == id.as_str() {
                    model = Some(d.body);
                }
                names.push((id, d.name));
            }
        }
        Ok(Head { job, names, model })
    }

    /// The lines of action of the job's model within its `activation_limits`
    /// (none when the model is gone or its J_v^T has rank below 3).
    fn lines_of_action(&self) -> Result<Vec<LineOfAction>, Invalid> {
        let Some(body) = &self.model else {
            return Ok(vec![]);
        };
        let model = LimbModel::from_json_bytes(body)?;
        let limits: Option<LimitsRequest> =
            serde_json::from_value(self.job.params["activation_limits"].clone()).ok();
        let p = ForceProblem::new(&model, &limits_of(&limits))?;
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

    fn kind(&self) -> &str {
        &self.job.kind
    }

    /// `title` over the caption; `count` is the figure's N when the job's
    /// parameters hold none.
    fn heading(&self, title: impl Into<String>, count: Option<String>) -> Heading {
        let name_of = |id: &str| {
            self.names
                .iter()
                .find(|(i, _)| i == id)
                .map(|(_, n)| n.clone())
        };
        Heading {
            title: title.into(),
            caption: caption(&self.job.id, &self.job.params, &name_of, count),
        }
    }
}

impl From<FigureError> for ApiError {
    fn from(e: FigureError) -> Self {
        match e {
            FigureError::Invalid(i) => i.into(),
            FigureError::Raster(m) => ApiError::Internal(m),
        }
    }
}

fn strings(v: &Value) -> Vec<String> {
    v.as_array()
        .map(|a| {
            a.iter()
                .filter_map(|s| s.as_str().map(String::from))
                .collect()
        })
        .unwrap_or_default()
}

/// `?muscle`, required, among `available`.
fn pick_muscle(q: &FigureQuery, available: &[String]) -> Result<usize, Invalid> {
    let list = available.join(",");
    let Some(m) = q.muscle.as_deref() else {
        return Err(Invalid::one(
            "?muscle",
            format!("this figure needs ?muscle=, one of {list}"),
        ));
    };
    available.iter().position(|a| a == m).ok_or_else(|| {
        Invalid::one(
            "?muscle",
            format!("no muscle {m:?} in this result; it has {list}"),
        )
    })
}

/// `?alpha` among `available` (matched to 1e-9), or every alpha when absent.
fn pick_alphas(q: &FigureQuery, available: &[f64]) -> Result<Vec<usize>, Invalid> {
    if available.is_empty() {
        return Err(Invalid::one(
            "?alpha",
            "this job computed no activation bounds (it was submitted without alphas)",
        ));
    }
    let Some(s) = q.alpha.as_deref() else {
        return Ok((0..available.len()).collect());
    };
    let a = s.trim().parse::<f64>().ok().filter(|a| a.is_finite());
    a.and_then(|a| available.iter().position(|b| (a - b).abs() < 1e-9))
        .map(|i| vec![i])
        .ok_or_else(|| {
            Invalid::one(
                "?alpha",
                format!("alpha {s:?} is not in this result; it has {available:?}"),
            )
        })
}

fn projection(q: &FigureQuery) -> Result<Projection, Invalid> {
    let s = q.projection.as_deref().unwrap_or("mollweide");
    Projection::parse(s).ok_or_else(|| {
        Invalid::one(
            "?projection",
            format!("expected mollweide or equirectangular, found {s:?}"),
        )
    })
}

/// The SVG of figure `name` for a stored result of `kind`.
fn build(head: &Head, r: &StoredResult, name: &str, q: &FigureQuery) -> Result<String, ApiError> {
    let kind = head.kind();
    if !figures_for(kind).contains(&name) {
        return Err(Invalid::one(
            "figure",
            format!(
                "figure {name} is not drawn for a {kind} job; its figures are {}",
                figures_for(kind).join(", ")
            ),
        )
        .into());
    }
    match name {
        "velocity_heatmap" | "velocity_traces" => {
            let muscles = q.muscles.as_deref().map(|s| {
                s.split(',')
                    .map(str::trim)
                    .filter(|t| !t.is_empty())
                    .map(String::from)
                    .collect::<Vec<_>>()
            });
            let v = Velocities::from_json(&r.meta["result"], muscles.as_deref())?;
            if name == "velocity_heatmap" {
                let h = (80 + 22 * v.series.len()).clamp(300, 2000) as u32;
                let size = size(q, (1000, h))?;
                Ok(figures::velocity_heatmap(
                    &head.heading("Normalised fibre velocity (nominal model)", None),
                    &v,
                    size,
                ))
            } else {
                let size = size(q, (1000, 700))?;
                Ok(figures::velocity_traces(
                    &head.heading("Fibre velocity with Monte Carlo 5–95 % band", None),
                    &v,
                    size,
                ))
            }
        }
        "bound_curves" => bound_curves(head, r, q),
        "sample_marginals" | "sample_correlation" | "sample_costs" => {
            sample_figure(head, r, name, q)
        }
        "polytope" => {
            let mut p = PolytopeData::from_json(&r.meta["result"]);
            p.lines = head.lines_of_action()?;
            let vertices = format!("N = {} vertices", p.vertices.len());
            Ok(figures::polytope(
                &head.heading("Force polytope", Some(vertices)),
                &p,
                size(q, (1000, 520))?,
            ))
        }
        _ => sphere_figure(head, r, name, q),
    }
}

/// A sampler figure of task `?task`.
fn sample_figure(
    head: &Head,
    r: &StoredResult,
    name: &str,
    q: &FigureQuery,
) -> Result<String, ApiError> {
    use crate::figures::samples;
    let t = crate::jobs::kinds::activation_samples::task_result(r, q.task.as_deref())?;
    let d = samples::SampleData::from_json(t);
    let alpha = t["alpha"].as_f64().unwrap_or(f64::NAN);
    let n = d.muscles.len() as u32;
    type Draw = fn(&mut crate::figures::svg::Svg, crate::figures::svg::Rect, &samples::SampleData);
    let (title, draw, default): (String, Draw, (u32, u32)) = match name {
        "sample_marginals" => (
            format!("Sampled activations within their feasible ranges, α = {alpha}"),
            samples::marginals,
            (1000, (90 + 22 * n).clamp(300, 2000)),
        ),
        "sample_correlation" => (
            format!("Correlations of sampled activations, α = {alpha}"),
            samples::correlation,
            (
                (260 + 20 * n).clamp(400, 2000),
                (200 + 20 * n).clamp(340, 2000),
            ),
        ),
        _ => (
            format!("Costs of the sampled activations, α = {alpha}"),
            samples::costs,
            (1000, 700),
        ),
    };
    let heading = head.heading(title, None);
    Ok(figures::sample_figure(
        &heading,
        &d,
        draw,
        size(q, default)?,
    ))
}

/// One direction's exact bound curves of `?muscle`.
fn bound_curves(head: &Head, r: &StoredResult, q: &FigureQuery) -> Result<String, ApiError> {
    let muscles = strings(&r.meta["muscles"]);
    let m = pick_muscle(q, &muscles)?;
    let name = &muscles[m];
    let codec = |e| ApiError::from(crate::jobs::render::RenderError::from(e));
    let (Some(lower), Some(upper)) = (
        curves(r, Bound::Lower, name).map_err(codec)?,
        curves(r, Bound::Upper, name).map_err(codec)?,
    ) else {
        return Err(Invalid::one(
            "figure",
            "figure bound_curves needs a vectormap job submitted with \"alphas\": \"exact\"",
        )
        .into());
    };
    let directions = r.array(&Field::Directions).map_err(codec)?;
    let n = directions.len() / 3;
    let k = match q.direction.as_deref() {
        None => 0,
        Some(s) => s
            .trim()
            .parse::<usize>()
            .ok()
            .filter(|&k| k < n)
            .ok_or_else(|| {
                Invalid::one(
                    "?direction",
                    format!(
                        "expected a direction index from 0 to {}, found {s:?}",
                        n.saturating_sub(1)
                    ),
                )
            })?,
    };
    let finite = |c: &[(f64, f64)]| -> Vec<(f64, f64)> {
        c.iter()
            .copied()
            .filter(|(a, v)| a.is_finite() && v.is_finite())
            .collect()
    };
    let curves = BoundCurves {
        lower: lower.get(k).map(|c| finite(c)).unwrap_or_default(),
        upper: upper.get(k).map(|c| finite(c)).unwrap_or_default(),
        alpha_min: r.meta["alpha_min"].as_f64().unwrap_or(0.5),
    };
    let d: Vec<String> = directions[3 * k..3 * k + 3]
        .iter()
        .map(|x| format!("{x:.3}"))
        .collect();
    let title = format!(
        "Exact activation bounds of {name} over α, direction ({})",
        d.join(", ")
    );
    let heading = head.heading(title, None);
    Ok(figures::bound_curves(
        &heading,
        &curves,
        size(q, (900, 520))?,
    ))
}

fn size(q: &FigureQuery, default: (u32, u32)) -> Result<(u32, u32), Invalid> {
    figures::size(q.width.as_deref(), q.height.as_deref(), default)
}

/// Vectormap figures: one or more sphere maps.
fn sphere_figure(
    head: &Head,
    r: &StoredResult,
    name: &str,
    q: &FigureQuery,
) -> Result<String, ApiError> {
    let kind = head.kind();
    let projection = projection(q)?;
    let dirs: Vec<[f64; 3]> = r
        .array(&Field::Directions)
        .map_err(crate::jobs::render::RenderError::from)?
        .chunks_exact(3)
        .map(|c| [c[0], c[1], c[2]])
        .collect();
    let nd = dirs.len();
    let array = |field: Field| -> Result<Vec<f64>, ApiError> {
        r.array(&field)
            .map_err(|e| crate::jobs::render::RenderError::from(e).into())
    };
    let single = |title: &str, values: Vec<f64>, scale: Scale| -> Result<String, ApiError> {
        let size = size(q, (1000, 560))?;
        let panels = [MapPanel {
            title: String::new(),
            values: &values,
        }];
        let heading = head.heading(title, None);
        Ok(figures::vector_maps(
            &heading, &dirs, &panels, 1, &scale, projection, size,
        ))
    };
    match name {
        "max_force" | "mean_max_force" | "sd_max_force" => {
            let (title, label) = match name {
                "max_force" => ("Maximal endpoint force c(d)", "max force (N)"),
                "mean_max_force" => ("Mean maximal force across models", "mean max force (N)"),
                _ => ("SD of maximal force across models", "SD of max force (N)"),
            };
            let field = match name {
                "max_force" => Field::MaxForce,
                "mean_max_force" => Field::StatMaxForce(Stat::Mean),
                _ => Field::StatMaxForce(Stat::Sd),
            };
            let v = array(field)?;
            let scale = Scale::from_zero(&v, label);
            single(title, v, scale)
        }
        "width_at_max" => {
            let v = array(Field::WidthAtMax)?;
            single(
                "Widest activation range at maximal force",
                v,
                Scale::activation("activation range"),
            )
        }
        "activation_at_max" => {
            let muscles = strings(&r.meta["activation_muscles"]);
            let m = pick_muscle(q, &muscles)?;
            let v = array(Field::Activation {
                muscle: muscles[m].clone(),
            })?;
            single(
                &format!("Activation of {} at maximal force", muscles[m]),
                v,
                Scale::activation("activation"),
            )
        }
        _ => {
            // bounds: lower (top row) and upper (bottom row), one column per alpha.
            let stats = kind == "vectormap_stats";
            let key = if stats { "shared_muscles" } else { "muscles" };
            let muscles = strings(&r.meta[key]);
            let alphas: Vec<f64> = r.meta["alphas"]
                .as_array()
                .map(|a| a.iter().filter_map(Value::as_f64).collect())
                .unwrap_or_default();
            let m = pick_muscle(q, &muscles)?;
            let ai = pick_alphas(q, &alphas)?;
            let series = |bound: Bound| -> Result<Vec<Vec<f64>>, ApiError> {
                let (data, base) = if stats {
                    (
                        array(Field::StatBound(Stat::Mean, bound))?,
                        m * alphas.len(),
                    )
                } else {
                    let muscle = muscles[m].clone();
                    (array(Field::Bound { bound, muscle })?, 0)
                };
                ai.iter()
                    .map(|&a| {
                        let start = (base + a) * nd;
                        data.get(start..start + nd)
                            .map(<[f64]>::to_vec)
                            .ok_or_else(|| {
                                let bound = bound.name();
                                ApiError::Internal(format!("stored {bound} bounds are short"))
                            })
                    })
                    .collect()
            };
            let (lower, upper) = (series(Bound::Lower)?, series(Bound::Upper)?);
            let mut panels = Vec::new();
            for (label, data) in [("lower", &lower), ("upper", &upper)] {
                for (k, &a) in ai.iter().enumerate() {
                    panels.push(MapPanel {
                        title: format!("{label}, α = {}", alphas[a]),
                        values: &data[k],
                    });
                }
            }
            let cols = ai.len();
            let default = if cols == 1 {
                (1100, 380)
            } else {
                ((260 * cols + 120).min(4000) as u32, 420)
            };
            let mean = if stats { "mean " } else { "" };
            let title = format!(
                "Feasible activation bounds of {}: {mean}lower and upper",
                muscles[m]
            );
            Ok(figures::vector_maps(
                &head.heading(title, None),
                &dirs,
                &panels,
                cols,
                &Scale::activation("activation"),
                projection,
                size(q, default)?,
            ))
        }
    }
}
