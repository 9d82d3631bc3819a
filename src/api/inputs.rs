//! Models, motions and tasks: content-addressed input documents.

use axum::Json;
use axum::extract::State;
use axum::http::StatusCode;
use serde::Serialize;
use serde::de::DeserializeOwned;
use serde_json::Value;

use super::auth::Caller;
use super::bodies::{
    Model, ModelList, ModelStored, ModelSummary, Motion as MotionBody, MotionList, MotionStored,
    MotionSummary, Task as TaskBody, TaskList, TaskStored, TaskSummary,
};
use super::error::{ApiError, Problem};
use super::extract::{ApiPath, Body};
use super::state::AppState;
use crate::access::Role;
use crate::model::task::Load;
use crate::model::{LimbModel, Motion, Task, content_id};
use crate::store::{DocKind, Document, Put, now_rfc3339};

pub(crate) fn model_document(m: &LimbModel, id: String) -> ModelStored {
    ModelStored {
        summary: ModelSummary {
            id,
            name: m.name.clone(),
            n_dofs: m.n_dofs(),
            n_muscles: m.n_muscles(),
        },
        dofs: m.dofs.clone(),
        muscles: m.muscle_names(),
        has_endpoint_jacobian: m.endpoint_jacobian.is_some(),
        has_fiber_lengths: m.muscles.iter().all(|x| x.optimal_fiber_length.is_some()),
    }
}

/// Stores a document of `canonical` JSON under its content id, with the list
/// summary `summary` picks out of its POST answer `stored(id)`: 201 when new,
/// 200 when already stored.
pub(crate) async fn store_document<S: Serialize, T: Serialize>(
    state: &AppState,
    caller: &Caller,
    kind: DocKind,
    (prefix, canonical, name): (&str, Value, String),
    stored: impl FnOnce(String) -> S,
    summary: impl FnOnce(&S) -> &T,
) -> Result<(StatusCode, Json<S>), ApiError> {
    let id = content_id(prefix, &canonical);
    let out = stored(id.clone());
    let summary = serde_json::to_value(summary(&out)).expect("a summary serialises");
    let body = serde_json::to_vec(&canonical).expect("value serialises");
    let quota = super::keep::quota(state, caller);
    let bytes = body.len() as u64;
    let put = state
        .store
        .put_document(
            &Document {
                id,
                kind,
                name,
                summary,
                body,
                created_at: now_rfc3339(),
            },
            &caller.user,
            quota,
        )
        .await?;
    match (put, quota) {
        (Put::Added, _) => Ok((StatusCode::CREATED, Json(out))),
        (Put::Held, _) => Ok((StatusCode::OK, Json(out))),
        (Put::OverQuota(held), max) => Err(super::keep::over_quota(
            caller,
            held,
            max.unwrap_or_default(),
            bytes,
        )),
    }
}

/// The stored summaries of the documents of `kind` the caller may see.
pub(crate) async fn list_documents<T: DeserializeOwned>(
    state: &AppState,
    caller: &Caller,
    kind: DocKind,
) -> Result<Vec<T>, ApiError> {
    let docs = state.store.list_documents(kind, caller.scope()).await?;
    docs.into_iter()
        .map(|d| {
            serde_json::from_value(d.summary)
                .map_err(|e| ApiError::Internal(format!("stored summary of {}: {e}", d.id)))
        })
        .collect()
}

/// A stored document in canonical form, with its id.
pub(crate) async fn get_document<T: DeserializeOwned>(
    state: &AppState,
    caller: &Caller,
    kind: DocKind,
    id: &str,
) -> Result<Json<T>, ApiError> {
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
    body["id"] = Value::String(doc.id);
    serde_json::from_value(body)
        .map(Json)
        .map_err(|e| ApiError::Internal(format!("stored {} {id}: {e}", kind.as_str())))
}

