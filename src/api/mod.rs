//! The HTTP edge: router, shared state, middleware, OpenAPI. Handlers validate,
//! call the store and the job runner, and never solve an LP themselves.

pub mod auth;
pub mod bodies;
pub mod dashboard;
pub mod error;
pub(crate) mod extract;
pub mod figures;
pub mod guard;
pub mod health;
pub mod inputs;
pub mod jobs;
pub mod keep;
pub mod kinds;
pub(crate) mod lookup;
pub mod metrics;
pub mod reads;
pub mod results;
pub mod state;
pub mod submissions;
pub mod tokens;
pub mod workers;

use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::Duration;

use axum::extract::{DefaultBodyLimit, Request};
use axum::http::{HeaderName, HeaderValue, header};
use axum::response::IntoResponse;
use axum::routing::get;
use axum::{Json, Router};
use tower_http::compression::{CompressionLayer, CompressionLevel};
use tower_http::cors::{AllowOrigin, CorsLayer};
use tower_http::request_id::{
    MakeRequestId, PropagateRequestIdLayer, RequestId, SetRequestIdLayer,
};
use tower_http::trace::TraceLayer;
use utoipa::OpenApi;
use utoipa_axum::router::OpenApiRouter;
use utoipa_axum::routes;

pub use error::ApiError;
pub use guard::HostPolicy;
pub use state::{ApiConfig, App, AppState};

#[derive(OpenApi)]
#[openapi(
    info(
        title = "musclefeas",
        description = "Feasibility analysis of tendon-driven limbs: force vectormaps, activation bounds, fibre velocities (Valero-Cuevas et al. 2015). Errors are application/problem+json (RFC 9457).",
        license(name = "MIT")
    ),
    components(schemas(error::Problem, results::JobResult))
)]
struct ApiDoc;

/// The routes and their OpenAPI description, from the same `routes!` lines.
fn routes() -> (Router<AppState>, utoipa::openapi::OpenApi) {
    let (router, mut spec) = OpenApiRouter::with_openapi(ApiDoc::openapi())
        .routes(routes!(health::healthz))
        .routes(routes!(health::readyz))
        .routes(routes!(inputs::post_model, inputs::list_models))
        .routes(routes!(inputs::get_model, keep::delete_model))
        .routes(routes!(inputs::post_motion, inputs::list_motions))
        .routes(routes!(inputs::get_motion, keep::delete_motion))
        .routes(routes!(inputs::post_task, inputs::list_tasks))
        .routes(routes!(inputs::get_task, keep::delete_task))
        .routes(routes!(keep::list_usage))
        .routes(routes!(kinds::list_kinds))
        .routes(routes!(jobs::post_job, jobs::list_jobs))
        .routes(routes!(jobs::get_job, jobs::delete_job))
        .routes(routes!(jobs::get_result))
        .routes(routes!(figures::get_figure))
        .routes(routes!(workers::list_workers))
        .routes(routes!(metrics::metrics))
        .routes(routes!(tokens::post_token, tokens::list_tokens))
        .routes(routes!(tokens::delete_token))
        .routes(routes!(tokens::me))
        .split_for_parts();
    document_access(&mut spec);
    kinds::document_kinds(&mut spec);
    (router, spec)
}

