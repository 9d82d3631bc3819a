//! Why a job produced no result.

use crate::control::Cancelled;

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
pub fn engine_error(e: impl std::fmt::Display, cancelled: bool) -> RunError {
    if cancelled {
        RunError::Cancelled(Cancelled)
    } else {
        RunError::Failed(e.to_string())
    }
}
