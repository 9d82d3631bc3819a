//! Progress and cancellation shared between a running computation and its
//! observers (the job runner, the HTTP status route). Engines call `advance` as
//! units of work finish and `check` between them; both are lock-free.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU8, AtomicU64, Ordering};

/// What a running job does: its progress counts the solving; merging a split
/// job's chunks and storing the result follow it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Phase {
    Solving,
    Merging,
    Storing,
}

impl Phase {
    const ALL: [Phase; 3] = [Phase::Solving, Phase::Merging, Phase::Storing];

    pub fn name(self) -> &'static str {
        match self {
            Phase::Solving => "solving",
            Phase::Merging => "merging",
            Phase::Storing => "storing",
        }
    }
}

/// The computation was cancelled by its owner.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
#[error("cancelled")]
pub struct Cancelled;

#[derive(Debug, Default)]
pub struct Control {
    done: AtomicU64,
    total: AtomicU64,
    /// Shared with solvers that poll it from callbacks ([`Control::flag`]).
    cancelled: Arc<AtomicBool>,
    phase: AtomicU8,
}

impl Control {
    pub fn new() -> Self {
        Self::default()
    }

    /// Sets the number of work units of the whole computation.
    pub fn set_total(&self, total: u64) {
        self.total.store(total, Ordering::Relaxed);
    }

    /// Marks `n` more units as done.
    pub fn advance(&self, n: u64) {
        self.done.fetch_add(n, Ordering::Relaxed);
    }

    /// (done, total).
    pub fn progress(&self) -> (u64, u64) {
        (
            self.done.load(Ordering::Relaxed),
            self.total.load(Ordering::Relaxed),
        )
    }

    pub fn set_phase(&self, phase: Phase) {
        self.phase.store(phase as u8, Ordering::Relaxed);
    }

    pub fn phase(&self) -> Phase {
        Phase::ALL[self.phase.load(Ordering::Relaxed) as usize]
    }

    pub fn cancel(&self) {
        self.cancelled.store(true, Ordering::Relaxed);
    }

    /// The cancellation flag itself, for a solver's own stopping callback
    /// (true once cancelled), which must own what it reads.
    pub fn flag(&self) -> Arc<AtomicBool> {
        self.cancelled.clone()
    }

    /// `Err(Cancelled)` once `cancel` was called.
    pub fn check(&self) -> Result<(), Cancelled> {
        if self.cancelled.load(Ordering::Relaxed) {
            Err(Cancelled)
        } else {
            Ok(())
        }
    }
}
