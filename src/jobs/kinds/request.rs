//! Reading a job request into its kind's typed request, each field declared
//! once: the request type and its schema attributes (`#[schema(minimum = ..,
//! maximum = ..)]`, `deny_unknown_fields`, ...) are the one statement of its
//! members, types, ranges and lengths. [`read_request`] checks a body against
//! that published schema, collecting every fault with its JSON path (unknown
//! members with the nearest valid name, missing members, wrong types, numbers
//! and lengths out of range), then serde reads it into the type, and the
//! type's [`Validate`] adds what a schema does not say (rules across fields,
//! names without control characters, non-zero vectors). Checks that need the
//! inputs (a muscle the model lacks) stay in the kind's `prepare`.

use std::collections::BTreeMap;

use serde::de::DeserializeOwned;
use serde_json::{Map, Value};

use super::kind::NamedSchema;
use crate::model::fields::{Invalid, Reader, child, json_kind, suggestion};

/// What a request's schema cannot say, checked after it parsed.
pub trait Validate {
    /// Records every fault, with its path, in `r`.
    fn validate(&self, _r: &mut Reader) {}
}

/// Checks `body` against `T`'s schema (every fault), reads it into `T`, and
/// runs `T::validate` (every fault).
pub fn read_request<T: DeserializeOwned + utoipa::ToSchema + Validate>(
    body: &Map<String, Value>,
) -> Result<T, Invalid> {
    let value = Value::Object(body.clone());
    let schemas = Schemas::of::<T>();
    let mut r = Reader::new();
    schemas.check(&value, &schemas.root, "", &mut r);
    r.finish(())?;
    let req: T = serde_path_to_error::deserialize(value).map_err(|e| {
        let path = e.path().to_string();
        let pointer = if path == "." {
            String::new()
        } else {
            format!("/{}", path.replace('.', "/"))
        };
        Invalid::one(pointer, e.into_inner().to_string())
    })?;
    let mut r = Reader::new();
    req.validate(&mut r);
    r.finish(req)
}

/// A request's schema as JSON, with the schemas it refers to by name.
struct Schemas {
    root: Value,
    named: BTreeMap<String, Value>,
}

impl Schemas {
    fn of<T: utoipa::ToSchema>() -> Self {
        let s = NamedSchema::of::<T>();
        let json = |s| serde_json::to_value(s).expect("a schema serialises");
        Schemas {
            root: json(&s.schema),
            named: s.refs.iter().map(|(n, s)| (n.clone(), json(s))).collect(),
        }
    }

    /// `s` with its `$ref` followed.
    fn resolve<'a>(&'a self, s: &'a Value) -> &'a Value {
        match s.get("$ref").and_then(Value::as_str) {
            Some(r) => {
                let name = r.rsplit('/').next().unwrap_or(r);
                self.named.get(name).map_or(s, |t| self.resolve(t))
            }
            None => s,
        }
    }

    /// Records every way `v` (at `path`) departs from schema `s`.
    fn check(&self, v: &Value, s: &Value, path: &str, r: &mut Reader) {
        let s = self.resolve(s);
        if let Some(branches) = s.get("oneOf").or_else(|| s.get("anyOf")) {
            return self.one_of(
                v,
                branches.as_array().map_or(&[][..], Vec::as_slice),
                path,
                r,
            );
        }
        if let Some(types) = types(s)
            && !types.iter().any(|t| admits(t, v))
        {
            let wanted: Vec<&str> = types
                .iter()
                .filter(|t| **t != "null")
                .map(|t| article(t))
                .collect();
            r.error(
                path,
                format!("expected {}, found {}", wanted.join(" or "), json_kind(v)),
            );
            return;
        }
        if let Some(allowed) = s.get("enum").and_then(Value::as_array)
            && !v.is_null()
            && !allowed.contains(v)
        {
            let list: Vec<String> = allowed.iter().map(Value::to_string).collect();
            r.error(
                path,
                format!("expected one of {}, found {v}", list.join(", ")),
            );
            return;
        }
        match v {
            Value::Number(_) => self.number(v, s, path, r),
            Value::Array(items) => self.array(items, s, path, r),
            Value::Object(members) => self.object(members, s, path, r),
            _ => {}
        }
    }

