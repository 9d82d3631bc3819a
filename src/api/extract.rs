//! Request extractors whose every rejection is problem+json naming what was
//! wrong: query parameters as `?name`, path segments as `{name}`, the body as a
//! whole. axum's own extractors answer plain text ("duplicate field `width`").

use axum::body::Bytes;
use axum::extract::path::ErrorKind;
use axum::extract::rejection::{BytesRejection, PathRejection};
use axum::extract::{FromRequest, FromRequestParts, Request};
use axum::http::request::Parts;
use axum::http::{StatusCode, header};
use serde::de::DeserializeOwned;
use serde_json::Value;

use super::error::ApiError;
use super::state::AppState;
use crate::model::FieldError;

/// Query parameters. A malformed query string is a 422 naming the parameter:
/// `?limit=-1` names `?limit`, `?width=1&width=2` names `?width`.
pub(crate) struct ApiQuery<T>(pub T);

impl<T: DeserializeOwned, S: Send + Sync> FromRequestParts<S> for ApiQuery<T> {
    type Rejection = ApiError;

    async fn from_request_parts(parts: &mut Parts, _: &S) -> Result<Self, ApiError> {
        let query = parts.uri.query().unwrap_or("");
        let de = serde_urlencoded::Deserializer::new(form_urlencoded::parse(query.as_bytes()));
        serde_path_to_error::deserialize(de)
            .map(ApiQuery)
            .map_err(|e| {
                let message = e.inner().to_string();
                let name = first_key(e.path()).or_else(|| quoted_name(&message));
                ApiError::Invalid(vec![FieldError::new(
                    format!("?{}", name.unwrap_or_default()),
                    message,
                )])
            })
    }
}

/// The parameter an error is about: the outermost key of its path.
fn first_key(path: &serde_path_to_error::Path) -> Option<String> {
    path.iter().find_map(|s| match s {
        serde_path_to_error::Segment::Map { key } => Some(key.clone()),
        _ => None,
    })
}

/// The field serde names in "duplicate field `x`", "missing field `x`" or
/// "unknown field `x`, expected ..." (errors raised before any value is read,
/// so their path is empty).
fn quoted_name(message: &str) -> Option<String> {
    let (_, rest) = message.split_once('`')?;
    let (name, _) = rest.split_once('`')?;
    Some(name.to_string())
}

/// Path segments. A segment that does not decode (e.g. `%FF`, not UTF-8) is a
/// 422 naming it as `{name}`.
pub(crate) struct ApiPath<T>(pub T);

impl<T: DeserializeOwned + Send, S: Send + Sync> FromRequestParts<S> for ApiPath<T> {
    type Rejection = ApiError;

    async fn from_request_parts(parts: &mut Parts, state: &S) -> Result<Self, ApiError> {
        match axum::extract::Path::<T>::from_request_parts(parts, state).await {
            Ok(axum::extract::Path(v)) => Ok(ApiPath(v)),
            Err(PathRejection::FailedToDeserializePathParams(e)) => {
                let kind = e.into_kind();
                let key = match &kind {
                    ErrorKind::ParseErrorAtKey { key, .. }
                    | ErrorKind::InvalidUtf8InPathParam { key }
                    | ErrorKind::DeserializeError { key, .. } => key.clone(),
                    _ => String::new(),
                };
                Err(ApiError::Invalid(vec![FieldError::new(
                    format!("{{{key}}}"),
                    kind.to_string(),
                )]))
            }
            Err(other) => Err(ApiError::Internal(other.body_text())),
        }
    }
}

/// A request body: JSON (or, where a handler allows, text), read within the body
/// limit, with problem+json for every way it can be wrong.
pub struct Body {
    pub bytes: Bytes,
    pub content_type: String,
}

impl FromRequest<AppState> for Body {
    type Rejection = ApiError;

    async fn from_request(req: Request, state: &AppState) -> Result<Self, ApiError> {
        let content_type = req
            .headers()
            .get(header::CONTENT_TYPE)
            .and_then(|v| v.to_str().ok())
            .unwrap_or("")
            .split(';')
            .next()
            .unwrap_or("")
            .trim()
            .to_ascii_lowercase();
        // The DefaultBodyLimit layer enforces the limit; this names it in the error.
        let limit = state.config.max_body_bytes;
        let bytes = Bytes::from_request(req, state)
            .await
            .map_err(|e: BytesRejection| {
                if e.status() == StatusCode::PAYLOAD_TOO_LARGE {
                    ApiError::PayloadTooLarge(limit)
                } else {
                    ApiError::BadRequest(format!("could not read the body: {e}"), vec![])
                }
            })?;
        // Every route with a body needs one.
        if bytes.is_empty() {
            return Err(ApiError::BadRequest(
                "the request body is empty".into(),
                vec![],
            ));
        }
        Ok(Body {
            bytes,
            content_type,
        })
    }
}

impl Body {
    /// Requires `application/json` (or `+json`).
    pub(crate) fn require_json(&self) -> Result<(), ApiError> {
        if self.content_type == "application/json" || self.content_type.ends_with("+json") {
            Ok(())
        } else {
            Err(ApiError::UnsupportedMediaType(format!(
                "expected Content-Type application/json, found {:?}",
                self.content_type
            )))
        }
    }

    /// The body as JSON.
    pub fn json(&self) -> Result<Value, ApiError> {
        self.require_json()?;
        Ok(crate::model::fields::parse_json(&self.bytes)?)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quoted_names_are_taken_from_serde_messages() {
        assert_eq!(
            quoted_name("duplicate field `width`").as_deref(),
            Some("width")
        );
        assert_eq!(
            quoted_name("unknown field `x`, expected `a` or `b`").as_deref(),
            Some("x")
        );
        assert_eq!(quoted_name("invalid digit found in string"), None);
    }
}
