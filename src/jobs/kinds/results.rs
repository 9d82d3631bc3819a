//! Parts of the kinds' result schemas that several kinds share: the
//! provenance every result carries and histograms (direction statuses are
//! [`crate::feasibility::vectormap::DirectionStatus`]).
//!
//! These types describe the JSON the kinds' writers produce (they are never
//! built: the writers stream or store the JSON); `tests/kinds.rs` validates
//! served results of every kind against the published schemas, so the two
//! cannot drift apart. Numbers are JSON numbers; a value that is not finite
//! (NaN: no value, e.g. the bound of an infeasible direction) is written as
//! `null`, hence the nullable items.

use std::borrow::Cow;
use std::marker::PhantomData;

use utoipa::openapi::schema::Schema;
use utoipa::openapi::{Ref, RefOr};
use utoipa::{PartialSchema, ToSchema};

/// The served result of a kind whose writer serialises an engine type `T`:
/// `T`'s object schema with the `provenance` member added, named
/// `{T}Result`. The writer and the schema share `T`, so one type describes
/// both.
pub(crate) struct WithProvenance<T>(PhantomData<T>);

impl<T: ToSchema> PartialSchema for WithProvenance<T> {
    fn schema() -> RefOr<Schema> {
        let mut schema = T::schema();
        let RefOr::T(Schema::Object(o)) = &mut schema else {
            panic!("{} has no object schema", T::name());
        };
        o.properties.insert(
            "provenance".into(),
            Ref::from_schema_name(Provenance::name()).into(),
        );
        o.required.push("provenance".into());
        schema
    }
}

impl<T: ToSchema> ToSchema for WithProvenance<T> {
    fn name() -> Cow<'static, str> {
        format!("{}Result", T::name()).into()
    }

    fn schemas(schemas: &mut Vec<(String, RefOr<Schema>)>) {
        T::schemas(schemas);
        schemas.push((Provenance::name().into(), Provenance::schema()));
        Provenance::schemas(schemas);
    }
}

/// A pair of numbers: a point `[u, v]` in a plane's coordinates, or a
/// breakpoint `[alpha, activation]` (schema only).
pub(crate) struct Vec2;

impl PartialSchema for Vec2 {
    fn schema() -> RefOr<Schema> {
        super::fields::numbers(2, None)
    }
}

impl ToSchema for Vec2 {}

/// Three vertex indices `[i, j, k]` of a triangle (schema only).
pub(crate) struct Triangle;

impl PartialSchema for Triangle {
    fn schema() -> RefOr<Schema> {
        use utoipa::openapi::schema::{ArrayBuilder, ObjectBuilder, Type};
        let index = ObjectBuilder::new()
            .schema_type(Type::Integer)
            .minimum(Some(0));
        ArrayBuilder::new()
            .items(index)
            .min_items(Some(3))
            .max_items(Some(3))
            .into()
    }
}

impl ToSchema for Triangle {}

/// Where a result comes from: the job, its canonical parameters, the engine
/// and how it ran.
#[derive(ToSchema)]
#[serde(deny_unknown_fields)]
pub struct Provenance {
    /// The job's id (content-derived from `params` and `engine_revision`).
    pub job: String,
    /// The job's kind.
    pub kind: String,
    /// The canonical parameters: the request with its defaults filled in
    /// (model and motion ids are content hashes); its members are those of
    /// the kind's request schema.
    #[schema(value_type = Object)]
    pub params: serde_json::Value,
    /// The service's version (Cargo package version).
    pub service_version: String,
    /// The engine revision; a new one gives every job a new id.
    pub engine_revision: u32,
    /// Rayon threads of the process that computed it.
    pub threads: u32,
    pub timings: Timings,
    /// The LP solver and its settings, where LPs are solved: `name` (`simplex`
    /// or `clarabel`), `method` and the tolerances that solver has (they
    /// differ between the solvers).
    #[schema(value_type = Option<Object>)]
    pub solver: Option<serde_json::Value>,
    /// LPs solved (sweep kinds).
    pub lp_count: Option<u64>,
    /// Bounds found without an LP (sweep kinds): known to be at a limit, or on the
    /// optimal face near maximal force (closed form).
    pub implied_bounds: Option<u64>,
    /// LPs the fast solver handed to the reference solver (sweep kinds).
    pub fallbacks: Option<u64>,
    /// The sampler's settings (`activation_samples`): the walk, its start,
    /// burn-in, thinning, chains, random streams and roundings, described in
    /// words and numbers that follow the sampler's method.
    #[schema(value_type = Option<Object>)]
    pub sampler: Option<serde_json::Value>,
}

/// How long the computation took.
#[derive(ToSchema)]
#[serde(deny_unknown_fields)]
pub struct Timings {
    /// CPU-bound compute time, s (summed over chunks for a split job).
    pub compute_s: f64,
}

/// A histogram: `counts[i]` values in [`edges[i]`, `edges[i + 1]`).
#[derive(ToSchema)]
#[serde(deny_unknown_fields)]
pub struct Histogram {
    /// Bin edges, (bins + 1).
    pub edges: Vec<f64>,
    /// Values per bin, (bins).
    pub counts: Vec<u64>,
}