/// The access rules in the spec: an optional bearer token (required once the
/// service has tokens), and the 401, 403, 429 and 503 answers every `/v1` route can give.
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
            r.entry("503".into()).or_insert_with(|| {
                problem(
                    "The database is unreachable, restarting or not yet migrated; see Retry-After",
                )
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
    let app = error::catch_internal(
        api.route("/openapi.json", get(move || async move { Json(spec.as_ref().clone()) }))
        .merge(dashboard::routes())
        .fallback(|| async { ApiError::NotFound("no such route".into()) })
        .method_not_allowed_fallback(|| async { ApiError::MethodNotAllowed })
        .with_state(state.clone())
        .layer(axum::middleware::from_fn_with_state(
            auth::Authenticator { store: state.store.clone(), access: state.access.clone() },
            auth::authenticate,
        ))
        .layer(DefaultBodyLimit::max(config.max_body_bytes))
        // Fastest levels (gzip 1, brotli 0, zstd 1): compressing the paper
        // sweep's 38 MB costs less than computing it (benches/results.rs).
        .layer(CompressionLayer::new().quality(CompressionLevel::Fastest))
        .layer(cors)
        .layer(axum::middleware::from_fn_with_state(
            Arc::new(guard::Guard { hosts: config.allowed_hosts.clone(), cors_origins: config.cors_origins.clone() }),
            guard::guard,
        ))
        .layer(axum::middleware::from_fn_with_state(config.request_timeout, deadline))
        .layer(axum::middleware::from_fn(count_request)),
    )
    .layer(PropagateRequestIdLayer::new(x_request_id.clone()))
        .layer(
            TraceLayer::new_for_http()
                .make_span_with(|req: &Request| {
                    let id = req
                        .headers()
                        .get("x-request-id")
                        .and_then(|v| v.to_str().ok())
                        .unwrap_or("-");
                    tracing::info_span!("request", method = %req.method(), uri = %req.uri().path(), request_id = %id)
                })
                .on_request(())
                .on_response(log_response)
                .on_failure(()),
        )
        .layer(SetRequestIdLayer::new(x_request_id, Counter::default()))
        .layer(axum::middleware::map_request(drop_foreign_request_id));
    security_headers(app)
}

/// Content-Security-Policy of every response: only same-origin scripts, styles,
/// images (plus `data:`/`blob:` images for figures drawn in the page), fonts and
/// fetches; no plugins, no framing, no foreign form targets or base URLs. Suits
/// a dashboard served by this service itself. Inline *style attributes* are
/// allowed (the dashboard sizes bars and colour cells with them; styles cannot
/// run code); inline scripts are not.
pub(crate) const CONTENT_SECURITY_POLICY: &str = "default-src 'none'; script-src 'self'; \
style-src 'self' 'unsafe-inline'; img-src 'self' data: blob:; font-src 'self'; connect-src 'self'; \
manifest-src 'self'; base-uri 'none'; form-action 'self'; frame-ancestors 'none'; \
object-src 'none'";

/// Security headers on every response, outermost so that errors from the
/// middleware (timeouts, panics, CORS preflights, 404s) carry them too:
/// `X-Content-Type-Options: nosniff` (no MIME sniffing of JSON or CSV into
/// HTML), `Referrer-Policy: no-referrer` (job and model ids stay out of other
/// sites' logs), `X-Frame-Options: DENY` and a restrictive CSP (no clickjacking,
/// no foreign scripts), and `Cache-Control: no-store` unless a handler set its
/// own (the dashboard's files: `no-cache`). Results and figures are unpublished
/// subject data, possibly fetched with a bearer token: no browser or shared
/// cache may keep a copy.
fn security_headers(app: Router) -> Router {
    use tower_http::set_header::SetResponseHeaderLayer;
    app.layer(SetResponseHeaderLayer::if_not_present(
        header::CACHE_CONTROL,
        HeaderValue::from_static("no-store"),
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

/// One log line per request, in its span (method, path, request id): status and
/// time to the response head. Never headers, tokens, query strings or bodies.
/// Server errors log at `error`, everything else at `info`.
fn log_response(res: &axum::response::Response, latency: Duration, _: &tracing::Span) {
    let status = res.status().as_u16();
    let ms = latency.as_secs_f64() * 1e3;
    if res.status().is_server_error() {
        tracing::error!(status, ms, "request");
    } else {
        tracing::info!(status, ms, "request");
    }
}

/// Middleware: counts each request by method, matched route (`/v1/jobs/{id}`,
/// never the raw URL; `unmatched` for the 404 fallback) and status, with its
/// time to the response head (`telemetry::request`).
async fn count_request(req: Request, next: axum::middleware::Next) -> axum::response::Response {
    let route = req
        .extensions()
        .get::<axum::extract::MatchedPath>()
        .map_or("unmatched", |p| p.as_str())
        .to_string();
    let method = req.method().clone();
    let t = std::time::Instant::now();
    let res = next.run(req).await;
    crate::telemetry::request(method.as_str(), &route, res.status().as_u16(), t.elapsed());
    res
}

/// Middleware: a request still unanswered after `limit` gets 408 problem+json
/// (its handler is dropped).
async fn deadline(
    axum::extract::State(limit): axum::extract::State<Duration>,
    req: Request,
    next: axum::middleware::Next,
) -> axum::response::Response {
    match tokio::time::timeout(limit, next.run(req)).await {
        Ok(res) => res,
        Err(_) => ApiError::Timeout(limit).into_response(),
    }
}

/// Whether a client's `X-Request-Id` is kept: 1 to 64 of `[A-Za-z0-9._-]`.
/// Anything else (spaces, line breaks, quotes: text that could forge or garble
/// a log line) is replaced by one of ours.
pub(crate) fn acceptable_request_id(id: &[u8]) -> bool {
    (1..=64).contains(&id.len())
        && id
            .iter()
            .all(|b| b.is_ascii_alphanumeric() || matches!(b, b'.' | b'_' | b'-'))
}

/// Removes an unacceptable `X-Request-Id` (all of them, when repeated) so that
/// `SetRequestIdLayer` gives the request one of ours.
async fn drop_foreign_request_id(mut req: Request) -> Request {
    let headers = req.headers_mut();
    let values: Vec<_> = headers.get_all("x-request-id").iter().collect();
    if values.len() > 1 || values.iter().any(|v| !acceptable_request_id(v.as_bytes())) {
        headers.remove("x-request-id");
    }
    req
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
