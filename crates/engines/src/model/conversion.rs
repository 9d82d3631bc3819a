//! The `conversion` member of models and motions (FORMAT.md, extension): what a
//! converter found in the source model and what it did about it, structured so
//! that a reader (and the service) can act on it. `source` stays free text.
//!
//! ```json
//! "conversion": {
//!   "moment_arms": "opensim",
//!   "moment_arm_tolerance": 0.0001,
//!   "moment_arm_disagreements": [{"muscle": "BIClong", "dof": "r_elbow_flex",
//!                                 "compute_moment_arm": 0.0412, "path_derivative": 0.0401}],
//!   "excluded": {"ECU_post-surgery": "a variant of ECU_pre-surgery ...", "reserve": "a CoordinateActuator, not a muscle"},
//!   "variants": [{"muscles": ["ECU_pre-surgery", "ECU_post-surgery"], "kept": ["ECU_pre-surgery"]}],
//!   "uncovered": {"FPL": ["elbow_flexion", "cmc_flexion"]},
//!   "variable_path_points": {"med_gas_r": [{"point": "med_gas_r-P2", "kind": "conditional"}]},
//!   "out_of_range": [{"coordinate": "knee_angle_r", "value": 12.0, "range": [-120, 10]}],
//!   "warnings": ["..."]
//! }
//! ```
//!
//! In a motion, a disagreement and an out-of-range coordinate also name the
//! frames (`frames`, with one value per frame in `compute_moment_arm`,
//! `path_derivative` and `value`), and `path_switches` lists the intervals
//! where a muscle's length changes by more than its moment arms explain:
//! `[{"muscle", "interval", "length_change", "moment_arm_estimate"}]` (m),
//! with `path_switch_tolerance` (m). Every member is optional; unknown members
//! are refused like any misspelt field. The value is kept as given (its
//! canonical bytes sort keys and spell numbers one way), so it travels with the
//! model's content and id.

use serde_json::{Map, Value};

use super::fields::{Reader, child};
use super::limits::MAX_POSTURES;

/// Members of a model's `conversion`.
pub const MODEL_CONVERSION_FIELDS: [&str; 9] = [
    "moment_arms",
    "moment_arm_tolerance",
    "moment_arm_disagreements",
    "excluded",
    "variants",
    "uncovered",
    "variable_path_points",
    "out_of_range",
    "warnings",
];

/// Members of a motion's `conversion` besides a model's.
pub const MOTION_ONLY_CONVERSION_FIELDS: [&str; 2] = ["path_switches", "path_switch_tolerance"];

/// Most entries in one list or map of a `conversion` (the HTTP body limit
/// bounds the whole document as well).
pub const MAX_CONVERSION_ENTRIES: usize = 100_000;

/// The `moment_arms` choices: which of OpenSim's two moment arms R holds.
pub const MOMENT_ARM_SOURCES: [&str; 2] = ["opensim", "path"];

/// Whether the document is a model (one posture) or a motion (frames).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Of {
    Model,
    Motion,
}

/// Validates the optional `conversion` member of `obj` (errors go to `r`);
/// the value as given, None when absent or null.
pub fn read(r: &mut Reader, obj: &Map<String, Value>, of: Of) -> Option<Value> {
    let v = obj.get("conversion").filter(|v| !v.is_null())?;
    let c = r.object(v, "/conversion")?;
    let extra: &[&str] = match of {
        Of::Model => &[],
        Of::Motion => &MOTION_ONLY_CONVERSION_FIELDS,
    };
    let fields: Vec<&str> = MODEL_CONVERSION_FIELDS
        .iter()
        .chain(extra)
        .copied()
        .collect();
    r.reject_unknown(c, "/conversion", &fields);
    let at = |k: &str| child("/conversion", k);
    if let Some(v) = c.get("moment_arms")
        && let Some(s) = r.string(v, &at("moment_arms"))
        && !MOMENT_ARM_SOURCES.contains(&s.as_str())
    {
        r.error(
            at("moment_arms"),
            format!(
                "expected one of {}, found {s:?}",
                MOMENT_ARM_SOURCES.join(", ")
            ),
        );
    }
    for key in ["moment_arm_tolerance", "path_switch_tolerance"] {
        if let Some(v) = c.get(key) {
            r.number_where(v, &at(key), "> 0 (m)", |x| x > 0.0);
        }
    }
    if let Some(v) = c.get("moment_arm_disagreements") {
        let path = at("moment_arm_disagreements");
        each(r, v, &path, |r, e, p| disagreement(r, e, p, of));
    }
    if let Some(v) = c.get("excluded") {
        entries(r, v, &at("excluded"), |r, e, p| {
            r.text(e, p);
        });
    }
    if let Some(v) = c.get("variants") {
        each(r, v, &at("variants"), |r, e, p| {
            let Some(o) = r.object(e, p) else { return };
            r.reject_unknown(o, p, &["muscles", "kept"]);
            for k in ["muscles", "kept"] {
                match o.get(k) {
                    Some(v) => names(r, v, &child(p, k)),
                    None => r.error(child(p, k), "required field is missing"),
                }
            }
        });
    }
    if let Some(v) = c.get("uncovered") {
        entries(r, v, &at("uncovered"), names);
    }
    if let Some(v) = c.get("variable_path_points") {
        entries(r, v, &at("variable_path_points"), |r, e, p| {
            each(r, e, p, |r, pt, p| {
                let Some(o) = r.object(pt, p) else { return };
                r.reject_unknown(o, p, &["point", "kind"]);
                if let Some(v) = r.required(o, "point", p) {
                    r.name(v, &child(p, "point"));
                }
                if let Some(v) = r.required(o, "kind", p)
                    && let Some(s) = r.string(v, &child(p, "kind"))
                    && !["conditional", "moving"].contains(&s.as_str())
                {
                    r.error(
                        child(p, "kind"),
                        format!("expected conditional or moving, found {s:?}"),
                    );
                }
            })
        });
    }
    if let Some(v) = c.get("out_of_range") {
        each(r, v, &at("out_of_range"), |r, e, p| {
            out_of_range(r, e, p, of)
        });
    }
    if let Some(v) = c.get("warnings") {
        each(r, v, &at("warnings"), |r, e, p| {
            r.text(e, p);
        });
    }
    if let Some(v) = c.get("path_switches") {
        each(r, v, &at("path_switches"), |r, e, p| {
            let Some(o) = r.object(e, p) else { return };
            let keys = ["muscle", "interval", "length_change", "moment_arm_estimate"];
            r.reject_unknown(o, p, &keys);
            if let Some(v) = r.required(o, "muscle", p) {
                r.name(v, &child(p, "muscle"));
            }
            if let Some(v) = r.required(o, "interval", p) {
                r.count(v, &child(p, "interval"), 0, MAX_POSTURES as u64 - 2);
            }
            for k in &keys[2..] {
                if let Some(v) = r.required(o, k, p) {
                    r.number(v, &child(p, k));
                }
            }
        });
    }
    Some(v.clone())
}