/// Upload a limb model (FORMAT.md). The id is derived from the model's content.
#[utoipa::path(post, path = "/v1/models", tag = "models",
    request_body(content = Model, content_type = "application/json",
        description = "A model file (../shared/models/FORMAT.md); an `id` member is ignored",
        example = json!(demo_model())),
    responses(
        (status = 201, description = "Stored", body = ModelStored, links(
            ("model" = (operation_id = "get_model", parameters(("id" = "$response.body#/id")))),
            ("vectormap" = (operation_id = "post_job", request_body = json!({"kind": "vectormap",
                "model": "$response.body#/id", "directions": {"fibonacci": 20}, "alphas": [0.5, 1.0]}))))),
        (status = 200, description = "An identical model was already stored", body = ModelStored, links(
            ("model" = (operation_id = "get_model", parameters(("id" = "$response.body#/id")))),
            ("vectormap" = (operation_id = "post_job", request_body = json!({"kind": "vectormap",
                "model": "$response.body#/id", "directions": {"fibonacci": 20}, "alphas": [0.5, 1.0]}))))),
        (status = 400, description = "Malformed JSON", body = Problem, content_type = "application/problem+json"),
        (status = 413, description = "Body too large", body = Problem, content_type = "application/problem+json"),
        (status = 415, description = "Not JSON", body = Problem, content_type = "application/problem+json"),
        (status = 422, description = "Invalid fields", body = Problem, content_type = "application/problem+json")))]
pub async fn post_model(
    State(state): State<AppState>,
    caller: Caller,
    body: Body,
) -> Result<(StatusCode, Json<ModelStored>), ApiError> {
    caller.require(Role::Submit)?;
    let model = LimbModel::from_value(&body.json()?)?;
    store_document(
        &state,
        &caller,
        DocKind::Model,
        ("m_", model.to_canonical_json(), model.name.clone()),
        |id| model_document(&model, id),
        |s| &s.summary,
    )
    .await
}

/// List stored models.
#[utoipa::path(get, path = "/v1/models", tag = "models",
    responses((status = 200, description = "The models", body = ModelList, links(
        ("first" = (operation_id = "get_model", parameters(("id" = "$response.body#/models/0/id"))))))))]
pub(crate) async fn list_models(
    State(state): State<AppState>,
    caller: Caller,
) -> Result<Json<ModelList>, ApiError> {
    Ok(Json(ModelList {
        models: list_documents(&state, &caller, DocKind::Model).await?,
    }))
}

/// A stored model (canonical form, with its id).
#[utoipa::path(get, path = "/v1/models/{id}", tag = "models",
    params(("id" = String, Path, description = "Model id")),
    responses((status = 200, description = "The model", body = Model),
              (status = 404, description = "Unknown id", body = Problem, content_type = "application/problem+json")))]
pub(crate) async fn get_model(
    State(state): State<AppState>,
    caller: Caller,
    ApiPath(id): ApiPath<String>,
) -> Result<Json<Model>, ApiError> {
    get_document(&state, &caller, DocKind::Model, &id).await
}

pub(crate) fn motion_document(m: &Motion, id: String) -> MotionStored {
    MotionStored {
        summary: MotionSummary {
            id,
            name: m.name.clone(),
            n_dofs: m.dofs.len(),
            n_postures: m.angles.len(),
            n_intervals: m.n_intervals(),
        },
        dofs: m.dofs.clone(),
        posture_dependent_moment_arms: m.has_posture_moment_arms(),
    }
}

