//! RFC 9457 problem details: every error leaves the service through `ApiError`.
//!
//! An internal error (a database failure, a panic, corrupt stored data) is
//! logged with its detail in the request's span, which carries the request id;
//! the client gets a generic 500 naming only that id (`request_id`, also the
//! `X-Request-Id` header), so database text never leaves the service.

use axum::http::{HeaderValue, StatusCode, header};
use axum::response::{IntoResponse, Response};
use serde::Serialize;

use crate::jobs::error::PrepareError;
use crate::jobs::inputs::StoreFailure;
use crate::model::fields::{FieldError, Invalid, Malformed};
use crate::result::error::RenderError;
use crate::store::StoreError;

/// An error response.
#[derive(Debug, thiserror::Error)]
pub enum ApiError {
    /// 422: the request was well-formed JSON but fields are invalid.
    #[error("invalid request")]
    Invalid(Vec<FieldError>),
    /// 400: the body could not be parsed at all.
    #[error("{0}")]
    BadRequest(String, Vec<FieldError>),
    #[error("{0}")]
    NotFound(String),
    #[error("{0}")]
    Conflict(String),
    #[error("request body larger than {0} bytes")]
    PayloadTooLarge(usize),
    /// 413: the caller holds their storage quota (`--max-user-bytes`).
    #[error("{0}")]
    OverQuota(String),
    #[error("{0}")]
    UnsupportedMediaType(String),
    /// 429 with Retry-After seconds, and the request fields over a limit, if any.
    #[error("{0}")]
    TooManyRequests(String, u64, Vec<FieldError>),
    /// 401: no, a malformed, an unknown or a revoked bearer token.
    #[error("{0}")]
    Unauthorized(String),
    /// 403: the token's role does not allow this.
    #[error("{0}")]
    Forbidden(String),
    #[error("method not allowed")]
    MethodNotAllowed,
    /// 408: no answer within the request timeout.
    #[error("no answer within {} s; the request was abandoned", .0.as_secs_f64())]
    Timeout(std::time::Duration),
    /// 503 with Retry-After seconds: the database is unreachable or restarting
    /// (a store failure that passes); the detail is logged, never sent.
    #[error("{0}")]
    Unavailable(String, u64),
    /// 500: the detail is logged, never sent.
    #[error("{0}")]
    Internal(String),
}

/// Retry-After of a 503 while the database is unreachable: about the time
/// PostgreSQL takes to restart.
pub(crate) const UNAVAILABLE_RETRY_S: u64 = 5;

/// The detail a client gets while the database is unreachable.
const UNAVAILABLE_DETAIL: &str =
    "the database is unreachable, restarting or not yet migrated; retry after Retry-After seconds";

/// The detail a client gets for any internal error.
const INTERNAL_DETAIL: &str =
    "internal error; it was logged: quote the request_id when reporting it";

/// The problem+json body.
#[derive(Debug, Serialize, utoipa::ToSchema)]
pub struct Problem {
    /// A URI reference naming the problem type.
    #[serde(rename = "type")]
    pub kind: String,
    pub title: String,
    pub status: u16,
    pub detail: String,
    /// For validation errors: each offending field.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub errors: Vec<FieldError>,
    /// For internal errors: the request's id (as in `X-Request-Id`), under which
    /// the detail was logged.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub request_id: Option<String>,
}

impl ApiError {
    pub fn status(&self) -> StatusCode {
        match self {
            ApiError::Invalid(_) => StatusCode::UNPROCESSABLE_ENTITY,
            ApiError::BadRequest(..) => StatusCode::BAD_REQUEST,
            ApiError::NotFound(_) => StatusCode::NOT_FOUND,
            ApiError::Conflict(_) => StatusCode::CONFLICT,
            ApiError::PayloadTooLarge(_) | ApiError::OverQuota(_) => StatusCode::PAYLOAD_TOO_LARGE,
            ApiError::UnsupportedMediaType(_) => StatusCode::UNSUPPORTED_MEDIA_TYPE,
            ApiError::TooManyRequests(..) => StatusCode::TOO_MANY_REQUESTS,
            ApiError::Unauthorized(_) => StatusCode::UNAUTHORIZED,
            ApiError::Forbidden(_) => StatusCode::FORBIDDEN,
            ApiError::MethodNotAllowed => StatusCode::METHOD_NOT_ALLOWED,
            ApiError::Timeout(_) => StatusCode::REQUEST_TIMEOUT,
            ApiError::Unavailable(..) => StatusCode::SERVICE_UNAVAILABLE,
            ApiError::Internal(_) => StatusCode::INTERNAL_SERVER_ERROR,
        }
    }