/// One `moment_arm_disagreements` entry: `{muscle, dof, compute_moment_arm,
/// path_derivative}` (numbers at the posture), in a motion with `frames` and
/// one number per frame in each.
fn disagreement(r: &mut Reader, v: &Value, p: &str, of: Of) {
    let Some(o) = r.object(v, p) else { return };
    let keys: &[&str] = match of {
        Of::Model => &["muscle", "dof", "compute_moment_arm", "path_derivative"],
        Of::Motion => &[
            "muscle",
            "dof",
            "frames",
            "compute_moment_arm",
            "path_derivative",
        ],
    };
    r.reject_unknown(o, p, keys);
    for k in ["muscle", "dof"] {
        if let Some(v) = r.required(o, k, p) {
            r.name(v, &child(p, k));
        }
    }
    let n = match of {
        Of::Model => None,
        Of::Motion => r
            .required(o, "frames", p)
            .and_then(|v| frames(r, v, &child(p, "frames"))),
    };
    for k in ["compute_moment_arm", "path_derivative"] {
        let Some(v) = r.required(o, k, p) else {
            continue;
        };
        match of {
            Of::Model => {
                r.number(v, &child(p, k));
            }
            Of::Motion => {
                r.vector(v, &child(p, k), n);
            }
        }
    }
}

/// One `out_of_range` entry: `{coordinate, value, range: [min, max]}`, in a
/// motion with `frames` and one value per frame.
fn out_of_range(r: &mut Reader, v: &Value, p: &str, of: Of) {
    let Some(o) = r.object(v, p) else { return };
    let keys: &[&str] = match of {
        Of::Model => &["coordinate", "value", "range"],
        Of::Motion => &["coordinate", "frames", "value", "range"],
    };
    r.reject_unknown(o, p, keys);
    if let Some(v) = r.required(o, "coordinate", p) {
        r.name(v, &child(p, "coordinate"));
    }
    if let Some(v) = r.required(o, "range", p)
        && let Some(x) = r.vector(v, &child(p, "range"), Some(2))
        && x[0] > x[1]
    {
        r.error(child(p, "range"), "expected [min, max] with min <= max");
    }
    match of {
        Of::Model => {
            if let Some(v) = r.required(o, "value", p) {
                r.number(v, &child(p, "value"));
            }
        }
        Of::Motion => {
            let n = r
                .required(o, "frames", p)
                .and_then(|v| frames(r, v, &child(p, "frames")));
            if let Some(v) = r.required(o, "value", p) {
                r.vector(v, &child(p, "value"), n);
            }
        }
    }
}

/// A non-empty array of distinct, increasing frame indices; its length.
fn frames(r: &mut Reader, v: &Value, p: &str) -> Option<usize> {
    let items = r.array(v, p)?;
    if items.is_empty() || items.len() > MAX_POSTURES {
        r.error(p, format!("expected 1 to {MAX_POSTURES} frame indices"));
        return None;
    }
    let mut last = None;
    for (i, x) in items.iter().enumerate() {
        let k = r.count(x, &child(p, i), 0, MAX_POSTURES as u64 - 1)?;
        if last.is_some_and(|l| k <= l) {
            r.error(child(p, i), "frame indices must be strictly increasing");
            return None;
        }
        last = Some(k);
    }
    Some(items.len())
}

