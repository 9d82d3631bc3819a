//! Models and motions: content-addressed input documents.

use axum::Json;
use axum::extract::State;
use axum::http::StatusCode;
use serde_json::{Value, json};

use super::auth::Caller;
use super::{ApiError, ApiPath, AppState, Body};
use crate::access::Role;
use crate::model::{LimbModel, Motion, content_id};
use crate::store::{DocKind, Document, now_rfc3339};

/// A parsed input ready to be stored.
pub struct NewDocument {
    pub canonical: Value,
    pub name: String,
    /// List-route summary (id added on store).
    pub summary: Value,
    /// Extra fields of the POST response.
    pub detail: Value,
}

pub fn model_document(m: &LimbModel) -> NewDocument {
    NewDocument {
        canonical: m.to_canonical_json(),
        name: m.name.clone(),
        summary: json!({"name": m.name, "n_dofs": m.n_dofs(), "n_muscles": m.n_muscles()}),
        detail: json!({
            "dofs": m.dofs,
            "muscles": m.muscle_names(),
            "has_endpoint_jacobian": m.endpoint_jacobian.is_some(),
            "has_fiber_lengths": m.muscles.iter().all(|x| x.optimal_fiber_length.is_some()),
        }),
    }
}

/// Stores `doc` under its content id: 201 when new, 200 when already stored.
pub async fn store_document(
    state: &AppState,
    caller: &Caller,
    kind: DocKind,
    prefix: &str,
    doc: NewDocument,
) -> Result<(StatusCode, Json<Value>), ApiError> {
    let id = content_id(prefix, &doc.canonical);
    let mut summary = doc.summary;
    summary["id"] = json!(id);
    let new = state
        .store
        .put_document(
            &Document {
                id: id.clone(),
                kind,
                name: doc.name,
                summary: summary.clone(),
                body: serde_json::to_vec(&doc.canonical).expect("value serialises"),
                created_at: now_rfc3339(),
            },
            &caller.user,
        )
        .await?;
    let mut out = summary;
    if let (Some(o), Value::Object(extra)) = (out.as_object_mut(), doc.detail) {
        o.extend(extra);
    }
    Ok((
        if new {
            StatusCode::CREATED
        } else {
            StatusCode::OK
        },
        Json(out),
    ))
}

pub async fn list_documents(
    state: &AppState,
    caller: &Caller,
    kind: DocKind,
    key: &str,
) -> Result<Json<Value>, ApiError> {
    let docs = state.store.list_documents(kind, caller.scope()).await?;
    Ok(Json(
        json!({ key: docs.into_iter().map(|d| d.summary).collect::<Vec<_>>() }),
    ))
}

pub async fn get_document(
    state: &AppState,
    caller: &Caller,
    kind: DocKind,
    id: &str,
) -> Result<Json<Value>, ApiError> {
    let unknown = || ApiError::NotFound(format!("no {} with id {id:?}", kind.as_str()));
    // No id holds a control character: such text is not sent to the database.
    if crate::model::fields::name_problem(id).is_some() {
        return Err(unknown());
    }
    let doc = state
        .store
        .get_document(kind, id, caller.scope())
        .await?
        .ok_or_else(unknown)?;
    let mut body: Value =
        serde_json::from_slice(&doc.body).map_err(|e| ApiError::Internal(e.to_string()))?;
    body["id"] = json!(doc.id);
    Ok(Json(body))
}

/// Upload a limb model (FORMAT.md). The id is derived from the model's content.
#[utoipa::path(post, path = "/v1/models", tag = "models",
    request_body(content = Value, content_type = "application/json", description = "A model file (../shared/models/FORMAT.md)"),
    responses(
        (status = 201, description = "Stored", body = Value),
        (status = 200, description = "An identical model was already stored", body = Value),
        (status = 400, description = "Malformed JSON", body = super::error::Problem, content_type = "application/problem+json"),
        (status = 413, description = "Body too large", body = super::error::Problem, content_type = "application/problem+json"),
        (status = 415, description = "Not JSON", body = super::error::Problem, content_type = "application/problem+json"),
        (status = 422, description = "Invalid fields", body = super::error::Problem, content_type = "application/problem+json")))]
pub async fn post_model(
    State(state): State<AppState>,
    caller: Caller,
    body: Body,
) -> Result<(StatusCode, Json<Value>), ApiError> {
    caller.require(Role::Submit)?;
    let model = LimbModel::from_value(&body.json()?)?;
    store_document(
        &state,
        &caller,
        DocKind::Model,
        "m_",
        model_document(&model),
    )
    .await
}