/// Upload a motion: FORMAT.md JSON (`application/json`) or an OpenSim `.mot`/`.sto`
/// file (`text/plain`, `text/tab-separated-values` or `application/octet-stream`).
/// The id is derived from the motion's content.
#[utoipa::path(post, path = "/v1/motions", tag = "motions",
    request_body(description = "A motion: JSON (FORMAT.md) or OpenSim .mot/.sto text", content(
        (MotionBody = "application/json", example = json!(demo_motion())),
        (String = "text/plain"))),
    responses(
        (status = 201, description = "Stored", body = MotionStored, links(
            ("motion" = (operation_id = "get_motion", parameters(("id" = "$response.body#/id")))))),
        (status = 200, description = "An identical motion was already stored", body = MotionStored, links(
            ("motion" = (operation_id = "get_motion", parameters(("id" = "$response.body#/id")))))),
        (status = 400, description = "Malformed JSON", body = Problem, content_type = "application/problem+json"),
        (status = 413, description = "Body too large", body = Problem, content_type = "application/problem+json"),
        (status = 415, description = "Unsupported content type", body = Problem, content_type = "application/problem+json"),
        (status = 422, description = "Invalid fields", body = Problem, content_type = "application/problem+json")))]
pub async fn post_motion(
    State(state): State<AppState>,
    caller: Caller,
    body: Body,
) -> Result<(StatusCode, Json<MotionStored>), ApiError> {
    caller.require(Role::Submit)?;
    let motion = match opensim_text(&body, "motion")? {
        Some(text) => Motion::from_opensim(text)?,
        None => Motion::from_value(&body.json()?)?,
    };
    store_document(
        &state,
        &caller,
        DocKind::Motion,
        ("mo_", motion.to_canonical_json(), motion.name.clone()),
        |id| motion_document(&motion, id),
        |s| &s.summary,
    )
    .await
}

/// List stored motions.
#[utoipa::path(get, path = "/v1/motions", tag = "motions",
    responses((status = 200, description = "The motions", body = MotionList, links(
        ("first" = (operation_id = "get_motion", parameters(("id" = "$response.body#/motions/0/id"))))))))]
pub(crate) async fn list_motions(
    State(state): State<AppState>,
    caller: Caller,
) -> Result<Json<MotionList>, ApiError> {
    Ok(Json(MotionList {
        motions: list_documents(&state, &caller, DocKind::Motion).await?,
    }))
}

/// A stored motion (canonical JSON form, with its id).
#[utoipa::path(get, path = "/v1/motions/{id}", tag = "motions",
    params(("id" = String, Path, description = "Motion id")),
    responses((status = 200, description = "The motion", body = MotionBody),
              (status = 404, description = "Unknown id", body = Problem, content_type = "application/problem+json")))]
pub(crate) async fn get_motion(
    State(state): State<AppState>,
    caller: Caller,
    ApiPath(id): ApiPath<String>,
) -> Result<Json<MotionBody>, ApiError> {
    get_document(&state, &caller, DocKind::Motion, &id).await
}

/// The body as the text of an OpenSim file (of a `what`) when its content
/// type is `text/plain`, `text/tab-separated-values` or
/// `application/octet-stream`; None for JSON.
fn opensim_text<'a>(body: &'a Body, what: &str) -> Result<Option<&'a str>, ApiError> {
    match body.content_type.as_str() {
        "text/plain" | "text/tab-separated-values" | "application/octet-stream" => {
            std::str::from_utf8(&body.bytes).map(Some).map_err(|_| {
                ApiError::BadRequest(format!("an OpenSim {what} file must be UTF-8 text"), vec![])
            })
        }
        _ => Ok(None),
    }
}

pub(crate) fn task_document(t: &Task, id: String) -> TaskStored {
    let (dofs, load) = match &t.load {
        Load::GeneralizedForces { dofs, .. } => (dofs.clone(), "generalized_forces"),
        Load::EndpointForce { .. } => (vec![], "endpoint_force"),
    };
    TaskStored {
        summary: TaskSummary {
            id,
            name: t.name.clone(),
            n_frames: t.n_frames(),
            n_dofs: dofs.len(),
            time_range: [t.times[0], t.times[t.times.len() - 1]],
            load: load.into(),
        },
        dofs,
        ignored_columns: t.ignored_columns.clone(),
    }
}

