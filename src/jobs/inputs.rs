//! Where job requests find their input documents (the store, or files on the
//! command line), and the loading of a stored model, motion or task by id.

use crate::model::fields::Invalid;
use crate::model::{LimbModel, Motion, Task};
use crate::store::{DocKind, Scope, Store, StoreError};

/// Where job specs find their input documents (the store, or files on the command line).
#[async_trait::async_trait]
pub trait Inputs: Send + Sync {
    /// Canonical JSON of the document, if it exists.
    async fn document(&self, kind: DocKind, id: &str) -> Result<Option<Vec<u8>>, StoreError>;
}

/// The store as a source of inputs: the documents within a scope (a user's own,
/// so nobody computes on another's unpublished model by guessing its id).
///
/// The kinds report an input they cannot read as a field error (`load_document`);
/// a store failure is no fault of the request, so the first one is also kept
/// here, for `spec::prepare_stored` to report as what it is.
pub(crate) struct StoreInputs<'a> {
    store: &'a dyn Store,
    scope: Scope<'a>,
    failure: std::sync::Mutex<Option<StoreFailure>>,
}

impl<'a> StoreInputs<'a> {
    pub fn new(store: &'a dyn Store, scope: Scope<'a>) -> Self {
        StoreInputs {
            store,
            scope,
            failure: std::sync::Mutex::new(None),
        }
    }

    /// The first store failure met while reading inputs, if any.
    pub(crate) fn take_failure(&self) -> Option<StoreFailure> {
        self.failure
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .take()
    }
}

#[async_trait::async_trait]
impl Inputs for StoreInputs<'_> {
    async fn document(&self, kind: DocKind, id: &str) -> Result<Option<Vec<u8>>, StoreError> {
        match self.store.get_document(kind, id, self.scope).await {
            Ok(doc) => Ok(doc.map(|d| d.body)),
            Err(e) => {
                let mut failure = self.failure.lock().unwrap_or_else(|e| e.into_inner());
                failure.get_or_insert_with(|| StoreFailure::of(&e));
                Err(e)
            }
        }
    }
}

/// A store failure, as far as its caller needs it: whether it may pass, and
/// its text (for the log, or the reason a job failed).
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{message}")]
pub(crate) struct StoreFailure {
    /// `StoreError::is_transient`: the database unreachable, restarting or busy.
    pub(crate) transient: bool,
    pub message: String,
}

impl StoreFailure {
    pub fn of(e: &StoreError) -> Self {
        StoreFailure {
            transient: e.is_transient(),
            message: e.to_string(),
        }
    }
}

/// Documents held in memory, keyed by id (the command line's inputs).
#[derive(Default)]
pub struct MemoryInputs(pub std::collections::HashMap<String, Vec<u8>>);

#[async_trait::async_trait]
impl Inputs for MemoryInputs {
    async fn document(&self, _kind: DocKind, id: &str) -> Result<Option<Vec<u8>>, StoreError> {
        Ok(self.0.get(id).cloned())
    }
}

/// Loads a stored document's canonical JSON by id (the field at `path`).
pub(crate) async fn load_document(
    kind: DocKind,
    id: &str,
    path: &str,
    store: &dyn Inputs,
) -> Result<Vec<u8>, Invalid> {
    let what = kind.as_str();
    store
        .document(kind, id)
        .await
        .map_err(|e| Invalid::one(path, format!("could not read {what}: {e}")))?
        .ok_or_else(|| {
            Invalid::one(
                path,
                format!("no {what} with id {id:?}; POST it to /v1/{what}s first"),
            )
        })
}

/// Loads a stored model by id (the field at `path`).
pub async fn load_model(id: &str, path: &str, store: &dyn Inputs) -> Result<LimbModel, Invalid> {
    let body = load_document(DocKind::Model, id, path, store).await?;
    LimbModel::from_json_bytes(&body)
        .map_err(|e| Invalid::one(path, format!("stored model is invalid: {e}")))
}

/// Loads a stored motion by id (the field at `path`).
pub(crate) async fn load_motion(
    id: &str,
    path: &str,
    store: &dyn Inputs,
) -> Result<Motion, Invalid> {
    let body = load_document(DocKind::Motion, id, path, store).await?;
    Motion::from_json_bytes(&body)
        .map_err(|e| Invalid::one(path, format!("stored motion is invalid: {e}")))
}

/// Loads a stored task by id (the field at `path`).
pub(crate) async fn load_task(id: &str, path: &str, store: &dyn Inputs) -> Result<Task, Invalid> {
    let body = load_document(DocKind::Task, id, path, store).await?;
    Task::from_bytes(&body).map_err(|e| Invalid::one(path, format!("stored task is invalid: {e}")))
}
