//! The HTTP edge: router, shared state, middleware, OpenAPI. Handlers validate,
//! call the store and the job runner, and never solve an LP themselves.

pub mod auth;
pub mod dashboard;
pub mod error;
pub mod figures;
pub mod inputs;
pub mod jobs;
pub mod workers;

use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::Duration;

use axum::body::Bytes;
use axum::extract::rejection::BytesRejection;
use axum::extract::{DefaultBodyLimit, FromRequest, Request};
use axum::http::{HeaderName, HeaderValue, StatusCode, header};
use axum::response::IntoResponse;
use axum::routing::get;
use axum::{Json, Router};
use serde_json::Value;
use tower_http::catch_panic::CatchPanicLayer;
use tower_http::compression::CompressionLayer;
use tower_http::cors::{AllowOrigin, CorsLayer};
use tower_http::request_id::{
    MakeRequestId, PropagateRequestIdLayer, RequestId, SetRequestIdLayer,
};
use tower_http::timeout::TimeoutLayer;
use tower_http::trace::TraceLayer;
use utoipa::OpenApi;
use utoipa_axum::router::OpenApiRouter;
use utoipa_axum::routes;

pub use error::ApiError;

use crate::jobs::runner::Runner;
use crate::store::Store;

/// Limits and options of the HTTP edge.
#[derive(Debug, Clone)]
pub struct ApiConfig {
    /// Largest accepted request body (bytes).
    pub max_body_bytes: usize,
    /// Requests slower than this are answered 408.
    pub request_timeout: Duration,
    /// Most queued jobs before submissions get 429.
    pub max_queued_jobs: u64,
    /// Origins allowed by CORS (the dashboard's); empty: no CORS headers.
    pub cors_origins: Vec<String>,
    /// A worker whose last heartbeat is older than this is reported dead (the
    /// deployment's lease: after it, its work goes to others).
    pub worker_lease: Duration,
}

impl Default for ApiConfig {
    fn default() -> Self {
        ApiConfig {
            max_body_bytes: 16 * 1024 * 1024,
            request_timeout: Duration::from_secs(60),
            max_queued_jobs: 1000,
            cors_origins: vec![],
            worker_lease: Duration::from_secs(10),
        }
    }
}

/// Shared state of every handler.
#[derive(Clone)]
pub struct AppState(pub Arc<App>);

pub struct App {
    pub store: Arc<dyn Store>,
    pub runner: Arc<Runner>,
    pub config: ApiConfig,
    pub access: auth::Access,
}

impl std::ops::Deref for AppState {
    type Target = App;
    fn deref(&self) -> &App {
        &self.0
    }
}

#[derive(OpenApi)]
#[openapi(
    info(
        title = "musclefeas",
        description = "Feasibility analysis of tendon-driven limbs: force vectormaps, activation bounds, fibre velocities (Valero-Cuevas et al. 2015). Errors are application/problem+json (RFC 9457).",
        license(name = "MIT")
    ),
    components(schemas(error::Problem))
)]
struct ApiDoc;

/// The routes and their OpenAPI description, from the same `routes!` lines.
fn routes() -> (Router<AppState>, utoipa::openapi::OpenApi) {
    let (router, mut spec) = OpenApiRouter::with_openapi(ApiDoc::openapi())
        .routes(routes!(healthz))
        .routes(routes!(inputs::post_model, inputs::list_models))
        .routes(routes!(inputs::get_model))
        .routes(routes!(inputs::post_motion, inputs::list_motions))
        .routes(routes!(inputs::get_motion))
        .routes(routes!(jobs::post_job, jobs::list_jobs))
        .routes(routes!(jobs::get_job, jobs::delete_job))
        .routes(routes!(jobs::get_result))
        .routes(routes!(figures::get_figure))
        .routes(routes!(workers::list_workers))
        .routes(routes!(auth::post_token, auth::list_tokens))
        .routes(routes!(auth::delete_token))
        .routes(routes!(auth::me))
        .split_for_parts();
    document_access(&mut spec);
    (router, spec)
}

