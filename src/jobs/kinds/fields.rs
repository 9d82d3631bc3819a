//! Request fields shared by several kinds: the direction set, activation
//! limits and unit vectors, as typed request pieces with their conversions
//! to the engines' types.

use std::collections::BTreeMap;

use nalgebra::Vector3;
use serde::{Deserialize, Serialize};
use utoipa::openapi::RefOr;
use utoipa::openapi::schema::{ArrayBuilder, ObjectBuilder, Schema, Type};
use utoipa::{PartialSchema, ToSchema};

use crate::feasibility::ActivationLimits;
use crate::model::fields::{FieldError, Invalid, Reader, child, name_problem};
use crate::sphere::Directions;

/// A 3-vector `[x, y, z]` of finite numbers; directions and normals are
/// normalised (a zero vector is refused).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(transparent)]
pub struct Vec3(pub [f64; 3]);

/// The unit vector of `v` (the request was checked: `v` is finite and non-zero).
pub fn unit(v: Vec3) -> Vector3<f64> {
    let [x, y, z] = v.0;
    crate::sphere::normalised(Vector3::new(x, y, z))
}

/// The array form of a vector.
pub fn array(v: &Vector3<f64>) -> Vec3 {
    Vec3([v.x, v.y, v.z])
}

/// An array schema of `n` numbers within `range`.
pub(crate) fn numbers(n: usize, range: Option<(f64, f64)>) -> RefOr<Schema> {
    let item = ObjectBuilder::new()
        .schema_type(Type::Number)
        .minimum(range.map(|r| r.0))
        .maximum(range.map(|r| r.1));
    ArrayBuilder::new()
        .items(item)
        .min_items(Some(n))
        .max_items(Some(n))
        .into()
}

impl PartialSchema for Vec3 {
    fn schema() -> RefOr<Schema> {
        numbers(3, None)
    }
}

impl ToSchema for Vec3 {}

/// Per-muscle activation limits `{"muscle": [lo, hi]}`, each
/// `0 <= lo <= hi <= 1` (default: none, every muscle in [0, 1]). `[0, 0]`
/// models a lost muscle, `[0.6, 1]` a hypertonic floor, `[0, 0.5]` weakness.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(transparent)]
pub struct LimitsRequest(pub BTreeMap<String, [f64; 2]>);

impl PartialSchema for LimitsRequest {
    fn schema() -> RefOr<Schema> {
        ObjectBuilder::new()
            .schema_type(Type::Object)
            .description(Some(
                "Per-muscle activation limits {\"muscle\": [lo, hi]}, each 0 <= lo <= hi <= 1 (default: none)",
            ))
            .additional_properties(Some(numbers(2, Some((0.0, 1.0)))))
            .into()
    }
}

impl ToSchema for LimitsRequest {}

pub fn limits(l: &Option<LimitsRequest>) -> ActivationLimits {
    ActivationLimits(
        l.iter()
            .flat_map(|l| &l.0)
            .map(|(k, [lo, hi])| (k.clone(), (*lo, *hi)))
            .collect(),
    )
}

/// A set of force directions: exactly one of `fibonacci`, `points` or `circle`
/// (at most 200,000 directions).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(untagged)]
pub enum DirectionsRequest {
    Fibonacci(FibonacciDirections),
    Points(PointDirections),
    Circle(CircleDirections),
}

/// `N` points of the Fibonacci lattice on the unit sphere.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct FibonacciDirections {
    #[schema(minimum = 1, maximum = 200_000)]
    pub fibonacci: usize,
}

/// Listed directions (each normalised).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct PointDirections {
    #[schema(min_items = 1, max_items = 200_000)]
    pub points: Vec<Vec3>,
}

/// `count` directions evenly spaced on the great circle normal to `normal`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct CircleDirections {
    pub circle: Circle,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct Circle {
    #[schema(minimum = 1, maximum = 200_000)]
    pub count: usize,
    pub normal: Vec3,
}

