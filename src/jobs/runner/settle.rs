//! Storing what a computation ended with (a result, a failure, work given
//! back at a drain), retrying store failures that pass.

use std::time::Duration;

use super::{MAX_HEARTBEAT, MAX_STORE_ATTEMPTS, OUTAGE_RETRY, Runner};
use crate::jobs::error::RunError;
use crate::store::StoreError;

impl Runner {
    /// Retries a store write while its failure passes ([`StoreError::is_transient`]:
    /// a row another session holds (`lock_timeout`), a connection the server
    /// ended, a database restarting), for up to [`OUTAGE_RETRY`]. The piece's
    /// lease is extended meanwhile whenever the database answers.
    pub(super) async fn persist<T, Fut>(
        &self,
        what: &str,
        write: impl FnMut() -> Fut,
    ) -> Result<T, StoreError>
    where
        Fut: std::future::Future<Output = Result<T, StoreError>>,
    {
        self.retrying(what, OUTAGE_RETRY, StoreError::is_transient, write)
            .await
    }

    /// Runs `attempt` until it succeeds, fails in a way `passes` rejects, or
    /// `limit` has passed (a drain cuts it at its own limit); waits 50 ms after the first failure,
    /// doubling up to [`MAX_HEARTBEAT`] (so a database back from a restart is
    /// used within about a second).
    pub(super) async fn retrying<T, E: std::fmt::Display, Fut>(
        &self,
        what: &str,
        limit: Duration,
        passes: impl Fn(&E) -> bool,
        mut attempt: impl FnMut() -> Fut,
    ) -> Result<T, E>
    where
        Fut: std::future::Future<Output = Result<T, E>>,
    {
        let start = std::time::Instant::now();
        let mut wait = Duration::from_millis(50);
        loop {
            match attempt().await {
                Ok(v) => return Ok(v),
                Err(e) if passes(&e) && start.elapsed() + wait < limit => {
                    tracing::warn!(error = %e, what, "store failure; retrying");
                    tokio::time::sleep(wait).await;
                    wait = (wait * 2).min(MAX_HEARTBEAT);
                }
                Err(e) => return Err(e),
            }
        }
    }

    /// Records how a job (chunk None) or chunk computation ended; a job's result
    /// is stored only if this process still holds the job. A result that cannot
    /// be stored (`persist`) runs again on the next claim, unless this was
    /// attempt [`MAX_STORE_ATTEMPTS`] and the failure does not pass: then the job
    /// fails with the store's error, rather than being recomputed forever (a
    /// result the database refuses, such as one over its value size limit). A
    /// database outage never fails a job.
    pub(super) async fn settle(
        &self,
        id: &str,
        chunk: Option<u32>,
        attempts: u32,
        outcome: Result<Vec<u8>, RunError>,
    ) {
        match outcome {
            Ok(bytes) => match self
                .persist("storing a result", || {
                    self.store.finish_job(id, &self.info.id, "mfr1", &bytes)
                })
                .await
            {
                Ok(true) => {
                    tracing::info!(job = %id, "job succeeded");
                    self.finished.notify_waiters();
                    if let Err(e) = self.store.free_merged_chunks(id).await {
                        tracing::warn!(job = %id, error = %e, "freeing merged chunk results failed");
                    }
                }
                Ok(false) => tracing::info!(job = %id, "result discarded: cancelled or lease lost"),
                Err(e) if attempts >= MAX_STORE_ATTEMPTS && !e.is_transient() => {
                    tracing::error!(job = %id, error = %e, attempts, "storing a result failed: the job fails");
                    self.fail(
                        id,
                        &format!(
                            "its result ({} bytes) could not be stored on attempt {attempts}, the last allowed (the database's error is in the server log)",
                            bytes.len()
                        ),
                    )
                    .await
                }
                Err(e) => {
                    tracing::error!(job = %id, error = %e, attempts, "storing a result failed; it runs again")
                }
            },
            Err(RunError::Failed(e)) => self.fail(id, &e).await,
            Err(RunError::Cancelled(_)) if self.shutdown.is_cancelled() => {
                // Not the user's cancel: give the work back for another worker.
                match self
                    .persist("releasing work", || {
                        self.store.release(&self.info.id, id, chunk)
                    })
                    .await
                {
                    Ok(()) => {
                        tracing::info!(job = %id, chunk = ?chunk, "work released at shutdown")
                    }
                    Err(e) => tracing::error!(job = %id, error = %e, "releasing work failed"),
                }
            }
            Err(RunError::Cancelled(_)) => {
                tracing::info!(job = %id, chunk = ?chunk, "stopped: cancelled or lease lost")
            }
        }
    }

    pub(super) async fn fail(&self, id: &str, error: &str) {
        tracing::warn!(job = %id, error, "job failed");
        self.parts.forget(id);
        if let Err(e) = self
            .persist("recording a failure", || self.store.fail_job(id, error))
            .await
        {
            tracing::error!(job = %id, error = %e, "recording a failure failed");
        }
        self.finished.notify_waiters();
    }
}
