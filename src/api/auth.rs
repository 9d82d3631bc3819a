//! Authentication and per-user request rates at the edge (token management
//! over HTTP is `tokens`).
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

use std::sync::Arc;

use axum::extract::{FromRequestParts, Request, State};
use axum::http::header;
use axum::http::request::Parts;
use axum::middleware::Next;
use axum::response::{IntoResponse, Response};

use super::error::ApiError;
use crate::access::{Principal, RateLimiter, Role, UserLimits, bearer, token_hash};
use crate::store::{Store, StoreError, Tokens};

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
    pub(crate) fn token_created(&self) {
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
    pub(crate) fn require(&self, role: Role) -> Result<(), ApiError> {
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

/// What [`authenticate`] consults: the tokens and the authentication state.
#[derive(Clone)]
pub struct Authenticator {
    pub store: Arc<dyn Store>,
    pub access: Arc<Access>,
}

/// Middleware: resolves the caller of every `/v1` request and of `/metrics`,
/// and applies the per-user request rate (administrators are exempt).
pub async fn authenticate(
    State(state): State<Authenticator>,
    mut req: Request,
    next: Next,
) -> Response {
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

async fn resolve(
    state: &Authenticator,
    headers: &axum::http::HeaderMap,
) -> Result<Principal, ApiError> {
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