/// List stored models.
#[utoipa::path(get, path = "/v1/models", tag = "models",
    responses((status = 200, description = "{\"models\": [{id, name, n_dofs, n_muscles}]}", body = Value)))]
pub async fn list_models(
    State(state): State<AppState>,
    caller: Caller,
) -> Result<Json<Value>, ApiError> {
    list_documents(&state, &caller, DocKind::Model, "models").await
}

/// A stored model (canonical form, with its id).
#[utoipa::path(get, path = "/v1/models/{id}", tag = "models",
    params(("id" = String, Path, description = "Model id")),
    responses((status = 200, description = "The model", body = Value),
              (status = 404, description = "Unknown id", body = super::error::Problem, content_type = "application/problem+json")))]
pub async fn get_model(
    State(state): State<AppState>,
    caller: Caller,
    ApiPath(id): ApiPath<String>,
) -> Result<Json<Value>, ApiError> {
    get_document(&state, &caller, DocKind::Model, &id).await
}

pub fn motion_document(m: &Motion) -> NewDocument {
    let canonical = m.to_canonical_json();
    NewDocument {
        name: m.name.clone(),
        summary: json!({"name": m.name, "n_dofs": m.dofs.len(), "n_postures": m.angles.len(),
                        "n_intervals": m.n_intervals()}),
        detail: json!({"dofs": m.dofs, "posture_dependent_moment_arms": m.moment_arms.is_some()}),
        canonical,
    }
}

/// Upload a motion: FORMAT.md JSON (`application/json`) or an OpenSim `.mot`/`.sto`
/// file (`text/plain`, `text/tab-separated-values` or `application/octet-stream`).
/// The id is derived from the motion's content.
#[utoipa::path(post, path = "/v1/motions", tag = "motions",
    request_body(content = Value, description = "A motion: JSON (FORMAT.md) or OpenSim .mot/.sto text"),
    responses(
        (status = 201, description = "Stored", body = Value),
        (status = 200, description = "An identical motion was already stored", body = Value),
        (status = 400, description = "Malformed JSON", body = super::error::Problem, content_type = "application/problem+json"),
        (status = 413, description = "Body too large", body = super::error::Problem, content_type = "application/problem+json"),
        (status = 415, description = "Unsupported content type", body = super::error::Problem, content_type = "application/problem+json"),
        (status = 422, description = "Invalid fields", body = super::error::Problem, content_type = "application/problem+json")))]
pub async fn post_motion(
    State(state): State<AppState>,
    caller: Caller,
    body: Body,
) -> Result<(StatusCode, Json<Value>), ApiError> {
    caller.require(Role::Submit)?;
    let motion = match body.content_type.as_str() {
        "text/plain" | "text/tab-separated-values" | "application/octet-stream" => {
            let text = std::str::from_utf8(&body.bytes).map_err(|_| {
                ApiError::BadRequest("an OpenSim motion file must be UTF-8 text".into(), vec![])
            })?;
            Motion::from_opensim(text)?
        }
        _ => Motion::from_value(&body.json()?)?,
    };
    store_document(
        &state,
        &caller,
        DocKind::Motion,
        "mo_",
        motion_document(&motion),
    )
    .await
}

/// List stored motions.
#[utoipa::path(get, path = "/v1/motions", tag = "motions",
    responses((status = 200, description = "{\"motions\": [{id, name, n_dofs, n_postures, n_intervals}]}", body = Value)))]
pub async fn list_motions(
    State(state): State<AppState>,
    caller: Caller,
) -> Result<Json<Value>, ApiError> {
    list_documents(&state, &caller, DocKind::Motion, "motions").await
}

/// A stored motion (canonical JSON form, with its id).
#[utoipa::path(get, path = "/v1/motions/{id}", tag = "motions",
    params(("id" = String, Path, description = "Motion id")),
    responses((status = 200, description = "The motion", body = Value),
              (status = 404, description = "Unknown id", body = super::error::Problem, content_type = "application/problem+json")))]
pub async fn get_motion(
    State(state): State<AppState>,
    caller: Caller,
    ApiPath(id): ApiPath<String>,
) -> Result<Json<Value>, ApiError> {
    get_document(&state, &caller, DocKind::Motion, &id).await
}
