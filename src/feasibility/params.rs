//! Shared pieces of the job parameters of the polytope, Monte Carlo and optimum
//! kinds: the model id, activation limits, unit vectors and direction sets, each
//! read with the JSON path of every fault.

use serde_json::{Map, Value};

use super::problem::ActivationLimits;
use crate::model::fields::{Reader, child};
use crate::sphere::Directions;

/// Reports every member of `obj` not in `allowed` or `kind`, with the nearest
/// allowed name as a suggestion (`Reader::reject_unknown`).
pub fn reject_unknown(r: &mut Reader, obj: &Map<String, Value>, path: &str, allowed: &[&str]) {
    let mut with_kind = allowed.to_vec();
    if path.is_empty() {
        with_kind.push("kind");
    }
    r.reject_unknown(obj, path, &with_kind);
}

/// The required `model` id (a non-empty string).
pub fn model_id(r: &mut Reader, obj: &Map<String, Value>, path: &str) -> Option<String> {
    let v = r.required(obj, "model", path)?;
    r.name(v, &child(path, "model"))
}

/// Optional `activation_limits` `{"muscle": [lo, hi]}` (see `ActivationLimits::read`).
pub fn limits(r: &mut Reader, obj: &Map<String, Value>, path: &str) -> Option<ActivationLimits> {
    match obj.get("activation_limits").filter(|v| !v.is_null()) {
        None => Some(ActivationLimits::default()),
        Some(v) => ActivationLimits::read(r, v, &child(path, "activation_limits")),
    }
}

/// The required `directions` member, parsed by `Directions::from_value`.
pub fn directions(r: &mut Reader, obj: &Map<String, Value>, path: &str) -> Option<Directions> {
    let v = r.required(obj, "directions", path)?;
    match Directions::from_value(v, &child(path, "directions")) {
        Ok(d) => Some(d),
        Err(e) => {
            for fe in e.0 {
                r.error(fe.path, fe.message);
            }
            None
        }
    }
}

/// Optional `seed`: an unsigned 64-bit integer (default 1).
pub fn seed(r: &mut Reader, obj: &Map<String, Value>, path: &str) -> Option<u64> {
    match obj.get("seed") {
        None | Some(Value::Null) => Some(1),
        Some(s) => s.as_u64().or_else(|| {
            r.error(
                child(path, "seed"),
                "expected an integer from 0 to 18446744073709551615",
            );
            None
        }),
    }
}
