//! Schemas of request bodies that are read field by field (so that every wrong
//! field is named) rather than deserialised. `JobRequest` is the body of
//! `POST /v1/jobs` until each kind registers its request type: it requires the
//! member every kind shares and leaves the kind's parameters open.

use std::borrow::Cow;

use utoipa::openapi::schema::{AdditionalProperties, ObjectBuilder, Schema, Type};
use utoipa::openapi::{RefOr, schema::SchemaType};
use utoipa::{PartialSchema, ToSchema};

/// A job: `kind` and that kind's parameters (README.md, "Job kinds").
pub struct JobRequest;

impl PartialSchema for JobRequest {
    fn schema() -> RefOr<Schema> {
        ObjectBuilder::new()
            .description(Some(
                "A job: `kind` and that kind's parameters (README.md, \"Job kinds\").",
            ))
            .property(
                "kind",
                ObjectBuilder::new()
                    .schema_type(SchemaType::new(Type::String))
                    .description(Some(
                        "vectormap, vectormap_stats, fiber_velocity, polytope, \
                         force_monte_carlo, optimum or activation_samples",
                    )),
            )
            .required("kind")
            .additional_properties(Some(AdditionalProperties::FreeForm(true)))
            .into()
    }
}

impl ToSchema for JobRequest {
    fn name() -> Cow<'static, str> {
        Cow::Borrowed("JobRequest")
    }
}
