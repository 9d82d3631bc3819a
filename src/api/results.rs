//! The schema of a job's result. Each kind's result layout is its own; until the
//! kinds register their result types here, `JobResult` is a named placeholder:
//! a JSON object whose members README.md describes per kind.

use std::borrow::Cow;

use utoipa::openapi::RefOr;
use utoipa::openapi::schema::{AdditionalProperties, ObjectBuilder, Schema};
use utoipa::{PartialSchema, ToSchema};

/// A job's result as JSON (placeholder until each kind's result type is registered).
pub struct JobResult;

impl PartialSchema for JobResult {
    fn schema() -> RefOr<Schema> {
        ObjectBuilder::new()
            .description(Some(
                "A job's result. Its members depend on the job's kind (README.md, \"Job kinds\"); \
                 every kind's has `provenance`. Placeholder until each kind registers its result type.",
            ))
            .additional_properties(Some(AdditionalProperties::FreeForm(true)))
            .into()
    }
}

impl ToSchema for JobResult {
    fn name() -> Cow<'static, str> {
        Cow::Borrowed("JobResult")
    }
}