    fn slug(&self) -> &'static str {
        match self {
            ApiError::Invalid(_) => "validation",
            ApiError::BadRequest(..) => "malformed-request",
            ApiError::NotFound(_) => "not-found",
            ApiError::Conflict(_) => "conflict",
            ApiError::PayloadTooLarge(_) => "payload-too-large",
            ApiError::OverQuota(_) => "storage-quota",
            ApiError::UnsupportedMediaType(_) => "unsupported-media-type",
            ApiError::TooManyRequests(..) => "too-many-requests",
            ApiError::Unauthorized(_) => "unauthorized",
            ApiError::Forbidden(_) => "forbidden",
            ApiError::MethodNotAllowed => "method-not-allowed",
            ApiError::Timeout(_) => "timeout",
            ApiError::Unavailable(..) => "unavailable",
            ApiError::Internal(_) => "internal",
        }
    }

    pub fn problem(&self) -> Problem {
        let status = self.status();
        let (detail, errors) = match self {
            ApiError::Invalid(errors) => (
                match errors.as_slice() {
                    [one] => format!(
                        "{}: {}",
                        if one.path.is_empty() {
                            "body"
                        } else {
                            &one.path
                        },
                        one.message
                    ),
                    many => format!("{} fields are invalid; see errors", many.len()),
                },
                errors.clone(),
            ),
            ApiError::BadRequest(d, errors) | ApiError::TooManyRequests(d, _, errors) => {
                (d.clone(), errors.clone())
            }
            ApiError::Internal(_) => (INTERNAL_DETAIL.to_string(), vec![]),
            ApiError::Unavailable(..) => (UNAVAILABLE_DETAIL.to_string(), vec![]),
            other => (other.to_string(), vec![]),
        };
        Problem {
            kind: format!("/problems/{}", self.slug()),
            title: status.canonical_reason().unwrap_or("Error").to_string(),
            status: status.as_u16(),
            detail,
            errors,
            request_id: None,
        }
    }
}

/// Marks a response as an internal error's, for `stamp_request_id`.
#[derive(Debug, Clone, Copy)]
struct InternalMarker;

/// Middleware (inside the layer that sets `X-Request-Id`): puts the request id
/// into the body of every internal error's response.
pub(crate) async fn stamp_request_id(
    req: axum::extract::Request,
    next: axum::middleware::Next,
) -> Response {
    let id = req
        .headers()
        .get("x-request-id")
        .and_then(|v| v.to_str().ok())
        .map(String::from);
    let resp = next.run(req).await;
    if resp.extensions().get::<InternalMarker>().is_none() {
        return resp;
    }
    let mut problem = ApiError::Internal(String::new()).problem();
    problem.request_id = id;
    let (mut parts, _) = resp.into_parts();
    let body = serde_json::to_vec(&problem).expect("a problem serialises");
    parts.headers.remove(header::CONTENT_LENGTH);
    Response::from_parts(parts, axum::body::Body::from(body))
}

/// The answer to a panic in a handler: the payload is logged (in the request's
/// span), the client gets the generic internal error.
pub(crate) fn panic_response(payload: Box<dyn std::any::Any + Send + 'static>) -> Response {
    let message = payload
        .downcast_ref::<&str>()
        .map(|s| s.to_string())
        .or_else(|| payload.downcast_ref::<String>().cloned())
        .unwrap_or_else(|| "a panic with a non-text payload".into());
    ApiError::Internal(format!("handler panicked: {message}")).into_response()
}

impl IntoResponse for ApiError {
    fn into_response(self) -> Response {
        match &self {
            ApiError::Internal(e) => tracing::error!(error = %e, "internal error"),
            ApiError::Unavailable(e, _) => tracing::warn!(error = %e, "database unavailable"),
            _ => {}
        }
        let mut resp = (self.status(), axum::Json(self.problem())).into_response();
        resp.headers_mut().insert(
            header::CONTENT_TYPE,
            HeaderValue::from_static("application/problem+json"),
        );
        match self {
            ApiError::TooManyRequests(_, secs, _) | ApiError::Unavailable(_, secs) => {
                resp.headers_mut()
                    .insert(header::RETRY_AFTER, HeaderValue::from(secs));
            }
            ApiError::Unauthorized(_) => {
                resp.headers_mut().insert(
                    header::WWW_AUTHENTICATE,
                    HeaderValue::from_static("Bearer realm=\"musclefeas\""),
                );
            }
            ApiError::Internal(_) => {
                resp.extensions_mut().insert(InternalMarker);
            }
            _ => {}
        }
        resp
    }
}

