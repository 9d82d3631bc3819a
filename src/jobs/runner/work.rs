//! Claiming work and running it: a whole job (or its split into chunks), a
//! chunk, and the merge of a split job's chunks.

use std::sync::Arc;
use std::time::Instant;

use super::compute::Meter;
use super::{CLAIM_BACKOFF_MAX, OUTAGE_LOG_EVERY, Runner, Splitting, lock};
use crate::control::Phase;
use crate::jobs::run::{self, run};
use crate::jobs::spec::Prepared;
use crate::store::{ChunkFinished, ChunkPlan, ChunkRecord, JobRecord, SplitState, Work};

impl Runner {
    /// Claims and runs work until shutdown. While claims fail (the database
    /// is down), the next try waits twice as long each time, from the poll
    /// interval up to [`CLAIM_BACKOFF_MAX`], and the failure is logged once
    /// and then once per [`OUTAGE_LOG_EVERY`], not at every try.
    pub(super) async fn work_loop(self: Arc<Self>) {
        let mut outage: Option<(Instant, u32, Instant)> = None;
        while !self.shutdown.is_cancelled() {
            let claimed = self.store.claim(&self.info.id, self.config.lease).await;
            if claimed.is_ok()
                && let Some((since, tries, _)) = outage.take()
            {
                tracing::info!(
                    tries,
                    seconds = since.elapsed().as_secs_f64(),
                    "claiming work again"
                );
            }
            match claimed {
                Ok(Some(work)) => self.handle(work).await,
                Ok(None) => {
                    tokio::select! {
                        _ = self.wake.notified() => {}
                        _ = tokio::time::sleep(self.config.poll) => {}
                        _ = self.shutdown.cancelled() => {}
                    }
                }
                Err(e) => {
                    let now = Instant::now();
                    let (since, tries, logged) = outage.get_or_insert((now, 0, now));
                    if *tries == 0 {
                        tracing::error!(error = %e, "claiming work failed");
                    } else if now.duration_since(*logged) >= OUTAGE_LOG_EVERY {
                        *logged = now;
                        tracing::error!(error = %e, tries = *tries + 1,
                            seconds = since.elapsed().as_secs_f64(), "claiming work still fails");
                    }
                    let wait = self
                        .config
                        .poll
                        .saturating_mul(1 << (*tries).min(16))
                        .min(CLAIM_BACKOFF_MAX);
                    *tries += 1;
                    tokio::select! {
                        _ = tokio::time::sleep(wait) => {}
                        _ = self.shutdown.cancelled() => {}
                    }
                }
            }
        }
    }

    async fn handle(&self, work: Work) {
        match work {
            Work::Job(job) => self.run_job(job).await,
            Work::Chunk(job, chunk) => self.run_chunk(job, chunk).await,
            Work::Merge(job) => self.merge(job).await,
        }
    }

    async fn run_job(&self, job: JobRecord) {
        let id = job.id.clone();
        tracing::info!(job = %id, kind = %job.kind, attempt = job.attempts, "job started");
        let Some(prepared) = self.prepare(&job).await else {
            return;
        };
        if let Some(plan) = self.split_plan(&job, &prepared).await {
            match self.store.plan_chunks(&id, &self.info.id, &plan).await {
                Ok(true) => {
                    tracing::info!(job = %id, chunks = plan.len(), "job split into chunks");
                    // Idle workers of this process join in; others find the chunks by polling.
                    self.wake.notify_waiters();
                }
                Ok(false) => tracing::info!(job = %id, "lease lost before splitting"),
                Err(e) => tracing::error!(job = %id, error = %e, "splitting the job failed"),
            }
            return;
        }
        let meter = Meter::of(&prepared);
        let Prepared { spec, params, .. } = prepared;
        let jid = id.clone();
        let (outcome, _holding) = self
            .compute((id.clone(), None), meter, move |ctl| {
                let t = std::time::Instant::now();
                let doc = run(&spec, &jid, &params, ctl)?;
                ctl.set_phase(Phase::Storing);
                let t_encode = std::time::Instant::now();
                let bytes = doc.encode();
                tracing::info!(job = %jid, compute_s = t_encode.duration_since(t).as_secs_f64(),
                    encode_s = t_encode.elapsed().as_secs_f64(), bytes = bytes.len(), "job computed");
                Ok(bytes)
            })
            .await;
        self.settle(&id, None, job.attempts, outcome).await;
    }

