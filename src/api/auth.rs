//! Authentication and per-user request rates at the edge, and token management
//! over HTTP (administrators).
//!
//! Every `/v1` request is resolved to a [`Principal`] before any handler runs:
//! `Authorization: Bearer <token>` names a user and a role; without the header
//! the caller is the anonymous administrator, but only while the database has
//! never held a token (one person on loopback, the README's quick start). Once
//! a token exists, every `/v1` request needs one (401 otherwise). Health, the
//! OpenAPI document and the dashboard's static files stay public.

use std::sync::Mutex;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use axum::Json;
use axum::extract::{FromRequestParts, Request, State};
use axum::http::header;
use axum::http::request::Parts;
use axum::middleware::Next;
use axum::response::{IntoResponse, Response};
use serde_json::Value;

use super::bodies::{Limits, Me, NewToken, Token, TokenCreated, TokenList};
use super::error::Problem;
use super::{ApiError, ApiPath, AppState, Body};
use crate::access::{Principal, RateLimiter, Role, UserLimits, bearer, token_hash};
use crate::model::FieldError;
use crate::store::{StoreError, TokenRecord, Tokens};

/// Authentication state shared by all requests.
pub struct Access {
    pub limits: UserLimits,
    rate: RateLimiter,
    /// Latched once a token was seen in the database: from then on anonymous
    /// requests are refused without asking the database again.
    tokens_exist: AtomicBool,
    /// When the database was last asked, while no token existed (a token made by
    /// `musclefeas token create` in another process takes effect within a second).
    checked: Mutex<Option<Instant>>,
}

impl Access {
    pub fn new(limits: UserLimits) -> Access {
        Access {
            rate: RateLimiter::new(limits.requests_per_second, limits.burst),
            limits,
            tokens_exist: AtomicBool::new(false),
            checked: Mutex::new(None),
        }
    }

    async fn tokens_exist(&self, store: &dyn Tokens) -> Result<bool, StoreError> {
        if self.tokens_exist.load(Ordering::Relaxed) {
            return Ok(true);
        }
        let due = {
            let mut checked = self.checked.lock().unwrap_or_else(|p| p.into_inner());
            let due = checked.is_none_or(|t| t.elapsed() >= Duration::from_secs(1));
            if due {
                *checked = Some(Instant::now());
            }
            due
        };
        if due && store.has_tokens().await? {
            self.tokens_exist.store(true, Ordering::Relaxed);
        }
        Ok(self.tokens_exist.load(Ordering::Relaxed))
    }

    /// Marks tokens as existing (this process just created one).
    fn token_created(&self) {
        self.tokens_exist.store(true, Ordering::Relaxed);
    }
}

/// The caller of a request, as resolved by [`authenticate`].
pub struct Caller(pub Principal);

impl std::ops::Deref for Caller {
    type Target = Principal;
    fn deref(&self) -> &Principal {
        &self.0
    }
}

impl Caller {
    /// 403 unless the caller's role is at least `role`.
    pub fn require(&self, role: Role) -> Result<(), ApiError> {
        if self.role >= role {
            Ok(())
        } else {
            Err(ApiError::Forbidden(format!(
                "this needs a token with the {} role; yours has {}",
                role.as_str(),
                self.role.as_str()
            )))
        }
    }
}

impl<S: Send + Sync> FromRequestParts<S> for Caller {
    type Rejection = ApiError;

    async fn from_request_parts(parts: &mut Parts, _: &S) -> Result<Self, ApiError> {
        parts
            .extensions
            .get::<Principal>()
            .cloned()
            .map(Caller)
            .ok_or_else(|| ApiError::Internal("request reached a handler unauthenticated".into()))
    }
}

/// Middleware: resolves the caller of every `/v1` request and of `/metrics`,
/// and applies the per-user request rate (administrators are exempt).
pub async fn authenticate(State(state): State<AppState>, mut req: Request, next: Next) -> Response {
    let path = req.uri().path();
    if !path.starts_with("/v1/") && path != "/metrics" {
        return next.run(req).await;
    }
    let principal = match resolve(&state, req.headers()).await {
        Ok(p) => p,
        Err(e) => return e.into_response(),
    };
    if principal.is_limited()
        && let Err(wait) = state.access.rate.check(&principal.user, Instant::now())
    {
        return ApiError::TooManyRequests(
            format!(
                "more than {} requests per second from user {:?}",
                state.access.limits.requests_per_second, principal.user
            ),
            wait.as_secs_f64().ceil().max(1.0) as u64,
            vec![],
        )
        .into_response();
    }
    req.extensions_mut().insert(principal);
    next.run(req).await
}

async fn resolve(state: &AppState, headers: &axum::http::HeaderMap) -> Result<Principal, ApiError> {
    let Some(value) = headers.get(header::AUTHORIZATION) else {
        return if state.access.tokens_exist(state.store.as_ref()).await? {
            Err(ApiError::Unauthorized(
                "this service needs a token: send Authorization: Bearer <token>".into(),
            ))
        } else {
            Ok(Principal::anonymous())
        };
    };
    let secret = value.to_str().ok().and_then(bearer).ok_or_else(|| {
        ApiError::Unauthorized("expected an Authorization: Bearer <token> header".into())
    })?;
    let token = state
        .store
        .find_token(&token_hash(secret))
        .await?
        .ok_or_else(|| ApiError::Unauthorized("unknown or revoked token".into()))?;
    Ok(Principal {
        user: token.name,
        role: token.role,
        token_id: Some(token.id),
    })
}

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
pub async fn post_token(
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
pub async fn delete_token(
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
