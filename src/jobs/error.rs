//! Why a job produced no result.

use crate::control::Cancelled;
use crate::jobs::inputs::StoreFailure;
use crate::model::fields::Invalid;

/// Why a job produced no result.
#[derive(Debug, thiserror::Error)]
pub enum RunError {
    #[error(transparent)]
    Cancelled(#[from] Cancelled),
    /// The engine refused or failed; the message is for the user.
    #[error("{0}")]
    Failed(String),
}

/// Maps an engine error to a job failure (cancellation stays cancellation).
pub(crate) fn engine_error(e: impl std::fmt::Display, cancelled: bool) -> RunError {
    if cancelled {
        RunError::Cancelled(Cancelled)
    } else {
        RunError::Failed(e.to_string())
    }
}

/// Why a request (or a job's stored parameters) could not be prepared.
#[derive(Debug, thiserror::Error)]
pub(crate) enum PrepareError {
    /// The request is invalid: each field named.
    #[error("invalid parameters: {0}")]
    Invalid(#[from] Invalid),
    /// The store failed while an input was read: nothing is known about the
    /// request; a transient failure (`StoreError::is_transient`) may pass.
    #[error("could not read the job's inputs: {0}")]
    Store(#[from] StoreFailure),
}