    /// The chunks `job` is split into, or None to run it whole ([`Splitting`]).
    /// A job run whole that holds chunks of an earlier split (under other chunk
    /// sizes) drops them first (`Queue::unsplit`). Only a job larger than a chunk,
    /// or one claimed before (a split job queued again), asks the store; when the
    /// store cannot tell, a job larger than a chunk is split (a lone process's
    /// split only costs time).
    async fn split_plan(&self, job: &JobRecord, prepared: &Prepared) -> Option<Vec<ChunkPlan>> {
        let plan = run::plan(&prepared.spec, self.config.chunk);
        let state = if plan.is_some() || job.attempts > 1 {
            let lease = self.config.lease;
            match self.store.split_state(&job.id, &self.info.id, lease).await {
                Ok(state) => state,
                Err(e) => {
                    tracing::warn!(job = %job.id, error = %e, "reading the job's split state failed");
                    SplitState {
                        others_live: true,
                        has_chunks: false,
                    }
                }
            }
        } else {
            SplitState::default()
        };
        let shared = state.others_live || state.has_chunks;
        let plan = plan.filter(|_| self.config.splitting == Splitting::Always || shared);
        if plan.is_none() && state.has_chunks {
            match self.store.unsplit(&job.id, &self.info.id).await {
                Ok(true) => tracing::info!(job = %job.id, "chunks of an earlier split dropped"),
                Ok(false) => tracing::info!(job = %job.id, "lease lost before unsplitting"),
                Err(e) => {
                    tracing::error!(job = %job.id, error = %e, "dropping the job's chunks failed")
                }
            }
        }
        plan
    }

    async fn run_chunk(&self, job: JobRecord, chunk: ChunkRecord) {
        let id = job.id.clone();
        tracing::info!(job = %id, chunk = chunk.index, start = chunk.start, end = chunk.end, "chunk started");
        let Some(prepared) = self.prepare(&job).await else {
            return;
        };
        let c = chunk.clone();
        let meter = Meter::of(&prepared);
        let (outcome, holding) = self
            .compute((id.clone(), Some(chunk.index)), meter, move |ctl| {
                run::run_chunk(&prepared.spec, &c, ctl)
            })
            .await;
        let bytes = match outcome {
            Ok(bytes) => bytes,
            Err(e) => {
                return self
                    .settle(&id, Some(chunk.index), job.attempts, Err(e))
                    .await;
            }
        };
        let finished = self
            .persist("storing a chunk", || {
                self.store
                    .finish_chunk(&chunk, &self.info.id, self.config.lease, &bytes)
            })
            .await;
        drop(holding);
        if matches!(finished, Ok(ChunkFinished::Merge | ChunkFinished::Stored)) {
            self.parts.insert(&chunk, bytes);
        }
        match finished {
            Ok(ChunkFinished::Merge) => self.merge(job).await,
            Ok(ChunkFinished::Stored) => {
                tracing::info!(job = %id, chunk = chunk.index, "chunk stored");
                lock(&self.chunked).insert(id);
            }
            Ok(ChunkFinished::Lost) => {
                tracing::info!(job = %id, chunk = chunk.index, "chunk discarded: cancelled or lease lost")
            }
            Err(e) => {
                tracing::error!(job = %id, chunk = chunk.index, error = %e, "storing a chunk failed")
            }
        }
    }

    /// Merges a split job's chunks into its result (this process holds its lease).
    async fn merge(&self, job: JobRecord) {
        let id = job.id.clone();
        // Held, and merging, from the read of the chunks' results on.
        let (control, holding) = self.hold((id.clone(), None), false);
        control.set_phase(Phase::Merging);
        let Some(prepared) = self.prepare(&job).await else {
            return;
        };
        let t = std::time::Instant::now();
        let mut mine = self.parts.take_job(&id);
        let held: Vec<_> = mine.iter().map(|(k, _)| *k).collect();
        let read_parts = self.persist("reading chunk results", || {
            self.store.chunk_results(&id, &held)
        });
        let mut parts = match read_parts.await {
            Ok(p) => p,
            Err(e) => {
                tracing::error!(job = %id, error = %e, "reading chunk results failed");
                return;
            }
        };
        let read = parts.iter().filter(|(_, bytes)| bytes.is_some()).count();
        for (chunk, bytes) in &mut parts {
            let k = (chunk.index, chunk.start, chunk.end);
            if bytes.is_none()
                && let Some(at) = mine.iter().position(|(held, _)| *held == k)
            {
                *bytes = Some(mine.swap_remove(at).1);
            }
        }
        let read_s = t.elapsed().as_secs_f64();
        let jid = id.clone();
        let outcome = self
            .compute_held(&holding, control, None, move |ctl| {
                let Prepared { spec, params, .. } = prepared;
                let t = std::time::Instant::now();
                let doc = run::merge(&spec, &jid, &params, parts)?;
                ctl.set_phase(Phase::Storing);
                let t_encode = std::time::Instant::now();
                let bytes = doc.encode();
                tracing::info!(job = %jid, parts_read = read, read_s, merge_s = t_encode.duration_since(t).as_secs_f64(),
                    encode_s = t_encode.elapsed().as_secs_f64(), bytes = bytes.len(), "job merged");
                Ok(bytes)
            })
            .await;
        self.settle(&id, None, job.attempts, outcome).await;
    }
}