    fn number(&self, v: &Value, s: &Value, path: &str, r: &mut Reader) {
        let x = v.as_f64().unwrap_or(f64::NAN);
        let bound = |key: &str| s.get(key).and_then(Value::as_f64);
        let (lo, lo_open) = match (bound("minimum"), bound("exclusiveMinimum")) {
            (_, Some(e)) => (Some(e), true),
            (m, None) => (m, false),
        };
        let (hi, hi_open) = match (bound("maximum"), bound("exclusiveMaximum")) {
            (_, Some(e)) => (Some(e), true),
            (m, None) => (m, false),
        };
        let above = lo.is_none_or(|lo| if lo_open { x > lo } else { x >= lo });
        let below = hi.is_none_or(|hi| if hi_open { x < hi } else { x <= hi });
        if above && below {
            return;
        }
        let n = |b: f64| {
            if b.fract() == 0.0 && b.abs() < 1e15 {
                format!("{}", b as i64)
            } else {
                format!("{b}")
            }
        };
        let range = match (lo, hi) {
            (Some(lo), Some(hi)) => format!(
                "in {}{}, {}{}",
                if lo_open { "(" } else { "[" },
                n(lo),
                n(hi),
                if hi_open { ")" } else { "]" }
            ),
            (Some(lo), None) if lo_open => format!("greater than {}", n(lo)),
            (Some(lo), None) => format!("at least {}", n(lo)),
            (None, Some(hi)) if hi_open => format!("less than {}", n(hi)),
            (None, Some(hi)) => format!("at most {}", n(hi)),
            (None, None) => unreachable!("a number without bounds is in range"),
        };
        let what = if types(s).is_some_and(|t| t.contains(&"integer")) {
            "a whole number"
        } else {
            "a number"
        };
        r.error(path, format!("expected {what} {range}, found {v}"));
    }

    fn array(&self, items: &[Value], s: &Value, path: &str, r: &mut Reader) {
        let count = |key: &str| s.get(key).and_then(Value::as_u64).map(|n| n as usize);
        let (min, max) = (count("minItems"), count("maxItems"));
        let n = items.len();
        if min.is_some_and(|m| n < m) || max.is_some_and(|m| n > m) {
            let wanted = match (min, max) {
                (Some(a), Some(b)) if a == b => format!("{a}"),
                (Some(a), Some(b)) => format!("{a} to {b}"),
                (Some(a), None) => format!("at least {a}"),
                (None, Some(b)) => format!("at most {b}"),
                (None, None) => unreachable!("a count without limits is in range"),
            };
            r.error(path, format!("expected {wanted} items, found {n}"));
            return;
        }
        if let Some(item) = s.get("items") {
            for (i, v) in items.iter().enumerate() {
                self.check(v, item, &child(path, i), r);
            }
        }
    }

    fn object(&self, members: &Map<String, Value>, s: &Value, path: &str, r: &mut Reader) {
        let empty = Map::new();
        let props = s
            .get("properties")
            .and_then(Value::as_object)
            .unwrap_or(&empty);
        let names: Vec<&str> = props.keys().map(String::as_str).collect();
        for key in s
            .get("required")
            .and_then(Value::as_array)
            .into_iter()
            .flatten()
        {
            let key = key.as_str().unwrap_or("");
            // A required member given as null is missing (no required member is nullable).
            if members.get(key).is_none_or(Value::is_null) {
                r.error(child(path, key), "required field is missing");
            }
        }
        let extra = s.get("additionalProperties");
        for (key, v) in members {
            let at = child(path, key);
            match (props.get(key), extra) {
                (Some(p), _) => {
                    let required = s["required"]
                        .as_array()
                        .is_some_and(|a| a.contains(&Value::from(key.as_str())));
                    if !(required && v.is_null()) {
                        self.check(v, p, &at, r);
                    }
                }
                (None, Some(Value::Bool(false))) => {
                    let hint = suggestion(key, &names)
                        .map(|s| format!("did you mean {s:?}? "))
                        .unwrap_or_default();
                    r.error(
                        at,
                        format!(
                            "unknown field {key:?}; {hint}expected one of {}",
                            names.join(", ")
                        ),
                    );
                }
                (None, Some(each)) if each.is_object() => self.check(v, each, &at, r),
                (None, _) => {}
            }
        }
    }

