//! The job kinds the service runs (`GET /v1/kinds`), and their request schemas
//! in the OpenAPI document: each kind's request in `components.schemas`, and the
//! `POST /v1/jobs` body a `oneOf` of them discriminated by `kind`.

use axum::Json;
use serde::Serialize;
use serde_json::Value;
use utoipa::ToSchema;
use utoipa::openapi::schema::{Discriminator, ObjectBuilder, OneOfBuilder, Schema, Type};
use utoipa::openapi::{ContentBuilder, OpenApi, Ref, RefOr};

use super::auth::Caller;
use crate::jobs::kinds::KINDS;
use crate::jobs::kinds::kind::{JobKind, NamedSchema, TABLE_FORMATS};

/// One job kind: what to send and what comes back.
#[derive(Debug, Serialize, ToSchema)]
pub(crate) struct KindInfo {
    /// The request's `kind`.
    pub name: &'static str,
    pub summary: &'static str,
    /// Name of the request's schema in the spec's `components.schemas`
    /// (`/openapi.json`).
    pub request_schema: String,
    /// JSON schema of the request body; its references point into the spec's
    /// `components.schemas`.
    #[schema(value_type = Object)]
    pub request: Value,
    /// Name of its JSON result's schema in the spec's `components.schemas`
    /// (`GET /v1/jobs/{id}/result` is one of these, by the job's kind).
    pub result_schema: String,
    /// Values the optional fields take when left out (a default that depends
    /// on the model, such as all its muscles, is not listed).
    #[schema(value_type = Object)]
    pub defaults: Value,
    /// Figures of its results (`GET /v1/jobs/{id}/figures/{name}.svg`).
    pub figures: Vec<&'static str>,
    /// Table forms of its results besides JSON (`?format=`).
    pub tables: Vec<&'static str>,
    /// Whether large jobs are split into chunks that workers share.
    pub(crate) chunked: bool,
}

/// Every job kind.
#[derive(Debug, Serialize, ToSchema)]
pub(crate) struct KindList {
    pub kinds: Vec<KindInfo>,
}

/// The request schema of `kind`, with its `kind` member (the full POST body).
fn job_schema(kind: &dyn JobKind) -> NamedSchema {
    let mut s = kind.request_schema();
    if let RefOr::T(Schema::Object(o)) = &mut s.schema {
        let tag = ObjectBuilder::new()
            .schema_type(Type::String)
            .enum_values(Some([kind.name()]))
            .description(Some("The job kind"));
        o.properties.insert("kind".into(), tag.into());
        o.required.insert(0, "kind".into());
        o.title = Some(kind.name().into());
    }
    s
}

pub(crate) fn kind_info(kind: &dyn JobKind) -> KindInfo {
    let s = job_schema(kind);
    KindInfo {
        name: kind.name(),
        summary: kind.summary(),
        request_schema: s.name,
        request: serde_json::to_value(&s.schema).expect("a schema serialises"),
        result_schema: kind.result_schema().name,
        defaults: kind.defaults(),
        figures: kind.figures().iter().map(|f| f.name).collect(),
        tables: if kind.table().is_some() {
            TABLE_FORMATS.to_vec()
        } else {
            vec![]
        },
        chunked: kind.chunked(),
    }
}

/// The job kinds: each one's request schema, defaults, figures and table forms.
#[utoipa::path(get, path = "/v1/kinds", tag = "jobs",
    responses((status = 200, description = "Every job kind", body = KindList)))]
pub(crate) async fn list_kinds(_caller: Caller) -> Json<KindList> {
    Json(KindList {
        kinds: KINDS.iter().map(|k| kind_info(*k)).collect(),
    })
}

/// Puts every kind's request schema in `components.schemas` and makes the
/// `POST /v1/jobs` body a `oneOf` of them, discriminated by `kind`, with a
/// description listing the kinds.
pub(crate) fn document_kinds(spec: &mut OpenApi) {
    let components = spec.components.get_or_insert_with(Default::default);
    let mut one_of = OneOfBuilder::new();
    let mut discriminator = Discriminator::new("kind");
    for k in KINDS {
        let s = job_schema(*k);
        for (name, schema) in s.refs {
            components.schemas.entry(name).or_insert(schema);
        }
        one_of = one_of.item(Ref::from_schema_name(&s.name));
        discriminator
            .mapping
            .insert(k.name().into(), format!("#/components/schemas/{}", s.name));
        components.schemas.insert(s.name, s.schema);
    }
    let body = one_of.discriminator(Some(discriminator));
    let list: Vec<String> = KINDS
        .iter()
        .map(|k| format!("`{}`: {}", k.name(), k.summary()))
        .collect();
    let description = format!(
        "{{\"kind\": ..., ...parameters}}: one of {} kinds ({}). GET /v1/kinds lists them with their defaults.",
        KINDS.len(),
        list.join("; ")
    );
    let Some(RefOr::T(post)) = spec
        .paths
        .paths
        .get_mut("/v1/jobs")
        .and_then(|p| p.post.as_mut())
        .and_then(|op| op.request_body.as_mut())
    else {
        unreachable!("POST /v1/jobs is documented with an inline body")
    };
    post.description = Some(description);
    post.content.insert(
        "application/json".into(),
        RefOr::T(ContentBuilder::new().schema(Some(body)).build()),
    );
}