impl From<Invalid> for ApiError {
    fn from(e: Invalid) -> Self {
        ApiError::Invalid(e.0)
    }
}

/// Text that is not JSON: 400, the syntax error at the document root.
impl From<Malformed> for ApiError {
    fn from(e: Malformed) -> Self {
        ApiError::BadRequest(e.0.clone(), vec![FieldError::new("", e.0)])
    }
}

/// A store failure that passes (the database unreachable or restarting) is a
/// 503 with Retry-After; any other is internal.
impl From<StoreError> for ApiError {
    fn from(e: StoreError) -> Self {
        StoreFailure::of(&e).into()
    }
}

impl From<StoreFailure> for ApiError {
    fn from(f: StoreFailure) -> Self {
        if f.transient {
            ApiError::Unavailable(f.message, UNAVAILABLE_RETRY_S)
        } else {
            ApiError::Internal(f.message)
        }
    }
}

impl From<PrepareError> for ApiError {
    fn from(e: PrepareError) -> Self {
        match e {
            PrepareError::Invalid(i) => i.into(),
            PrepareError::Store(f) => f.into(),
        }
    }
}

impl From<RenderError> for ApiError {
    fn from(e: RenderError) -> Self {
        match e {
            RenderError::Invalid(i) => i.into(),
            RenderError::Codec(c) => ApiError::Internal(c.to_string()),
            RenderError::Io(e) => ApiError::Internal(e.to_string()),
        }
    }
}

/// The layers that answer a panic or an internal error with the generic 500
/// naming the request id; `router` must already sit inside the layer that sets
/// `X-Request-Id` once this is applied.
pub(crate) fn catch_internal(router: axum::Router) -> axum::Router {
    router
        .layer(tower_http::catch_panic::CatchPanicLayer::custom(
            panic_response,
        ))
        .layer(axum::middleware::from_fn(stamp_request_id))
}

#[cfg(test)]
mod tests {
    use super::*;
    use axum::routing::get;
    use tower::ServiceExt;

    /// A router with a panicking route and a failing one, under `catch_internal`
    /// (the requests carry their `X-Request-Id`, as the outer layer sets it).
    fn app() -> axum::Router {
        let app = axum::Router::new()
            .route(
                "/panic",
                get(|| async {
                    if true {
                        panic!("secret panic text");
                    }
                }),
            )
            .route(
                "/internal",
                get(|| async { ApiError::Internal("no such table: jobs".into()) }),
            );
        catch_internal(app)
    }

    async fn body(path: &str) -> (StatusCode, String, serde_json::Value) {
        let res = app()
            .oneshot(
                axum::http::Request::get(path)
                    .header("x-request-id", "r-test-1")
                    .body(axum::body::Body::empty())
                    .unwrap(),
            )
            .await
            .unwrap();
        let status = res.status();
        let ct = res.headers()[header::CONTENT_TYPE]
            .to_str()
            .unwrap()
            .to_string();
        let bytes = axum::body::to_bytes(res.into_body(), 1 << 20)
            .await
            .unwrap();
        (status, ct, serde_json::from_slice(&bytes).unwrap())
    }

    #[tokio::test]
    async fn panics_and_internal_errors_answer_a_generic_problem_with_the_request_id() {
        for path in ["/panic", "/internal"] {
            let (status, ct, p) = body(path).await;
            assert_eq!(status, StatusCode::INTERNAL_SERVER_ERROR, "{path}");
            assert_eq!(ct, "application/problem+json", "{path}");
            assert_eq!(p["request_id"], "r-test-1", "{path}: {p}");
            assert_eq!(p["detail"], INTERNAL_DETAIL, "{path}");
            assert_eq!(p["type"], "/problems/internal");
            let text = p.to_string();
            assert!(
                !text.contains("secret") && !text.contains("no such table"),
                "{text}"
            );
        }
    }

    #[test]
    fn malformed_json_is_400_and_invalid_fields_422_by_type() {
        let malformed = crate::model::fields::parse_json(b"{\"a\": ").unwrap_err();
        assert_eq!(ApiError::from(malformed).status(), StatusCode::BAD_REQUEST);
        // The same text as a field error stays a 422: the type decides.
        let invalid = Invalid::one("", "malformed JSON at line 1 column 7");
        assert_eq!(
            ApiError::from(invalid).status(),
            StatusCode::UNPROCESSABLE_ENTITY
        );
    }
}
