//! Keeping the leases: one heartbeat extends everything this process holds,
//! writes its progress and stops the pieces the store no longer leases to it
//! (cancelled, or the lease lost); beside it, the kept parts of ended jobs are
//! freed.

use std::sync::Arc;

use super::{Key, Runner};
use crate::control::Control;
use crate::store::{Held, JobStatus, Scope};

impl Runner {
    pub(super) async fn heartbeat_loop(self: Arc<Self>) {
        let every = self.config.heartbeat();
        loop {
            let snapshot: Vec<(Key, Arc<Control>, bool)> = self
                .held()
                .iter()
                .map(|(k, e)| (k.clone(), e.control.clone(), e.reports_progress))
                .collect();
            let held: Vec<Held> = snapshot
                .iter()
                .map(|(k, c, progress)| Held {
                    job_id: k.0.clone(),
                    chunk: k.1,
                    progress: progress.then(|| c.progress()),
                })
                .collect();
            match self
                .store
                .heartbeat(&self.info, self.config.lease, &held)
                .await
            {
                Ok(alive) => {
                    for ((key, control, _), ok) in snapshot.iter().zip(alive) {
                        let computing = self.held().get(key).is_some_and(|e| e.computing);
                        if !ok && computing {
                            let why = self.why_stopped(&key.0).await;
                            tracing::info!(job = %key.0, chunk = ?key.1, "{why}: stopping");
                            control.cancel();
                        }
                    }
                }
                Err(e) => tracing::warn!(error = %e, "heartbeat failed"),
            }
            tokio::select! {
                _ = tokio::time::sleep(every) => {}
                _ = self.beat.notified() => {}
                _ = self.shutdown.cancelled() => return,
            }
        }
    }

    /// `free_ended_parts` once per heartbeat period, in a task of its own so a
    /// slow job lookup never delays a heartbeat (and with it the leases).
    pub(super) async fn parts_loop(self: Arc<Self>) {
        let every = self.config.heartbeat();
        loop {
            self.free_ended_parts().await;
            tokio::select! {
                _ = tokio::time::sleep(every) => {}
                _ = self.shutdown.cancelled() => return,
            }
        }
    }

    /// Frees the kept parts of jobs that have ended: merged by another process,
    /// failed or cancelled (this process's own merge takes its parts while the
    /// job still runs), and any older than `PART_CACHE_AGE`. Without this a
    /// worker would hold them until its next insert. One job lookup per job with
    /// kept parts; none when there are none.
    async fn free_ended_parts(&self) {
        self.parts.drop_expired();
        for id in self.parts.jobs() {
            let ended = match self.store.get_job(&id, Scope::All).await {
                Ok(Some(j)) => matches!(
                    j.status,
                    JobStatus::Succeeded | JobStatus::Failed | JobStatus::Cancelled
                ),
                Ok(None) => true,
                Err(_) => false,
            };
            if ended {
                let bytes = self.parts.forget(&id);
                tracing::info!(job = %id, bytes, "kept parts of an ended job freed");
            }
        }
    }

    /// Why the store no longer leases a piece of job `id` that is computing
    /// here: the job was cancelled, or else the lease was lost.
    async fn why_stopped(&self, id: &str) -> &'static str {
        match self.store.get_job(id, Scope::All).await {
            Ok(Some(j)) if j.status == JobStatus::Cancelled => "job cancelled",
            Ok(_) => "lease lost",
            Err(_) => "job cancelled or lease lost",
        }
    }
}
