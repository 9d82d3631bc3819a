//! Browsers on the same machine: a page from anywhere can make the user's browser
//! talk to a loopback service. Two checks close that door before any handler runs.
//!
//! - **Host** (DNS rebinding): a hostile name that resolves to 127.0.0.1 carries
//!   its own name in `Host`. A loopback service accepts only its own names
//!   (`localhost`, `127.0.0.1`, `::1`, the listen address), or those configured.
//! - **Origin** (cross-site writes): a `text/plain` POST needs no CORS preflight,
//!   so any page can send one. State-changing requests (not GET, HEAD, OPTIONS)
//!   from a foreign `Origin`, or marked `Sec-Fetch-Site: cross-site`/`same-site`,
//!   are refused unless CORS allows that origin. Clients that are not browsers
//!   send neither header and are unaffected.

use std::sync::Arc;

use axum::extract::{Request, State};
use axum::http::{HeaderMap, Method, header};
use axum::middleware::Next;
use axum::response::{IntoResponse, Response};

use super::error::ApiError;

/// Which `Host` names the service answers to.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum HostPolicy {
    /// Any name (a service on a public address, protected by tokens).
    Any,
    /// Only these names (lower case, without port).
    Names(Vec<String>),
}

impl HostPolicy {
    /// The policy of `--allowed-hosts` (`*`: any) for a service listening on
    /// `listen`: without the flag, a loopback listener accepts its loopback names
    /// and any other listener any name.
    pub fn new(configured: &[String], listen: std::net::SocketAddr) -> HostPolicy {
        let configured: Vec<String> = configured
            .iter()
            .map(|h| normalise(h))
            .filter(|h| !h.is_empty())
            .collect();
        if configured.iter().any(|h| h == "*") {
            return HostPolicy::Any;
        }
        if !configured.is_empty() {
            return HostPolicy::Names(configured);
        }
        if listen.ip().is_loopback() {
            let mut names: Vec<String> = ["localhost", "127.0.0.1", "::1"]
                .iter()
                .map(|s| s.to_string())
                .collect();
            let ip = listen.ip().to_string();
            if !names.contains(&ip) {
                names.push(ip);
            }
            HostPolicy::Names(names)
        } else {
            HostPolicy::Any
        }
    }

    fn allows(&self, host: &str) -> bool {
        match self {
            HostPolicy::Any => true,
            HostPolicy::Names(names) => {
                let name = normalise(strip_port(host));
                names.contains(&name)
            }
        }
    }
}

/// Lower case, brackets of an IPv6 literal and a trailing dot removed.
fn normalise(name: &str) -> String {
    name.trim()
        .trim_start_matches('[')
        .trim_end_matches(']')
        .trim_end_matches('.')
        .to_ascii_lowercase()
}

/// `host[:port]` or `[v6]:port` without the port.
fn strip_port(host: &str) -> &str {
    if let Some(rest) = host.strip_prefix('[') {
        return rest.split_once(']').map_or(host, |(h, _)| h);
    }
    match host.rsplit_once(':') {
        Some((h, port)) if port.bytes().all(|b| b.is_ascii_digit()) => h,
        _ => host,
    }
}

/// The authority of an `Origin` (`scheme://host[:port]`), lower case.
fn origin_authority(origin: &str) -> Option<String> {
    let (_, rest) = origin.split_once("://")?;
    Some(rest.trim_end_matches('/').to_ascii_lowercase())
}

/// Why a request may not proceed, if it may not.
fn refusal(
    method: &Method,
    headers: &HeaderMap,
    hosts: &HostPolicy,
    cors_origins: &[String],
) -> Option<String> {
    let host = headers.get(header::HOST).and_then(|v| v.to_str().ok());
    if let Some(host) = host
        && !hosts.allows(host)
    {
        return Some(format!(
            "Host {host:?} is not a name of this service; see --allowed-hosts"
        ));
    }
    if matches!(*method, Method::GET | Method::HEAD | Method::OPTIONS) {
        return None;
    }
    let origin = headers.get(header::ORIGIN).and_then(|v| v.to_str().ok());
    let cors_allowed = origin.is_some_and(|o| cors_origins.iter().any(|c| c == o));
    if cors_allowed {
        return None;
    }
    if let Some(origin) = origin {
        let same = match (origin_authority(origin), host) {
            (Some(a), Some(h)) => a == h.to_ascii_lowercase(),
            _ => false,
        };
        if !same {
            return Some(format!(
                "{method} from Origin {origin:?}: not this service's origin, nor one of --cors-origins"
            ));
        }
    }
    let site = headers
        .get("sec-fetch-site")
        .and_then(|v| v.to_str().ok())
        .unwrap_or("");
    if site.eq_ignore_ascii_case("cross-site") || site.eq_ignore_ascii_case("same-site") {
        return Some(format!(
            "{method} from another site (Sec-Fetch-Site: {site}) without an Origin allowed by --cors-origins"
        ));
    }
    None
}

