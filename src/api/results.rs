//! The schema of a job's JSON result: one of the registered kinds' result
//! schemas (`crate::jobs::kinds::kind::Definition::Result`), which the spec
//! publishes in `components.schemas`. A result does not carry its kind at the
//! top level, so the `oneOf` has no discriminator: the job's `kind` (and the
//! result's `provenance.kind`) names the schema.

use std::borrow::Cow;

use utoipa::openapi::schema::{OneOfBuilder, Schema};
use utoipa::openapi::{Ref, RefOr};
use utoipa::{PartialSchema, ToSchema};

use crate::jobs::kinds::KINDS;

/// A job's JSON result, one schema per kind.
pub struct JobResult;

impl PartialSchema for JobResult {
    fn schema() -> RefOr<Schema> {
        let list: Vec<String> = KINDS
            .iter()
            .map(|k| format!("`{}`: {}", k.name(), k.result_schema().name))
            .collect();
        let mut one_of = OneOfBuilder::new().description(Some(format!(
            "A job's result (unnarrowed, or narrowed by `?muscles=` / `?alphas=`): the result schema of the job's kind ({}). Every kind's has `provenance`, whose `kind` names it.",
            list.join(", ")
        )));
        for k in KINDS {
            one_of = one_of.item(Ref::from_schema_name(k.result_schema().name));
        }
        one_of.into()
    }
}

impl ToSchema for JobResult {
    fn name() -> Cow<'static, str> {
        Cow::Borrowed("JobResult")
    }

    /// Every kind's result schema and the schemas they refer to.
    fn schemas(out: &mut Vec<(String, RefOr<Schema>)>) {
        for k in KINDS {
            let s = k.result_schema();
            out.push((s.name, s.schema));
            out.extend(s.refs);
        }
    }
}
