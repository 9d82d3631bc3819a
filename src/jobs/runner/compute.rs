//! Computing a piece on the compute pool while it is held, from the job's
//! stored parameters, and counting it when computed.

use std::sync::Arc;

use super::{Holding, Key, OUTAGE_RETRY, Runner};
use crate::control::Control;
use crate::jobs::error::{PrepareError, RunError};
use crate::jobs::spec::{Prepared, prepare_stored};
use crate::store::{Held, JobRecord, Scope};

/// What a computed piece counts as (`telemetry::computed`): its job's kind
/// and the worth of its units.
#[derive(Debug, Clone, Copy)]
pub(super) struct Meter {
    kind: &'static str,
    per: crate::telemetry::PerUnit,
}

impl Meter {
    pub(super) fn of(prepared: &Prepared) -> Self {
        Meter {
            kind: prepared.kind,
            per: prepared.spec.per_unit(),
        }
    }
}

impl Runner {
    /// The job's spec from its stored parameters. Parameters that no longer
    /// validate (e.g. a model was removed) and a store failure that does not
    /// pass fail the job with their reason; one that passes (the database
    /// restarting) is retried for up to [`OUTAGE_RETRY`], then the piece is left
    /// to its lease, to be claimed again (here or elsewhere) once the database is back.
    pub(super) async fn prepare(&self, job: &JobRecord) -> Option<Prepared> {
        let outcome = self
            .retrying(
                "reading the job's inputs",
                OUTAGE_RETRY,
                |e| matches!(e, PrepareError::Store(f) if f.transient),
                || prepare_stored(&job.params, self.store.as_ref(), Scope::All),
            )
            .await;
        match outcome {
            Ok(p) => Some(p),
            Err(PrepareError::Store(f)) if f.transient => {
                tracing::error!(job = %job.id, error = %f, "the database stayed unreachable; the job is left to its lease");
                None
            }
            Err(e) => {
                self.fail(&job.id, &e.to_string()).await;
                None
            }
        }
    }

    /// Runs `f` on the compute pool while holding `key` (heartbeat, cancel). The
    /// piece stays held, its lease extended, until the returned [`Holding`] is
    /// dropped: after its result is stored.
    /// The piece reports its progress, and is counted when computed (`meter`).
    pub(super) async fn compute<T: Send + 'static>(
        &self,
        key: Key,
        meter: Meter,
        f: impl FnOnce(&Control) -> Result<T, RunError> + Send + 'static,
    ) -> (Result<T, RunError>, Holding<'_>) {
        let (control, holding) = self.hold(key, true);
        let outcome = self.compute_held(&holding, control, Some(meter), f).await;
        (outcome, holding)
    }

    /// Runs `f` on the compute pool with the control of a piece already held;
    /// with a `meter`, the piece reports its progress and is counted when computed.
    pub(super) async fn compute_held<T: Send + 'static>(
        &self,
        holding: &Holding<'_>,
        control: Arc<Control>,
        meter: Option<Meter>,
        f: impl FnOnce(&Control) -> Result<T, RunError> + Send + 'static,
    ) -> Result<T, RunError> {
        let key = &holding.key;
        let pool = self.pool.clone();
        let ctl = control.clone();
        let outcome = tokio::task::spawn_blocking(move || pool.install(|| f(&ctl))).await;
        if let Some(e) = self.held().get_mut(key) {
            e.computing = false;
        }
        if let Some(meter) = meter
            && matches!(outcome, Ok(Ok(_)))
        {
            // A piece faster than the heartbeat never wrote its progress; record the
            // final count (engines with an unknown total count up to it).
            let (done, total) = control.progress();
            let end = done.max(total);
            crate::telemetry::computed(meter.kind, end, meter.per);
            let last = Held {
                job_id: key.0.clone(),
                chunk: key.1,
                progress: Some((end, end)),
            };
            if let Err(e) = self
                .store
                .heartbeat(&self.info, self.config.lease, &[last])
                .await
            {
                tracing::warn!(error = %e, "recording final progress failed");
            }
        }
        outcome.unwrap_or_else(|panic| {
            Err(RunError::Failed(format!(
                "internal error while computing: {panic}"
            )))
        })
    }
}
