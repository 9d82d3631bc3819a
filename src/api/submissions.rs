//! Job submissions under load. Validating and sizing a request (`jobs::spec::prepare`)
//! is CPU work: tens of milliseconds for a 200,000-direction sweep, more for a
//! large `points` body. So it runs on a blocking thread, never on the async
//! runtime's threads; identical requests of one caller are prepared once (the
//! inputs they name are content-addressed and never change, so the answer
//! cannot either), concurrent ones waiting for the first; and at most
//! `permits` submissions validate or write at a time, so a flood of POSTs
//! leaves cores and database connections to status polls and `/healthz`.

use std::collections::HashMap;
use std::sync::{Arc, Mutex};

use axum::body::Bytes;
use serde_json::Value;
use sha2::{Digest, Sha256};
use tokio::sync::{OnceCell, Semaphore, SemaphorePermit};

use super::error::ApiError;
use crate::access::Principal;
use crate::jobs::kinds::kind::JobSize;
use crate::jobs::spec::prepare_stored;
use crate::store::Store;

/// Most distinct requests remembered; the memory is cleared when full.
const CACHE_ENTRIES: usize = 1024;

/// A validated job request: what the store and the limits need.
#[derive(Debug, Clone)]
pub struct Ready {
    pub id: String,
    pub kind: &'static str,
    pub params: Value,
    pub size: JobSize,
}

/// Turns and memory of the submissions of one API process.
pub struct Submissions {
    turns: Semaphore,
    prepared: Mutex<HashMap<[u8; 32], Arc<OnceCell<Ready>>>>,
}

impl Submissions {
    /// At most `permits` (at least 1) submissions at a time.
    pub fn new(permits: usize) -> Submissions {
        Submissions {
            turns: Semaphore::new(permits.max(1)),
            prepared: Mutex::new(HashMap::new()),
        }
    }

    /// Waits (asynchronously) for a turn to validate and store a submission.
    pub async fn turn(&self) -> SemaphorePermit<'_> {
        self.turns
            .acquire()
            .await
            .expect("the semaphore is never closed")
    }

    /// The job `body` asks for, as `caller` may see it: prepared on a blocking
    /// thread, or remembered from an identical earlier request. Invalid
    /// requests are not remembered (a model posted later may make them valid).
    pub async fn prepare(
        &self,
        store: Arc<dyn Store>,
        caller: &Principal,
        body: Bytes,
    ) -> Result<Ready, ApiError> {
        let key = Self::key(caller, &body);
        let cell = {
            let mut map = self.prepared.lock().unwrap_or_else(|e| e.into_inner());
            if map.len() >= CACHE_ENTRIES && !map.contains_key(&key) {
                map.clear();
            }
            map.entry(key).or_default().clone()
        };
        let caller = caller.clone();
        cell.get_or_try_init(|| async move {
            let runtime = tokio::runtime::Handle::current();
            tokio::task::spawn_blocking(move || {
                let request = crate::model::fields::parse_json(&body)?;
                let p =
                    runtime.block_on(prepare_stored(&request, store.as_ref(), caller.scope()))?;
                Ok::<_, ApiError>(Ready {
                    size: p.spec.size(),
                    id: p.id,
                    kind: p.kind,
                    params: p.params,
                })
            })
            .await
            .map_err(|e| ApiError::Internal(format!("preparing the job: {e}")))?
        })
        .await
        .cloned()
    }

    /// Who asks (what they may see) and what they send.
    fn key(caller: &Principal, body: &[u8]) -> [u8; 32] {
        let mut h = Sha256::new();
        match caller.scope() {
            crate::access::Scope::All => h.update(b"*\0"),
            crate::access::Scope::Owner(user) => {
                h.update(b"u");
                h.update(user.as_bytes());
                h.update(b"\0");
            }
        }
        h.update(body);
        h.finalize().into()
    }
}
