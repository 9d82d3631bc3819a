//! RFC 9457 problem details: every error leaves the service through `ApiError`.

use axum::http::{HeaderValue, StatusCode, header};
use axum::response::{IntoResponse, Response};
use serde::Serialize;

use crate::jobs::render::RenderError;
use crate::model::fields::{FieldError, Invalid};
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
    #[error("{0}")]
    Internal(String),
}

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
}

impl ApiError {
    pub fn status(&self) -> StatusCode {
        match self {
            ApiError::Invalid(_) => StatusCode::UNPROCESSABLE_ENTITY,
            ApiError::BadRequest(..) => StatusCode::BAD_REQUEST,
            ApiError::NotFound(_) => StatusCode::NOT_FOUND,
            ApiError::Conflict(_) => StatusCode::CONFLICT,
            ApiError::PayloadTooLarge(_) => StatusCode::PAYLOAD_TOO_LARGE,
            ApiError::UnsupportedMediaType(_) => StatusCode::UNSUPPORTED_MEDIA_TYPE,
            ApiError::TooManyRequests(..) => StatusCode::TOO_MANY_REQUESTS,
            ApiError::Unauthorized(_) => StatusCode::UNAUTHORIZED,
            ApiError::Forbidden(_) => StatusCode::FORBIDDEN,
            ApiError::MethodNotAllowed => StatusCode::METHOD_NOT_ALLOWED,
            ApiError::Timeout(_) => StatusCode::REQUEST_TIMEOUT,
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
            ApiError::UnsupportedMediaType(_) => "unsupported-media-type",
            ApiError::TooManyRequests(..) => "too-many-requests",
            ApiError::Unauthorized(_) => "unauthorized",
            ApiError::Forbidden(_) => "forbidden",
            ApiError::MethodNotAllowed => "method-not-allowed",
            ApiError::Timeout(_) => "timeout",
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
            other => (other.to_string(), vec![]),
        };
        Problem {
            kind: format!("/problems/{}", self.slug()),
            title: status.canonical_reason().unwrap_or("Error").to_string(),
            status: status.as_u16(),
            detail,
            errors,
        }
    }
}

impl IntoResponse for ApiError {
    fn into_response(self) -> Response {
        if let ApiError::Internal(e) = &self {
            tracing::error!(error = %e, "internal error");
        }
        let mut resp = (self.status(), axum::Json(self.problem())).into_response();
        resp.headers_mut().insert(
            header::CONTENT_TYPE,
            HeaderValue::from_static("application/problem+json"),
        );
        match self {
            ApiError::TooManyRequests(_, secs, _) => {
                resp.headers_mut()
                    .insert(header::RETRY_AFTER, HeaderValue::from(secs));
            }
            ApiError::Unauthorized(_) => {
                resp.headers_mut().insert(
                    header::WWW_AUTHENTICATE,
                    HeaderValue::from_static("Bearer realm=\"musclefeas\""),
                );
            }
            _ => {}
        }
        resp
    }
}

impl From<Invalid> for ApiError {
    fn from(e: Invalid) -> Self {
        // A document that is not JSON at all is a 400; anything else a 422.
        if e.0.len() == 1 && e.0[0].path.is_empty() && e.0[0].message.starts_with("malformed JSON")
        {
            ApiError::BadRequest(e.0[0].message.clone(), e.0)
        } else {
            ApiError::Invalid(e.0)
        }
    }
}

impl From<StoreError> for ApiError {
    fn from(e: StoreError) -> Self {
        ApiError::Internal(e.to_string())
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