/// What [`guard`] allows: the `Host` names and the origins CORS allows.
pub struct Guard {
    pub hosts: HostPolicy,
    pub cors_origins: Vec<String>,
}

/// Middleware: 403 problem+json for a foreign `Host`, or for a state-changing
/// request from a foreign origin.
pub async fn guard(State(g): State<Arc<Guard>>, req: Request, next: Next) -> Response {
    match refusal(req.method(), req.headers(), &g.hosts, &g.cors_origins) {
        Some(why) => ApiError::Forbidden(why).into_response(),
        None => next.run(req).await,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn headers(pairs: &[(&'static str, &'static str)]) -> HeaderMap {
        let mut h = HeaderMap::new();
        for (k, v) in pairs {
            h.insert(*k, v.parse().unwrap());
        }
        h
    }

    fn loopback() -> HostPolicy {
        HostPolicy::new(&[], "127.0.0.1:8080".parse().unwrap())
    }

    #[test]
    fn loopback_listeners_answer_to_loopback_names_only() {
        let p = loopback();
        for ok in [
            "127.0.0.1:8080",
            "localhost",
            "LOCALHOST:1",
            "[::1]:8080",
            "localhost.",
        ] {
            assert!(p.allows(ok), "{ok}");
        }
        for bad in [
            "evil.example:8080",
            "127.0.0.1.evil.example",
            "[::2]:8080",
            "localhost.evil",
        ] {
            assert!(!p.allows(bad), "{bad}");
        }
        assert_eq!(
            HostPolicy::new(&[], "0.0.0.0:8080".parse().unwrap()),
            HostPolicy::Any
        );
        assert_eq!(
            HostPolicy::new(&["*".into()], "127.0.0.1:8080".parse().unwrap()),
            HostPolicy::Any
        );
        let named = HostPolicy::new(&["Lab.Example".into()], "0.0.0.0:80".parse().unwrap());
        assert!(named.allows("lab.example:80") && !named.allows("localhost"));
    }

    #[test]
    fn foreign_origins_may_read_but_not_write() {
        let p = loopback();
        let cors = vec!["http://dash.example".to_string()];
        let post = Method::POST;
        let host = ("host", "127.0.0.1:8080");
        // Non-browser clients send no Origin.
        assert_eq!(refusal(&post, &headers(&[host]), &p, &cors), None);
        // The dashboard itself: same origin.
        let same = headers(&[
            host,
            ("origin", "http://127.0.0.1:8080"),
            ("sec-fetch-site", "same-origin"),
        ]);
        assert_eq!(refusal(&post, &same, &p, &cors), None);
        // Another page.
        let foreign = headers(&[host, ("origin", "http://evil.example")]);
        assert!(refusal(&post, &foreign, &p, &cors).is_some());
        assert!(refusal(&Method::DELETE, &foreign, &p, &cors).is_some());
        assert_eq!(refusal(&Method::GET, &foreign, &p, &cors), None);
        let null = headers(&[host, ("origin", "null")]);
        assert!(refusal(&post, &null, &p, &cors).is_some());
        let other_port = headers(&[host, ("origin", "http://127.0.0.1:9999")]);
        assert!(refusal(&post, &other_port, &p, &cors).is_some());
        let cross = headers(&[host, ("sec-fetch-site", "cross-site")]);
        assert!(refusal(&post, &cross, &p, &cors).is_some());
        // Unless CORS allows it.
        let allowed = headers(&[
            host,
            ("origin", "http://dash.example"),
            ("sec-fetch-site", "cross-site"),
        ]);
        assert_eq!(refusal(&post, &allowed, &p, &cors), None);
    }
}