impl DirectionsRequest {
    /// The directions (the request was checked: its vectors are non-zero).
    pub fn directions(&self) -> Directions {
        match self {
            DirectionsRequest::Fibonacci(f) => Directions::fibonacci(f.fibonacci),
            DirectionsRequest::Points(p) => Directions(p.points.iter().map(|&d| unit(d)).collect()),
            DirectionsRequest::Circle(c) => {
                Directions::circle(c.circle.count, &unit(c.circle.normal))
            }
        }
    }

    /// The canonical form of `d`: `fibonacci` when it is that lattice (each
    /// point within `LATTICE_TOLERANCE` of the lattice's, so the lattice sent as
    /// normalised points is recognised despite rounding), else its unit points.
    /// Workers rebuild the directions from this form, so a recognised lattice is
    /// computed exactly as `{"fibonacci": N}`.
    pub fn canonical(d: &Directions) -> Self {
        if d.is_fibonacci() {
            DirectionsRequest::Fibonacci(FibonacciDirections { fibonacci: d.len() })
        } else {
            DirectionsRequest::Points(PointDirections {
                points: d.as_arrays().into_iter().map(Vec3).collect(),
            })
        }
    }
}

/// A name or identifier (a model id, a muscle) without control characters
/// ([`name_problem`]), at `path`.
pub(crate) fn check_name(r: &mut Reader, name: &str, path: &str) {
    if let Some(problem) = name_problem(name) {
        r.error(path, problem);
    }
}

/// A vector whose direction is what counts: finite and non-zero, at `path`.
pub(crate) fn check_direction(r: &mut Reader, v: &Vec3, path: &str) {
    let [x, y, z] = v.0;
    let norm = Vector3::new(x, y, z).norm();
    if !(norm.is_finite() && norm > 1e-12) {
        r.error(path, "expected a non-zero finite 3-vector");
    }
}

impl DirectionsRequest {
    /// How many directions it lists.
    pub fn count(&self) -> usize {
        match self {
            DirectionsRequest::Fibonacci(f) => f.fibonacci,
            DirectionsRequest::Points(p) => p.points.len(),
            DirectionsRequest::Circle(c) => c.circle.count,
        }
    }

    /// What its schema cannot say: listed points and a circle's normal are
    /// non-zero (`path` is the request's `directions`).
    pub fn check(&self, r: &mut Reader, path: &str) {
        match self {
            DirectionsRequest::Fibonacci(_) => {}
            DirectionsRequest::Points(p) => {
                let at = child(path, "points");
                for (k, d) in p.points.iter().enumerate() {
                    check_direction(r, d, &child(&at, k));
                }
            }
            DirectionsRequest::Circle(c) => {
                check_direction(
                    r,
                    &c.circle.normal,
                    &child(&child(path, "circle"), "normal"),
                );
            }
        }
    }
}

impl LimitsRequest {
    /// Each muscle's `[lo, hi]` is ordered and its name has no control
    /// character (`path` is the request's `activation_limits`).
    pub fn check(&self, r: &mut Reader, path: &str) {
        for (name, [lo, hi]) in &self.0 {
            let at = child(path, name);
            check_name(r, name, &at);
            if lo > hi {
                r.error(
                    at,
                    format!("expected [lo, hi] with 0 <= lo <= hi <= 1, found [{lo}, {hi}]"),
                );
            }
        }
    }
}

/// Motion members an error found while fitting may point into.
const MOTION_PATHS: [&str; 9] = [
    "/dofs",
    "/angles",
    "/times",
    "/dt",
    "/moment_arms",
    "/lengths",
    "/force_scales",
    "/passive_forces",
    "/endpoint_jacobians",
];

/// Moves the paths of errors found while fitting a motion to a model to the
/// request field they come from (`/model` or `/motion`), keeping the document
/// path in the message.
pub(crate) fn label_fit_errors(e: Invalid) -> Invalid {
    Invalid(
        e.0.into_iter()
            .map(|f| {
                let field = if f.path.starts_with("/muscles") {
                    "/model"
                } else if MOTION_PATHS.iter().any(|p| f.path.starts_with(p)) {
                    "/motion"
                } else {
                    return f;
                };
                FieldError::new(
                    field,
                    format!("{} at {}: {}", &field[1..], f.path, f.message),
                )
            })
            .collect(),
    )
}