    /// `v` against a `oneOf`: fine when a branch takes it; otherwise the
    /// faults of the branch it is closest to (of its JSON type and, for an
    /// object, sharing the most members), or the types the branches take.
    fn one_of(&self, v: &Value, branches: &[Value], path: &str, r: &mut Reader) {
        // The closest branch so far: the members it shares with `v`, and its faults.
        let mut best: Option<(usize, Reader)> = None;
        let mut kinds: Vec<&str> = vec![];
        // The members of the branches that are objects of fixed members.
        let mut members: Vec<&str> = vec![];
        for b in branches {
            let b = self.resolve(b);
            let bt = branch_types(b);
            for t in bt.iter().filter(|t| **t != "null").map(|t| article(t)) {
                if !kinds.contains(&t) {
                    kinds.push(t);
                }
            }
            let props = b.get("properties").and_then(Value::as_object);
            members.extend(props.into_iter().flat_map(|p| p.keys().map(String::as_str)));
            if !bt.iter().any(|t| admits(t, v)) {
                continue;
            }
            let mut scratch = Reader::new();
            self.check(v, b, path, &mut scratch);
            if !scratch.has_errors() {
                return;
            }
            let shared = match (v, props) {
                (Value::Object(m), Some(p)) => m.keys().filter(|k| p.contains_key(*k)).count(),
                _ => 0,
            };
            if best.as_ref().is_none_or(|(s, _)| shared > *s) {
                best = Some((shared, scratch));
            }
        }
        let fixed = branches
            .iter()
            .filter(|b| self.resolve(b).get("properties").is_some())
            .count();
        match best {
            // An object naming no member of a union of fixed-member objects:
            // say which members the union takes.
            Some((0, _)) if v.is_object() && fixed > 1 => {
                let hint = v
                    .as_object()
                    .into_iter()
                    .flat_map(|m| m.keys())
                    .find_map(|k| {
                        suggestion(k, &members).map(|s| format!("; did you mean {s:?} for {k:?}?"))
                    })
                    .unwrap_or_default();
                r.error(
                    path,
                    format!(
                        "expected an object with exactly one of {}{hint}",
                        members.join(", ")
                    ),
                );
            }
            Some((_, scratch)) => {
                if let Err(Invalid(faults)) = scratch.finish(()) {
                    for f in faults {
                        r.error(f.path, f.message);
                    }
                }
            }
            None => r.error(
                path,
                format!("expected {}, found {}", kinds.join(" or "), json_kind(v)),
            ),
        }
    }
}

/// The JSON types a schema states (`"type": "number"` or `["number", "null"]`).
fn types(s: &Value) -> Option<Vec<&str>> {
    match s.get("type")? {
        Value::String(t) => Some(vec![t.as_str()]),
        Value::Array(ts) => Some(ts.iter().filter_map(Value::as_str).collect()),
        _ => None,
    }
}

/// The JSON types a branch of a `oneOf` takes: stated, or implied by its
/// members, items or values.
fn branch_types(s: &Value) -> Vec<&str> {
    if let Some(t) = types(s) {
        return t;
    }
    if s.get("properties").is_some() || s.get("additionalProperties").is_some() {
        return vec!["object"];
    }
    if s.get("items").is_some() {
        return vec!["array"];
    }
    vec!["object", "array", "string", "number", "boolean", "null"]
}

/// Whether JSON type `t` takes `v` (an integer is a number with no fraction
/// that serde reads as one).
fn admits(t: &str, v: &Value) -> bool {
    match t {
        "null" => v.is_null(),
        "boolean" => v.is_boolean(),
        "string" => v.is_string(),
        "number" => v.is_number(),
        "integer" => v.is_u64() || v.is_i64(),
        "array" => v.is_array(),
        "object" => v.is_object(),
        _ => true,
    }
}

fn article(t: &str) -> &'static str {
    match t {
        "boolean" => "a boolean",
        "string" => "a string",
        "number" => "a number",
        "integer" => "a whole number",
        "array" => "an array",
        "object" => "an object",
        _ => "null",
    }
}

#[cfg(test)]
mod tests {
    use serde_json::{Value, json};

    use super::*;
    use crate::jobs::kinds::{activation_samples, vectormap, vectormap_stats};

    /// The (path, message) of every fault `body` has as a request of type `T`.
    fn faults<T: DeserializeOwned + utoipa::ToSchema + Validate>(
        body: Value,
    ) -> Vec<(String, String)> {
        let Value::Object(m) = body else {
            panic!("an object")
        };
        match read_request::<T>(&m) {
            Ok(_) => vec![],
            Err(Invalid(f)) => f.into_iter().map(|f| (f.path, f.message)).collect(),
        }
    }

