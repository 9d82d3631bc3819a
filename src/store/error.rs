//! The store's one error type.

/// A storage failure. The database's own error is kept as the source, and its
/// text is in the message for the log and the command line; the HTTP edge never
/// sends it to a client (`api::error`).
#[derive(Debug, thiserror::Error)]
pub enum StoreError {
    #[error("database error: {0}")]
    Database(#[from] sqlx::Error),
    #[error("database migration failed: {0}")]
    Migration(#[from] sqlx::migrate::MigrateError),
    /// Stored JSON that does not parse.
    #[error("stored JSON is corrupt: {0}")]
    CorruptJson(#[source] serde_json::Error),
    /// A stored value outside its domain (a status or role name).
    #[error("stored data is corrupt: {0}")]
    Corrupt(String),
}
