//! The lab dashboard: static files compiled into the binary (nothing is fetched
//! from elsewhere at run time), served at `/` and `/assets/{file}` with their
//! content types and ETags, so browsers revalidate cheaply after an upgrade.
//!
//! For dashboard development only, `MUSCLEFEAS_DASHBOARD_DIR=assets/dashboard`
//! serves the same files (only the names in the table) from that folder, read
//! per request, so edits show on reload without a rebuild. Unset (the default
//! and the tested path), the embedded copies are served.

use std::sync::OnceLock;

use super::extract::ApiPath;
use axum::Router;
use axum::body::Bytes;
use axum::http::{HeaderMap, HeaderValue, StatusCode, header};
use axum::response::{IntoResponse, Response};
use axum::routing::get;
use sha2::{Digest, Sha256};

use super::error::ApiError;
use super::state::AppState;

/// One embedded file.
struct Asset {
    name: &'static str,
    content_type: &'static str,
    body: &'static [u8],
}

macro_rules! asset {
    ($name:literal, $ct:expr) => {
        Asset {
            name: $name,
            content_type: $ct,
            body: include_bytes!(concat!("../../assets/dashboard/", $name)),
        }
    };
}

const JS: &str = "text/javascript; charset=utf-8";

static ASSETS: [Asset; 25] = [
    asset!("index.html", "text/html; charset=utf-8"),
    asset!("style.css", "text/css; charset=utf-8"),
    asset!("app.js", JS),
    asset!("api.js", JS),
    asset!("inputs.js", JS),
    asset!("jobs.js", JS),
    asset!("kinds.js", JS),
    asset!("views.js", JS),
    asset!("panel.js", JS),
    asset!("scale.js", JS),
    asset!("sphere.js", JS),
    asset!("mapview.js", JS),
    asset!("plot.js", JS),
    asset!("curves.js", JS),
    asset!("vectormap.js", JS),
    asset!("stats.js", JS),
    asset!("montecarlo.js", JS),
    asset!("velocity.js", JS),
    asset!("polytope.js", JS),
    asset!("optimum.js", JS),
    asset!("samples.js", JS),
    asset!("form.js", JS),
    asset!("motionform.js", JS),
    asset!("motion.js", JS),
    asset!("motionmap.js", JS),
];

/// Strong ETags of the assets, computed once.
fn etags() -> &'static [String] {
    static TAGS: OnceLock<Vec<String>> = OnceLock::new();
    TAGS.get_or_init(|| ASSETS.iter().map(|a| etag(a.body)).collect())
}

/// A strong ETag: the first 64 bits of the body's SHA-256.
fn etag(body: &[u8]) -> String {
    format!("\"{}\"", &hex::encode(Sha256::digest(body))[..16])
}

/// `/` and `/assets/{file}`.
pub fn routes() -> Router<AppState> {
    Router::new()
        .route(
            "/",
            get(|h: HeaderMap| async move { serve("index.html", &h) }),
        )
        .route(
            "/assets/{file}",
            get(|ApiPath(file): ApiPath<String>, h: HeaderMap| async move { serve(&file, &h) }),
        )
}

fn serve(name: &str, headers: &HeaderMap) -> Result<Response, ApiError> {
    let i = ASSETS
        .iter()
        .position(|a| a.name == name)
        .ok_or_else(|| ApiError::NotFound(format!("no dashboard asset {name:?}")))?;
    let asset = &ASSETS[i];
    let (body, tag) = match std::env::var_os("MUSCLEFEAS_DASHBOARD_DIR")
        .and_then(|dir| std::fs::read(std::path::Path::new(&dir).join(asset.name)).ok())
    {
        Some(b) => {
            let tag = etag(&b);
            (Bytes::from(b), tag)
        }
        None => (Bytes::from_static(asset.body), etags()[i].clone()),
    };
    let tag = tag.as_str();
    let fresh = headers
        .get(header::IF_NONE_MATCH)
        .and_then(|v| v.to_str().ok())
        .is_some_and(|v| v.split(',').any(|t| t.trim() == tag));
    let mut resp = if fresh {
        StatusCode::NOT_MODIFIED.into_response()
    } else {
        (StatusCode::OK, body).into_response()
    };
    let h = resp.headers_mut();
    h.insert(
        header::CONTENT_TYPE,
        HeaderValue::from_static(asset.content_type),
    );
    // Revalidate every time: names carry no version, ETags make it a 304.
    h.insert(header::CACHE_CONTROL, HeaderValue::from_static("no-cache"));
    if let Ok(v) = HeaderValue::from_str(tag) {
        h.insert(header::ETAG, v);
    }
    h.insert(
        header::X_CONTENT_TYPE_OPTIONS,
        HeaderValue::from_static("nosniff"),
    );
    Ok(resp)
}