    fn paths(f: &[(String, String)]) -> Vec<&str> {
        f.iter().map(|(p, _)| p.as_str()).collect()
    }

    /// Every shape fault of a body at once, each at its path, from the one
    /// declaration of the request: its type and schema attributes.
    #[test]
    fn every_shape_fault_is_named_with_its_path() {
        let f = faults::<vectormap::Request>(json!({
            "model": 7, "directions": {"fibonacci": 0}, "alphas": [0.5, 1.5],
            "alpha_mn": 0.5, "solver": "quick", "activation_limits": {"sol": [0.2]}
        }));
        assert_eq!(
            paths(&f),
            [
                "/activation_limits/sol",
                "/alpha_mn",
                "/alphas/1",
                "/directions/fibonacci",
                "/model",
                "/solver"
            ],
            "{f:?}"
        );
        let msg = |p: &str| f.iter().find(|(q, _)| q == p).unwrap().1.clone();
        assert!(
            msg("/alpha_mn").contains("did you mean \"alpha_min\""),
            "{f:?}"
        );
        assert_eq!(msg("/alphas/1"), "expected a number in (0, 1], found 1.5");
        assert_eq!(
            msg("/directions/fibonacci"),
            "expected a whole number in [1, 200000], found 0"
        );
        assert_eq!(msg("/model"), "expected a string, found a number");
        assert!(msg("/solver").contains("\"fast\", \"reference\""), "{f:?}");
        assert_eq!(msg("/activation_limits/sol"), "expected 2 items, found 1");
    }

    /// Missing members (null counts as missing), lists beyond their limits,
    /// and a `directions` object naming no set.
    #[test]
    fn missing_members_lengths_and_unions() {
        let f =
            faults::<vectormap::Request>(json!({"model": null, "directions": {"fibonaci": 10}}));
        assert_eq!(paths(&f), ["/model", "/directions"], "{f:?}");
        assert_eq!(f[0].1, "required field is missing");
        assert!(
            f[1].1.contains("exactly one of fibonacci, points, circle")
                && f[1].1.contains("did you mean \"fibonacci\""),
            "{f:?}"
        );
        let alphas: Vec<f64> = (1..=102).map(|i| i as f64 / 102.0).collect();
        let f = faults::<vectormap::Request>(
            json!({"model": "m", "directions": {"fibonacci": 10}, "alphas": alphas}),
        );
        assert_eq!(
            f,
            [(
                "/alphas".into(),
                "expected at most 101 items, found 102".into()
            )]
        );
        let f = faults::<vectormap_stats::Request>(
            json!({"models": ["a"], "directions": {"points": [[1, 0, 0], [1, 2]]}}),
        );
        assert_eq!(paths(&f), ["/directions/points/1", "/models"], "{f:?}");
    }

    /// Once the shape holds, what only the typed request can tell: zero
    /// vectors, repeated models, fields that exclude each other.
    #[test]
    fn rules_beyond_the_schema_are_checked_on_the_typed_request() {
        let f = faults::<vectormap::Request>(json!({"model": "m",
            "directions": {"points": [[1, 0, 0], [0, 0, 0]]}, "alpha_min": 0.6,
            "activation_limits": {"sol": [0.8, 0.2]}, "muscles": ["a\u{7}"]}));
        assert_eq!(
            paths(&f),
            [
                "/directions/points/1",
                "/alpha_min",
                "/muscles/0",
                "/activation_limits/sol"
            ],
            "{f:?}"
        );
        let f = faults::<vectormap_stats::Request>(
            json!({"models": ["a", "b", "a"], "directions": {"circle": {"count": 4, "normal": [0, 0, 0]}}}),
        );
        assert_eq!(
            paths(&f),
            ["/models/2", "/directions/circle/normal"],
            "{f:?}"
        );
        let f = faults::<activation_samples::Request>(json!({"model": "m", "alpha": 0.5,
            "tasks": [{"direction": [1, 0, 0], "alpha": 0.5}], "samples": 5, "chains": 4}));
        assert_eq!(paths(&f), ["/alpha", "/samples"], "{f:?}");
        assert!(
            faults::<activation_samples::Request>(
                json!({"model": "m", "direction": [0, 1, 0], "alpha": 0.9})
            )
            .is_empty()
        );
    }
}