/// The access rules in the spec: an optional bearer token (required once the
/// service has tokens), and the 401, 403 and 429 answers every `/v1` route can give.
fn document_access(spec: &mut utoipa::openapi::OpenApi) {
    use utoipa::openapi::security::{
        HttpAuthScheme, HttpBuilder, SecurityRequirement, SecurityScheme,
    };
    use utoipa::openapi::{ContentBuilder, Ref, RefOr, ResponseBuilder};
    spec.components
        .get_or_insert_with(Default::default)
        .add_security_scheme(
            "bearer",
            SecurityScheme::Http(
                HttpBuilder::new()
                    .scheme(HttpAuthScheme::Bearer)
                    .description(Some(
                        "A token from `musclefeas token create` or POST /v1/tokens. Not needed while the \
                         service has never had a token (anonymous mode, one user on loopback).",
                    ))
                    .build(),
            ),
        );
    spec.security = Some(vec![
        SecurityRequirement::default(),
        SecurityRequirement::new("bearer", Vec::<String>::new()),
    ]);
    let problem = |description: &str| {
        RefOr::T(
            ResponseBuilder::new()
                .description(description)
                .content(
                    "application/problem+json",
                    ContentBuilder::new()
                        .schema(Some(Ref::from_schema_name("Problem")))
                        .build(),
                )
                .build(),
        )
    };
    for (path, item) in spec.paths.paths.iter_mut() {
        if !path.starts_with("/v1/") {
            continue;
        }
        for op in [
            &mut item.get,
            &mut item.post,
            &mut item.delete,
            &mut item.put,
            &mut item.patch,
        ]
        .into_iter()
        .flatten()
        {
            let r = &mut op.responses.responses;
            r.entry("401".into()).or_insert_with(|| {
                problem("No, an unknown or a revoked bearer token (the service has tokens); see WWW-Authenticate")
            });
            r.entry("403".into())
                .or_insert_with(|| problem("The token's role does not allow this"));
            r.entry("429".into()).or_insert_with(|| {
                problem("A per-user limit (requests per second, active jobs, job size) or the queue is full; see Retry-After")
            });
        }
    }
}

/// The OpenAPI 3.1 document of the service.
pub fn openapi() -> utoipa::openapi::OpenApi {
    routes().1
}

/// The whole application with its middleware.
pub fn router(state: AppState) -> Router {
    let (api, spec) = routes();
    let spec = Arc::new(spec);
    let config = state.config.clone();
    let cors = if config.cors_origins.is_empty() {
        CorsLayer::new()
    } else {
        let origins: Vec<HeaderValue> = config
            .cors_origins
            .iter()
            .filter_map(|o| HeaderValue::from_str(o).ok())
            .collect();
        CorsLayer::new()
            .allow_origin(AllowOrigin::list(origins))
            .allow_methods(tower_http::cors::Any)
            .allow_headers(tower_http::cors::Any)
    };
    let x_request_id = HeaderName::from_static("x-request-id");
    let app = api
        .route("/openapi.json", get(move || async move { Json(spec.as_ref().clone()) }))
        .merge(dashboard::routes())
        .fallback(|| async { ApiError::NotFound("no such route".into()) })
        .method_not_allowed_fallback(|| async { ApiError::MethodNotAllowed })
        .with_state(state.clone())
        .layer(axum::middleware::from_fn_with_state(state, auth::authenticate))
        .layer(DefaultBodyLimit::max(config.max_body_bytes))
        .layer(CompressionLayer::new())
        .layer(cors)
        .layer(TimeoutLayer::with_status_code(StatusCode::REQUEST_TIMEOUT, config.request_timeout))
        .layer(CatchPanicLayer::custom(|_| {
            ApiError::Internal("the request handler panicked".into()).into_response()
        }))
        .layer(PropagateRequestIdLayer::new(x_request_id.clone()))
        .layer(TraceLayer::new_for_http().make_span_with(|req: &Request| {
            let id = req
                .headers()
                .get("x-request-id")
                .and_then(|v| v.to_str().ok())
                .unwrap_or("-");
            tracing::info_span!("request", method = %req.method(), uri = %req.uri().path(), request_id = %id)
        }))
        .layer(SetRequestIdLayer::new(x_request_id, Counter::default()));
    security_headers(app)
}

/// Content-Security-Policy of every response: only same-origin scripts, styles,
/// images (plus `data:`/`blob:` images for figures drawn in the page), fonts and
/// fetches; no plugins, no framing, no foreign form targets or base URLs. Suits
/// a dashboard served by this service itself. Inline *style attributes* are
/// allowed (the dashboard sizes bars and colour cells with them; styles cannot
/// run code); inline scripts are not.
pub const CONTENT_SECURITY_POLICY: &str = "default-src 'none'; script-src 'self'; \
style-src 'self' 'unsafe-inline'; img-src 'self' data: blob:; font-src 'self'; connect-src 'self'; \
manifest-src 'self'; base-uri 'none'; form-action 'self'; frame-ancestors 'none'; \
object-src 'none'";

