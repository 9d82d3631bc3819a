//! Job requests: validation of `POST /v1/jobs` bodies into typed specs, their
//! canonical parameters, and content-derived job ids.
//!
//! Canonical parameters fill in every default and order every list, so two
//! requests for the same computation have equal canonical JSON and hence the same
//! id. Model and motion ids are themselves content hashes, so the id covers the
//! inputs' content. Canonical parameters are valid requests: the worker rebuilds
//! the spec from them with the same code.

use serde_json::{Value, json};

use super::error::PrepareError;
use super::inputs::{Inputs, StoreInputs};
use super::kinds::{self, kind::Job};
use crate::model::content_id;
use crate::model::fields::{Invalid, Reader};
use crate::store::{Scope, Store};

/// Bumped when an engine change alters numbers, so cached results are not reused.
pub const ENGINE_REVISION: u32 = 2;

/// A validated job, ready to run (its kind's [`Job`]).
pub(crate) type JobSpec = Box<dyn Job>;

/// A request after validation.
#[derive(Debug)]
pub struct Prepared {
    pub id: String,
    pub kind: &'static str,
    pub params: Value,
    pub spec: JobSpec,
}

/// Validates a job request (or stored canonical parameters) against the store's
/// models, returning its spec, canonical parameters and id.
pub async fn prepare(body: &Value, store: &dyn Inputs) -> Result<Prepared, Invalid> {
    let Some(obj) = body.as_object() else {
        return Err(Invalid::one("", "expected a JSON object"));
    };
    let mut fields = obj.clone();
    let kind = match fields.remove("kind") {
        None | Some(Value::Null) => return Err(Invalid::one("/kind", "required field is missing")),
        Some(Value::String(k)) => k,
        Some(other) => {
            let mut r = Reader::new();
            r.string(&other, "/kind");
            return Err(r.finish(()).unwrap_err());
        }
    };
    let Some(k) = kinds::find(&kind) else {
        return Err(Invalid::one(
            "/kind",
            format!("unknown kind {kind:?}; expected one of {}", kinds::names()),
        ));
    };
    let (mut params, spec) = k.prepare(&fields, store).await?;
    spec.cost().check()?;
    // The kind is part of the stored parameters, so they are a complete request.
    params["kind"] = json!(k.name());
    let id = content_id("j_", &json!({"params": params, "engine": ENGINE_REVISION}));
    Ok(Prepared {
        id,
        kind: k.name(),
        params,
        spec,
    })
}

/// [`prepare`] with the inputs read from `store` within `scope`, telling an
/// invalid request from a store that failed while reading its inputs.
pub(crate) async fn prepare_stored(
    body: &Value,
    store: &dyn Store,
    scope: Scope<'_>,
) -> Result<Prepared, PrepareError> {
    let inputs = StoreInputs::new(store, scope);
    prepare(body, &inputs)
        .await
        .map_err(|invalid| match inputs.take_failure() {
            Some(e) => PrepareError::Store(e),
            None => PrepareError::Invalid(invalid),
        })
}
