//! Figures of a finished job as PNG or SVG: `GET /v1/jobs/{id}/figures/{name}.{png|svg}`.
//! This module only finds the job, its kind's figure and the names of its
//! inputs; the kind picks its data (`crate::jobs::kinds`), `crate::figures`
//! draws.

use axum::extract::State;
use axum::http::{HeaderValue, StatusCode, header};
use axum::response::{IntoResponse, Response};

use super::error::ApiError;
use super::extract::{ApiPath, ApiQuery};
use super::lookup::find_succeeded;
use super::state::AppState;
use crate::figures::error::FigureError;
use crate::figures::{self, Format};
use crate::jobs::kinds::{self, figure::FigureContext, figure::FigureQuery};
use crate::model::fields::Invalid;
use crate::result::json::strings;
use crate::store::{DocKind, JobRecord};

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
pub(crate) async fn get_figure(
    State(state): State<AppState>,
    caller: super::auth::Caller,
    ApiPath((id, file)): ApiPath<(String, String)>,
    ApiQuery(q): ApiQuery<FigureQuery>,
) -> Result<Response, ApiError> {
    let names = kinds::figure_names();
    let unknown = || {
        ApiError::NotFound(format!(
            "no figure {file:?}; figures are {{name}}.png or {{name}}.svg with name one of {}",
            names.join(", ")
        ))
    };
    let (name, ext) = file.rsplit_once('.').ok_or_else(unknown)?;
    let format = Format::from_extension(ext).ok_or_else(unknown)?;
    if !names.contains(&name) {
        return Err(unknown());
    }
    let _slot = state.reads.slot(&caller)?;
    let (job, stored) = find_succeeded(&state, &id, caller.scope()).await?;
    let kind = kinds::find(&job.kind).ok_or_else(|| {
        ApiError::Internal(format!("job {id} is of no known kind {:?}", job.kind))
    })?;
    let figure = kind
        .figures()
        .iter()
        .find(|f| f.name == name)
        .ok_or_else(|| {
            let theirs: Vec<&str> = kind.figures().iter().map(|f| f.name).collect();
            Invalid::one(
                "figure",
                format!(
                    "figure {name} is not drawn for a {} job; its figures are {}",
                    job.kind,
                    theirs.join(", ")
                ),
            )
        })?;
    let ctx = context(&state, &caller, job).await?;
    let body = tokio::task::spawn_blocking(move || -> Result<Vec<u8>, ApiError> {
        let svg = figure.svg(&ctx, &stored, &q)?;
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

/// The job's context for its figures' headings: the names of its models and
/// motion (ids kept when not found) and its model's body.
async fn context(
    state: &AppState,
    caller: &super::auth::Caller,
    job: JobRecord,
) -> Result<FigureContext, ApiError> {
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
    let kind_caption = kinds::find(&job.kind).map_or(vec![], |k| k.caption(p));
    Ok(FigureContext {
        job_id: job.id,
        params: job.params,
        names,
        model,
        kind_caption,
    })
}

impl From<FigureError> for ApiError {
    fn from(e: FigureError) -> Self {
        match e {
            FigureError::Invalid(i) => i.into(),
            FigureError::Raster(m) => ApiError::Internal(m),
        }
    }
}
