//! Shared pieces of the job parameters of the polytope, Monte Carlo and optimum
//! kinds: the model id, activation limits, unit vectors and direction sets, each
//! read with the JSON path of every fault.

use std::collections::BTreeMap;

use nalgebra::Vector3;
use serde_json::{Map, Value, json};

use super::problem::ActivationLimits;
use crate::model::fields::{Reader, child};
use crate::sphere::Directions;

/// Reports every member of `obj` not in `allowed` (a `"kind"` member is allowed).
pub fn reject_unknown(r: &mut Reader, obj: &Map<String, Value>, path: &str, allowed: &[&str]) {
    for k in obj.keys() {
        if k != "kind" && !allowed.contains(&k.as_str()) {
            r.error(
                child(path, k),
                format!("unknown parameter (expected one of {})", allowed.join(", ")),
            );
        }
    }
}

/// The required `model` id (a non-empty string).
pub fn model_id(r: &mut Reader, obj: &Map<String, Value>, path: &str) -> Option<String> {
    let v = r.required(obj, "model", path)?;
    r.name(v, &child(path, "model"))
}

/// Optional `activation_limits` `{"muscle": [lo, hi]}` with 0 <= lo <= hi <= 1.
/// Muscle names are checked against the model later, by `ForceProblem::new`
/// (errors at `/activation_limits/<name>`).
pub fn limits(r: &mut Reader, obj: &Map<String, Value>, path: &str) -> Option<ActivationLimits> {
    let p = child(path, "activation_limits");
    let Some(v) = obj.get("activation_limits").filter(|v| !v.is_null()) else {
        return Some(ActivationLimits::default());
    };
    let m = r.object(v, &p)?;
    let mut out = BTreeMap::new();
    for (name, lim) in m {
        let q = child(&p, name);
        let Some(x) = r.vector(lim, &q, Some(2)) else {
            continue;
        };
        if !(0.0 <= x[0] && x[0] <= x[1] && x[1] <= 1.0) {
            r.error(
                &q,
                format!(
                    "expected [lo, hi] with 0 <= lo <= hi <= 1, found [{}, {}]",
                    x[0], x[1]
                ),
            );
            continue;
        }
        out.insert(name.clone(), (x[0], x[1]));
    }
    Some(ActivationLimits(out))
}

/// A non-zero finite 3-vector, normalised.
pub fn unit_vector(r: &mut Reader, v: &Value, path: &str) -> Option<Vector3<f64>> {
    let xs = r.vector(v, path, Some(3))?;
    let d = Vector3::new(xs[0], xs[1], xs[2]);
    let norm = d.norm();
    if !(norm > 1e-12 && norm.is_finite()) {
        r.error(path, "expected a non-zero finite 3-vector");
        return None;
    }
    Some(d / norm)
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

/// Canonical form of a direction set: `{"fibonacci": N}` when the set is the
/// lattice of that size, else `{"points": [...unit vectors...]}`.
pub fn directions_canonical(d: &Directions) -> Value {
    if *d == Directions::fibonacci(d.len()) {
        json!({"fibonacci": d.len()})
    } else {
        json!({"points": d.as_arrays()})
    }
}
