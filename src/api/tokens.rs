//! Token management over HTTP (administrators) and the caller's own view of
//! themselves (`/v1/me`).

use axum::Json;
use axum::extract::State;
use serde_json::Value;

use super::auth::Caller;
use super::bodies::{Limits, Me, NewToken, Token, TokenCreated, TokenList};
use super::error::{ApiError, Problem};
use super::extract::{ApiPath, Body};
use super::state::AppState;
use crate::access::Role;
use crate::model::FieldError;
use crate::store::{TokenRecord, Tokens};

/// Creates a token for `name` with `role`; returns it and its secret (which is
/// not stored and cannot be shown again).
pub async fn create_token(
    store: &dyn Tokens,
    name: &str,
    role: Role,
) -> Result<(TokenRecord, String), ApiError> {
    crate::access::validate_user_name(name)
        .map_err(|m| ApiError::Invalid(vec![FieldError::new("/name", m)]))?;
    let new = crate::access::NewToken::generate().map_err(ApiError::Internal)?;
    let record = TokenRecord {
        id: new.id,
        name: name.to_string(),
        role,
        created_at: crate::store::now_rfc3339(),
        revoked_at: None,
    };
    store.create_token(&record, &new.hash).await?;
    Ok((record, new.secret))
}

/// Who the caller is: user, role and token id (none in anonymous mode), the
/// per-user limits that apply to them, and the storage they hold.
#[utoipa::path(get, path = "/v1/me", tag = "tokens",
    responses((status = 200, description = "The caller", body = Me)))]
pub async fn me(State(state): State<AppState>, caller: Caller) -> Result<Json<Me>, ApiError> {
    let l = &state.access.limits;
    let storage = super::keep::my_storage(&state, &caller).await?;
    Ok(Json(Me {
        user: caller.user.clone(),
        role: caller.role,
        token: caller.token_id.clone(),
        anonymous: caller.token_id.is_none(),
        limits: caller.is_limited().then_some(Limits {
            active_jobs: l.active_jobs,
            directions_per_job: l.directions_per_job,
            iterations_per_job: l.iterations_per_job,
            requests_per_second: l.requests_per_second,
            burst: l.burst,
        }),
        storage,
    }))
}

/// Create a token (administrators). The secret is in the response only.
#[utoipa::path(post, path = "/v1/tokens", tag = "tokens",
    request_body(content = NewToken, content_type = "application/json"),
    responses(
        (status = 201, description = "The token with its secret in `token` (shown once)", body = TokenCreated, links(
            ("revoke" = (operation_id = "delete_token", parameters(("id" = "$response.body#/id")))))),
        (status = 400, description = "Malformed JSON", body = Problem, content_type = "application/problem+json"),
        (status = 413, description = "Body too large", body = Problem, content_type = "application/problem+json"),
        (status = 415, description = "Not JSON", body = Problem, content_type = "application/problem+json"),
        (status = 422, description = "Invalid name or role", body = Problem, content_type = "application/problem+json")))]
pub(crate) async fn post_token(
    State(state): State<AppState>,
    caller: Caller,
    body: Body,
) -> Result<(axum::http::StatusCode, Json<TokenCreated>), ApiError> {
    caller.require(Role::Admin)?;
    let v = body.json()?;
    let name = v.get("name").and_then(Value::as_str);
    let role = v.get("role").and_then(Value::as_str).and_then(Role::parse);
    let mut errors = vec![];
    match name.map(crate::access::validate_user_name) {
        None => errors.push(FieldError::new("/name", "expected a user name (string)")),
        Some(Err(m)) => errors.push(FieldError::new("/name", m)),
        Some(Ok(())) => {}
    }
    if role.is_none() {
        errors.push(FieldError::new(
            "/role",
            "expected \"read\", \"submit\" or \"admin\"",
        ));
    }
    let (Some(name), Some(role), true) = (name, role, errors.is_empty()) else {
        return Err(ApiError::Invalid(errors));
    };
    let (record, secret) = create_token(state.store.as_ref(), name, role).await?;
    state.access.token_created();
    tracing::info!(token = %record.id, user = %record.name, role = role.as_str(), "token created");
    Ok((
        axum::http::StatusCode::CREATED,
        Json(TokenCreated {
            record: Token::from(&record),
            token: secret,
        }),
    ))
}

/// List tokens (administrators): ids, users, roles; never secrets.
#[utoipa::path(get, path = "/v1/tokens", tag = "tokens",
    responses((status = 200, description = "The tokens", body = TokenList)))]
pub async fn list_tokens(
    State(state): State<AppState>,
    caller: Caller,
) -> Result<Json<TokenList>, ApiError> {
    caller.require(Role::Admin)?;
    let tokens = state.store.list_tokens().await?;
    Ok(Json(TokenList {
        tokens: tokens.iter().map(Token::from).collect(),
    }))
}

/// Revoke a token (administrators); it stops working at once.
#[utoipa::path(delete, path = "/v1/tokens/{id}", tag = "tokens",
    params(("id" = String, Path, description = "Token id (tok_...)")),
    responses((status = 200, description = "The revoked token", body = Token),
              (status = 404, description = "Unknown id", body = Problem, content_type = "application/problem+json")))]
pub(crate) async fn delete_token(
    State(state): State<AppState>,
    caller: Caller,
    ApiPath(id): ApiPath<String>,
) -> Result<Json<Token>, ApiError> {
    caller.require(Role::Admin)?;
    let unknown = || ApiError::NotFound(format!("no token with id {id:?}"));
    // No id holds a control character: such text is not sent to the database.
    if crate::model::fields::name_problem(&id).is_some() {
        return Err(unknown());
    }
    let t = state.store.revoke_token(&id).await?.ok_or_else(unknown)?;
    tracing::info!(token = %t.id, "token revoked");
    Ok(Json(Token::from(&t)))
}