/// Upload a task, the loads a motion analysis asks the muscles to produce:
/// JSON (`application/json`: `times` with `dofs` and `generalized_forces`, or
/// `endpoint_force`) or OpenSim inverse-dynamics output as it comes (`.sto`
/// text: `<coordinate>_moment` and `<coordinate>_force` columns; others are
/// ignored and listed). Every value must be finite. The id is derived from the
/// task's content.
#[utoipa::path(post, path = "/v1/tasks", tag = "tasks",
    request_body(description = "A task: JSON or OpenSim inverse-dynamics .sto text", content(
        (TaskBody = "application/json", example = json!(demo_task())),
        (String = "text/plain"))),
    responses(
        (status = 201, description = "Stored", body = TaskStored, links(
            ("task" = (operation_id = "get_task", parameters(("id" = "$response.body#/id")))))),
        (status = 200, description = "An identical task was already stored", body = TaskStored, links(
            ("task" = (operation_id = "get_task", parameters(("id" = "$response.body#/id")))))),
        (status = 400, description = "Malformed JSON", body = Problem, content_type = "application/problem+json"),
        (status = 413, description = "Body too large", body = Problem, content_type = "application/problem+json"),
        (status = 415, description = "Unsupported content type", body = Problem, content_type = "application/problem+json"),
        (status = 422, description = "Invalid fields", body = Problem, content_type = "application/problem+json")))]
pub async fn post_task(
    State(state): State<AppState>,
    caller: Caller,
    body: Body,
) -> Result<(StatusCode, Json<TaskStored>), ApiError> {
    caller.require(Role::Submit)?;
    let task = match opensim_text(&body, "inverse-dynamics")? {
        Some(text) => Task::from_opensim(text)?,
        None => Task::from_value(&body.json()?)?,
    };
    store_document(
        &state,
        &caller,
        DocKind::Task,
        ("t_", task.to_canonical_json(), task.name.clone()),
        |id| task_document(&task, id),
        |s| &s.summary,
    )
    .await
}

/// List stored tasks.
#[utoipa::path(get, path = "/v1/tasks", tag = "tasks",
    responses((status = 200, description = "The tasks", body = TaskList, links(
        ("first" = (operation_id = "get_task", parameters(("id" = "$response.body#/tasks/0/id"))))))))]
pub(crate) async fn list_tasks(
    State(state): State<AppState>,
    caller: Caller,
) -> Result<Json<TaskList>, ApiError> {
    Ok(Json(TaskList {
        tasks: list_documents(&state, &caller, DocKind::Task).await?,
    }))
}

/// A stored task (canonical JSON form, with its id).
#[utoipa::path(get, path = "/v1/tasks/{id}", tag = "tasks",
    params(("id" = String, Path, description = "Task id")),
    responses((status = 200, description = "The task", body = TaskBody),
              (status = 404, description = "Unknown id", body = Problem, content_type = "application/problem+json")))]
pub(crate) async fn get_task(
    State(state): State<AppState>,
    caller: Caller,
    ApiPath(id): ApiPath<String>,
) -> Result<Json<TaskBody>, ApiError> {
    get_document(&state, &caller, DocKind::Task, &id).await
}

/// The spec's example task (examples/demo-task.json): moments at the demo
/// leg's dofs over the demo kick.
fn demo_task() -> Value {
    serde_json::from_str(include_str!("../../examples/demo-task.json"))
        .expect("the demo task is JSON")
}

/// The demo leg (examples/demo-leg.json), the spec's example model.
fn demo_model() -> Value {
    serde_json::from_str(include_str!("../../examples/demo-leg.json"))
        .expect("the demo model is JSON")
}

/// The demo motion (examples/demo-motion.json), the spec's example motion.
fn demo_motion() -> Value {
    serde_json::from_str(include_str!("../../examples/demo-motion.json"))
        .expect("the demo motion is JSON")
}