/// Security headers on every response, outermost so that errors from the
/// middleware (timeouts, panics, CORS preflights, 404s) carry them too:
/// `X-Content-Type-Options: nosniff` (no MIME sniffing of JSON or CSV into
/// HTML), `Referrer-Policy: no-referrer` (job and model ids stay out of other
/// sites' logs), `X-Frame-Options: DENY` and a restrictive CSP (no clickjacking,
/// no foreign scripts), and `Cache-Control: no-store` on everything that is not a
/// static asset (results are unpublished subject data: no browser or proxy may
/// keep a copy). A handler that sets its own `Cache-Control` keeps it.
fn security_headers(app: Router) -> Router {
    use tower_http::set_header::SetResponseHeaderLayer;
    app.layer(SetResponseHeaderLayer::if_not_present(
        header::CACHE_CONTROL,
        |res: &axum::response::Response| {
            (!is_static_asset(res)).then_some(HeaderValue::from_static("no-store"))
        },
    ))
    .layer(SetResponseHeaderLayer::overriding(
        header::CONTENT_SECURITY_POLICY,
        HeaderValue::from_static(CONTENT_SECURITY_POLICY),
    ))
    .layer(SetResponseHeaderLayer::overriding(
        header::X_FRAME_OPTIONS,
        HeaderValue::from_static("DENY"),
    ))
    .layer(SetResponseHeaderLayer::overriding(
        header::REFERRER_POLICY,
        HeaderValue::from_static("no-referrer"),
    ))
    .layer(SetResponseHeaderLayer::overriding(
        header::X_CONTENT_TYPE_OPTIONS,
        HeaderValue::from_static("nosniff"),
    ))
}

/// A page, style sheet, script, image or font: content that browsers may cache.
fn is_static_asset(res: &axum::response::Response) -> bool {
    let ct = res
        .headers()
        .get(header::CONTENT_TYPE)
        .and_then(|v| v.to_str().ok())
        .unwrap_or("")
        .to_ascii_lowercase();
    [
        "text/html",
        "text/css",
        "text/javascript",
        "application/javascript",
        "image/",
        "font/",
        "application/wasm",
    ]
    .iter()
    .any(|p| ct.starts_with(p))
}

/// Request ids: process-unique, monotonically increasing.
#[derive(Clone, Default)]
struct Counter(Arc<AtomicU64>);

impl MakeRequestId for Counter {
    fn make_request_id<B>(&mut self, _: &axum::http::Request<B>) -> Option<RequestId> {
        let n = self.0.fetch_add(1, Ordering::Relaxed);
        HeaderValue::from_str(&format!("r{n:08x}"))
            .ok()
            .map(RequestId::new)
    }
}

/// Service health.
#[utoipa::path(get, path = "/healthz", tag = "health",
    responses((status = 200, description = "The database is open", body = Value, example = json!({"status": "ok"}))))]
async fn healthz(state: axum::extract::State<AppState>) -> Result<Json<Value>, ApiError> {
    state
        .store
        .count_jobs(crate::store::JobStatus::Queued)
        .await?;
    Ok(Json(serde_json::json!({"status": "ok"})))
}

/// Query parameters, with a malformed query string (`?limit=-1`) answered 422
/// problem+json naming the query like every other invalid field, rather than
/// axum's plain-text 400.
pub struct ApiQuery<T>(pub T);

impl<T: serde::de::DeserializeOwned, S: Send + Sync> axum::extract::FromRequestParts<S>
    for ApiQuery<T>
{
    type Rejection = ApiError;

    async fn from_request_parts(
        parts: &mut axum::http::request::Parts,
        state: &S,
    ) -> Result<Self, ApiError> {
        match axum::extract::Query::<T>::from_request_parts(parts, state).await {
            Ok(axum::extract::Query(q)) => Ok(ApiQuery(q)),
            Err(e) => Err(ApiError::Invalid(vec![crate::model::FieldError::new(
                "?",
                e.body_text(),
            )])),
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
        Ok(Body {
            bytes,
            content_type,
        })
    }
}

impl Body {
    /// Requires `application/json` (or `+json`).
    pub fn require_json(&self) -> Result<(), ApiError> {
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
