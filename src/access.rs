//! Who may do what: bearer tokens, roles, the scope of data a caller sees, and
//! per-user limits. No I/O here; the HTTP edge (`api::auth`) and the store apply it.
//!
//! A token is `mf_` + 43 base64url characters (32 bytes from the operating
//! system's CSPRNG). Only its SHA-256 is stored: 256 random bits need no slow
//! password hash, and a leaked database yields no usable token. A token names a
//! *user* (its `name`); several tokens may share a user, and data belongs to the
//! user, so rotating a token keeps access to one's models and jobs.

use std::collections::HashMap;
use std::sync::Mutex;
use std::time::{Duration, Instant};

use serde::Serialize;
use sha2::{Digest, Sha256};

/// What a token may do.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Serialize, utoipa::ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum Role {
    /// Read one's own models, motions, jobs and results.
    Read,
    /// Read, and post models, motions and jobs, and cancel one's own jobs.
    Submit,
    /// Everything, on everyone's data, and token management over HTTP.
    Admin,
}

impl Role {
    pub fn as_str(self) -> &'static str {
        match self {
            Role::Read => "read",
            Role::Submit => "submit",
            Role::Admin => "admin",
        }
    }

    pub fn parse(s: &str) -> Option<Role> {
        Some(match s {
            "read" => Role::Read,
            "submit" => Role::Submit,
            "admin" => Role::Admin,
            _ => return None,
        })
    }
}

/// The user of anonymous mode (no tokens in the database, loopback by default).
pub const ANONYMOUS: &str = "anonymous";

/// The authenticated caller of a request.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Principal {
    /// The user the caller's data belongs to.
    pub user: String,
    pub role: Role,
    /// The token's public id; None in anonymous mode.
    pub token_id: Option<String>,
}

impl Principal {
    /// The one user of a service without tokens: an administrator.
    pub fn anonymous() -> Principal {
        Principal {
            user: ANONYMOUS.into(),
            role: Role::Admin,
            token_id: None,
        }
    }

    /// The data this caller sees: everyone's for an administrator, else its own.
    pub fn scope(&self) -> Scope<'_> {
        if self.role == Role::Admin {
            Scope::All
        } else {
            Scope::Owner(&self.user)
        }
    }

    /// True when per-user limits apply (not to administrators).
    pub fn is_limited(&self) -> bool {
        self.role != Role::Admin
    }
}

/// Which owners' models, motions and jobs a query sees.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Scope<'a> {
    All,
    Owner(&'a str),
}

impl Scope<'_> {
    /// The owner to filter by, as bound to SQL (NULL: no filter).
    pub fn owner(&self) -> Option<&str> {
        match self {
            Scope::All => None,
            Scope::Owner(o) => Some(o),
        }
    }
}

/// A user name: 1 to 64 of `A-Z a-z 0-9 . _ @ -`, not the reserved `anonymous`.
pub fn validate_user_name(name: &str) -> Result<(), String> {
    if name.is_empty() || name.len() > 64 {
        return Err("expected a user name of 1 to 64 characters".into());
    }
    if let Some(c) = name
        .chars()
        .find(|c| !(c.is_ascii_alphanumeric() || ".-_@".contains(*c)))
    {
        return Err(format!(
            "user names use letters, digits and . _ @ - only, found {c:?}"
        ));
    }
    if name == ANONYMOUS {
        return Err(format!(
            "{ANONYMOUS:?} is reserved for the service without tokens"
        ));
    }
    Ok(())
}

/// A new token: the secret (shown once) and what is stored of it.
pub struct NewToken {
    pub secret: String,
    pub hash: String,
    pub id: String,
}

/// Prefix of every token secret, so secret scanners and people recognise one.
pub const TOKEN_PREFIX: &str = "mf_";

impl NewToken {
    /// A fresh token from the operating system's random source.
    pub fn generate() -> Result<NewToken, String> {
        let mut secret = [0u8; 32];
        let mut id = [0u8; 6];
        getrandom::fill(&mut secret)
            .and_then(|()| getrandom::fill(&mut id))
            .map_err(|e| format!("no random source: {e}"))?;
        let secret = format!("{TOKEN_PREFIX}{}", base64url(&secret));
        Ok(NewToken {
            hash: token_hash(&secret),
            id: format!("tok_{}", hex::encode(id)),
            secret,
        })
    }
}

/// The stored form of a token secret: hex SHA-256.
pub fn token_hash(secret: &str) -> String {
    hex::encode(Sha256::digest(secret.as_bytes()))
}

/// RFC 4648 base64url without padding.
fn base64url(bytes: &[u8]) -> String {
    const ALPHABET: &[u8; 64] = b"ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789-_";
    let mut out = String::with_capacity(bytes.len().div_ceil(3) * 4);
    for chunk in bytes.chunks(3) {
        let n = chunk
            .iter()
            .enumerate()
            .fold(0u32, |n, (i, &b)| n | u32::from(b) << (16 - 8 * i));
        for i in 0..=chunk.len() {
            out.push(ALPHABET[(n >> (18 - 6 * i) & 63) as usize] as char);
        }
    }
    out
}

/// The secret of an `Authorization: Bearer <secret>` header value.
pub fn bearer(header: &str) -> Option<&str> {
    let (scheme, rest) = header.trim().split_once(' ')?;
    let secret = rest.trim();
    (scheme.eq_ignore_ascii_case("bearer") && !secret.is_empty()).then_some(secret)
}