/// An array of at most [`MAX_CONVERSION_ENTRIES`] items, each checked by `item`.
fn each(r: &mut Reader, v: &Value, path: &str, mut item: impl FnMut(&mut Reader, &Value, &str)) {
    let Some(items) = r.array(v, path) else {
        return;
    };
    if items.len() > MAX_CONVERSION_ENTRIES {
        r.error(
            path,
            format!("at most {MAX_CONVERSION_ENTRIES} entries are accepted"),
        );
        return;
    }
    for (i, x) in items.iter().enumerate() {
        item(r, x, &child(path, i));
    }
}

/// An object of at most [`MAX_CONVERSION_ENTRIES`] members keyed by a name,
/// each value checked by `item`.
fn entries(r: &mut Reader, v: &Value, path: &str, mut item: impl FnMut(&mut Reader, &Value, &str)) {
    let Some(o) = r.object(v, path) else { return };
    if o.len() > MAX_CONVERSION_ENTRIES {
        r.error(
            path,
            format!("at most {MAX_CONVERSION_ENTRIES} entries are accepted"),
        );
        return;
    }
    for (k, x) in o {
        let p = child(path, k);
        r.name(&Value::String(k.clone()), &p);
        item(r, x, &p);
    }
}

/// An array of names.
fn names(r: &mut Reader, v: &Value, path: &str) {
    each(r, v, path, |r, x, p| {
        r.name(x, p);
    });
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::Invalid;
    use serde_json::json;

    fn check(v: Value, of: Of) -> Result<Option<Value>, Vec<String>> {
        let mut r = Reader::new();
        let obj = json!({ "conversion": v });
        let out = read(&mut r, obj.as_object().unwrap(), of);
        r.finish(out)
            .map_err(|Invalid(e)| e.into_iter().map(|e| e.path).collect())
    }

    fn model_example() -> Value {
        json!({
            "moment_arms": "opensim", "moment_arm_tolerance": 1e-4,
            "moment_arm_disagreements": [{"muscle": "a", "dof": "q", "compute_moment_arm": 0.02,
                                          "path_derivative": 0.01}],
            "excluded": {"b": "appliesForce is false"},
            "variants": [{"muscles": ["a", "a_post"], "kept": ["a"]}],
            "uncovered": {"a": ["elbow"]},
            "variable_path_points": {"a": [{"point": "a-P2", "kind": "conditional"}]},
            "out_of_range": [{"coordinate": "q", "value": 12.5, "range": [-90, 10]}],
            "warnings": ["two\nlines"],
        })
    }

    #[test]
    fn a_full_model_conversion_is_kept_as_given() {
        let v = model_example();
        assert_eq!(check(v.clone(), Of::Model), Ok(Some(v)));
        assert_eq!(check(Value::Null, Of::Model), Ok(None));
    }

    #[test]
    fn faults_are_named_by_their_path() {
        let mut v = model_example();
        v["moment_arms"] = json!("computeMomentArm");
        v["moment_arm_disagreements"][0]["path_derivative"] = json!("x");
        v["variable_path_points"]["a"][0]["kind"] = json!("wrapping");
        v["out_of_range"][0]["range"] = json!([10, -90]);
        v["path_switches"] = json!([]);
        v["moment_arm_tolerence"] = json!(1);
        let got = check(v, Of::Model).unwrap_err();
        assert_eq!(
            got,
            [
                "/conversion/moment_arm_tolerence",
                "/conversion/path_switches",
                "/conversion/moment_arms",
                "/conversion/moment_arm_disagreements/0/path_derivative",
                "/conversion/variable_path_points/a/0/kind",
                "/conversion/out_of_range/0/range",
            ]
        );
    }

    #[test]
    fn a_motion_conversion_names_frames_and_switches() {
        let v = json!({
            "moment_arm_disagreements": [{"muscle": "a", "dof": "q", "frames": [3, 4],
                                          "compute_moment_arm": [0.02, 0.021],
                                          "path_derivative": [0.01, 0.011]}],
            "out_of_range": [{"coordinate": "q", "frames": [7], "value": [12.5], "range": [-90, 10]}],
            "path_switches": [{"muscle": "a", "interval": 5, "length_change": -0.0004,
                               "moment_arm_estimate": -0.00002}],
            "path_switch_tolerance": 1e-4,
        });
        assert!(check(v.clone(), Of::Motion).is_ok());
        let mut bad = v;
        bad["moment_arm_disagreements"][0]["frames"] = json!([4, 3]);
        bad["out_of_range"][0]["value"] = json!([1, 2]);
        bad["path_switches"][0]["interval"] = json!(-1);
        assert_eq!(
            check(bad, Of::Motion).unwrap_err(),
            [
                "/conversion/moment_arm_disagreements/0/frames/1",
                "/conversion/out_of_range/0/value",
                "/conversion/path_switches/0/interval",
            ]
        );
    }
}