/// Per-user request rates: a token bucket per user holding up to `burst`
/// requests and refilled at `per_second`. A request finding the bucket empty is
/// refused with the seconds until the next token.
pub struct RateLimiter {
    per_second: f64,
    burst: f64,
    buckets: Mutex<HashMap<String, (f64, Instant)>>,
}

/// Buckets kept before idle (full) ones are dropped.
const MAX_BUCKETS: usize = 10_000;

impl RateLimiter {
    /// `per_second` <= 0 disables the limit.
    pub fn new(per_second: f64, burst: f64) -> RateLimiter {
        RateLimiter {
            per_second,
            burst: burst.max(1.0),
            buckets: Mutex::new(HashMap::new()),
        }
    }

    /// Takes one request from `user`'s bucket: Ok, or Err(seconds to wait).
    pub fn check(&self, user: &str, now: Instant) -> Result<(), Duration> {
        if self.per_second <= 0.0 {
            return Ok(());
        }
        let mut buckets = self.buckets.lock().unwrap_or_else(|p| p.into_inner());
        if buckets.len() >= MAX_BUCKETS && !buckets.contains_key(user) {
            let (rate, burst) = (self.per_second, self.burst);
            buckets.retain(|_, (level, at)| {
                *level + now.saturating_duration_since(*at).as_secs_f64() * rate < burst
            });
        }
        let (level, at) = buckets.entry(user.to_string()).or_insert((self.burst, now));
        *level = (*level + now.saturating_duration_since(*at).as_secs_f64() * self.per_second)
            .min(self.burst);
        *at = now;
        if *level >= 1.0 {
            *level -= 1.0;
            Ok(())
        } else {
            Err(Duration::from_secs_f64((1.0 - *level) / self.per_second))
        }
    }
}

/// Per-user limits (administrators are exempt); 0 means no limit.
#[derive(Debug, Clone, PartialEq)]
pub struct UserLimits {
    /// Queued plus running jobs of one user.
    pub active_jobs: u64,
    /// Directions of one job (summed over models for `vectormap_stats`).
    pub directions_per_job: u64,
    /// Monte Carlo iterations of one job.
    pub iterations_per_job: u64,
    /// Requests per second, and the burst above it.
    pub requests_per_second: f64,
    pub burst: f64,
}

impl Default for UserLimits {
    fn default() -> Self {
        UserLimits {
            active_jobs: 20,
            directions_per_job: 100_000,
            iterations_per_job: 10_000_000,
            requests_per_second: 50.0,
            burst: 100.0,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn base64url_matches_rfc4648_vectors() {
        // RFC 4648 section 10, in the URL-safe alphabet, unpadded.
        for (input, out) in [
            ("", ""),
            ("f", "Zg"),
            ("fo", "Zm8"),
            ("foo", "Zm9v"),
            ("foob", "Zm9vYg"),
            ("fooba", "Zm9vYmE"),
            ("foobar", "Zm9vYmFy"),
        ] {
            assert_eq!(base64url(input.as_bytes()), out);
        }
        assert_eq!(base64url(&[0xfb, 0xff]), "-_8");
    }

    #[test]
    fn tokens_are_random_and_only_their_hash_is_kept() {
        let a = NewToken::generate().unwrap();
        let b = NewToken::generate().unwrap();
        assert_ne!(a.secret, b.secret);
        assert_ne!(a.id, b.id);
        assert!(a.secret.starts_with(TOKEN_PREFIX) && a.secret.len() == 3 + 43);
        assert_eq!(a.hash, token_hash(&a.secret));
        assert_eq!(a.hash.len(), 64);
        assert!(!a.hash.contains(&a.secret[3..]));
    }

    #[test]
    fn bearer_header_parsing() {
        assert_eq!(bearer("Bearer abc"), Some("abc"));
        assert_eq!(bearer("bearer   abc "), Some("abc"));
        assert_eq!(bearer("Basic abc"), None);
        assert_eq!(bearer("Bearer "), None);
        assert_eq!(bearer("Bearer"), None);
    }

    #[test]
    fn rate_limiter_allows_the_burst_then_the_rate() {
        let l = RateLimiter::new(10.0, 5.0);
        let t0 = Instant::now();
        for _ in 0..5 {
            assert!(l.check("u", t0).is_ok());
        }
        let wait = l.check("u", t0).unwrap_err();
        assert!((wait.as_secs_f64() - 0.1).abs() < 1e-9, "{wait:?}");
        // Another user has its own bucket.
        assert!(l.check("v", t0).is_ok());
        // After 0.25 s, two more requests (2.5 tokens refilled).
        let t1 = t0 + Duration::from_millis(250);
        assert!(l.check("u", t1).is_ok());
        assert!(l.check("u", t1).is_ok());
        assert!(l.check("u", t1).is_err());
        assert!(RateLimiter::new(0.0, 1.0).check("u", t0).is_ok());
    }

    #[test]
    fn user_names() {
        assert!(validate_user_name("ann.lee@lab-1_b").is_ok());
        for bad in ["", "a b", "ann/x", ANONYMOUS, &"x".repeat(65)] {
            assert!(validate_user_name(bad).is_err(), "{bad}");
        }
    }

    #[test]
    fn scopes() {
        assert_eq!(Principal::anonymous().scope(), Scope::All);
        let p = Principal {
            user: "ann".into(),
            role: Role::Submit,
            token_id: None,
        };
        assert_eq!(p.scope().owner(), Some("ann"));
        assert!(p.is_limited() && !Principal::anonymous().is_limited());
        for r in [Role::Read, Role::Submit, Role::Admin] {
            assert_eq!(Role::parse(r.as_str()), Some(r));
        }
    }
}
