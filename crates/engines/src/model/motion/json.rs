//! The JSON form of a motion (FORMAT.md): every faulty field named by its JSON
//! Pointer.

use nalgebra::DMatrix;
use serde_json::{Map, Value};

use super::super::conversion;
use super::super::fields::{Reader, check_increasing, check_unique, child};
use super::super::limits::{
    MAX_DOFS, MAX_MOMENT_ARM_VALUES, MAX_MUSCLES, MAX_POSTURES, MAX_SERIES_VALUES,
};
use super::{AngleUnit, MOTION_FIELDS, Motion, MuscleColumns, Series, Timing};
use crate::model::Invalid;

impl Motion {
    /// Validates the JSON form; every error names its JSON Pointer.
    pub fn from_value(v: &Value) -> Result<Self, Invalid> {
        let mut r = Reader::new();
        let Some(obj) = r.object(v, "") else {
            return Err(r.finish(()).unwrap_err());
        };
        r.reject_unknown(obj, "", &MOTION_FIELDS);
        let name = r.required(obj, "name", "").and_then(|v| r.name(v, "/name"));
        let source = match obj.get("source").filter(|v| !v.is_null()) {
            Some(v) => r.text(v, "/source"),
            None => None,
        };
        let dofs = name_list(&mut r, obj, "dofs", MAX_DOFS, true);
        // With faulty dof names the row length is still known: check the angles too.
        let raw_dof_count = obj.get("dofs").and_then(Value::as_array).map(Vec::len);
        let m = dofs.as_ref().map(Vec::len).or(raw_dof_count);

        let (unit, n_postures, angles) = read_angles(&mut r, obj, m);
        let timing = read_timing(&mut r, obj, n_postures);
        let muscles = read_muscle_columns(&mut r, obj, dofs.as_deref(), n_postures);
        let endpoint_jacobians = read_jacobians(&mut r, obj, m, n_postures);
        let conversion = conversion::read(&mut r, obj, conversion::Of::Motion);

        if r.has_errors() {
            return Err(r.finish(()).unwrap_err());
        }
        match (name, dofs, timing, angles) {
            (Some(name), Some(dofs), Some(timing), Some(angles)) => Ok(Motion {
                name,
                source,
                dofs,
                timing,
                unit,
                angles,
                muscles,
                endpoint_jacobians,
                conversion,
            }),
            _ => Err(Invalid::one("", "invalid motion")),
        }
    }
}

/// The joint angles of the JSON form: exactly one of `angles_deg` /
/// `angles_rad`, at least 2 and at most `MAX_POSTURES` rows of `m` values (`m`
/// when the dof count is known). Returns the unit, the number of rows (when it
/// is an array) and the rows (when all are valid).
fn read_angles(
    r: &mut Reader,
    obj: &Map<String, Value>,
    m: Option<usize>,
) -> (AngleUnit, Option<usize>, Option<Vec<Vec<f64>>>) {
    let (unit, angles_v, angles_key) = match (
        obj.get("angles_deg").filter(|v| !v.is_null()),
        obj.get("angles_rad").filter(|v| !v.is_null()),
    ) {
        (Some(v), None) => (AngleUnit::Degrees, Some(v), "angles_deg"),
        (None, Some(v)) => (AngleUnit::Radians, Some(v), "angles_rad"),
        (Some(_), Some(_)) => {
            r.error(
                "/angles_rad",
                "give either angles_deg or angles_rad, not both",
            );
            (AngleUnit::Degrees, None, "angles_deg")
        }
        (None, None) => {
            r.error(
                "/angles_deg",
                "required field is missing (one row of joint angles per posture)",
            );
            (AngleUnit::Degrees, None, "angles_deg")
        }
    };
    let angles_path = child("", angles_key);
    let mut n_postures = None;
    let mut angles = None;
    if let Some(av) = angles_v
        && let Some(rows) = r.array(av, &angles_path)
    {
        n_postures = Some(rows.len());
        if rows.len() < 2 {
            r.error(
                &angles_path,
                format!(
                    "expected at least 2 postures (velocities need an interval), found {}",
                    rows.len()
                ),
            );
        } else if rows.len() > MAX_POSTURES {
            r.error(
                &angles_path,
                format!(
                    "at most {MAX_POSTURES} postures are accepted, found {}",
                    rows.len()
                ),
            );
        } else if let Some(m) = m {
            let mut out = Vec::with_capacity(rows.len());
            for (k, row) in rows.iter().enumerate() {
                if let Some(x) = r.vector(row, &child(&angles_path, k), Some(m)) {
                    out.push(x);
                }
            }
            if out.len() == rows.len() {
                angles = Some(out);
            }
        }
    }
    (unit, n_postures, angles)
}

/// The posture times of the JSON form: exactly one of `dt` (> 0) and `times`
/// (one strictly increasing time per posture).
fn read_timing(
    r: &mut Reader,
    obj: &Map<String, Value>,
    n_postures: Option<usize>,
) -> Option<Timing> {
    match (
        obj.get("dt").filter(|v| !v.is_null()),
        obj.get("times").filter(|v| !v.is_null()),
    ) {
        (Some(v), None) => r
            .number_where(v, "/dt", "> 0 (seconds between postures)", |x| x > 0.0)
            .map(|dt| Timing::Uniform { dt }),
        (None, Some(v)) => r.vector(v, "/times", n_postures).and_then(|t| {
            check_increasing(r, &t, |k| format!("/times/{k}")).then_some(Timing::Times(t))
        }),
        (Some(_), Some(_)) => {
            r.error("/times", "give either dt or times, not both");
            None
        }
        (None, None) => {
            r.error(
                "/dt",
                "required field is missing (give dt in seconds, or one time per posture in times)",
            );
            None
        }
    }
}

/// The optional per-posture muscle columns: `muscles` (the column names) with
/// at least one of `moment_arms` (one dofs x muscles matrix per posture, within
/// `MAX_MOMENT_ARM_VALUES`) and the [`Series`] (one row of one value per
/// muscle per posture, within `MAX_SERIES_VALUES`).
fn read_muscle_columns(
    r: &mut Reader,
    obj: &Map<String, Value>,
    dofs: Option<&[String]>,
    n_postures: Option<usize>,
) -> Option<MuscleColumns> {
    let given = |k: &str| obj.get(k).filter(|v| !v.is_null());
    let arms_v = given("moment_arms");
    let series_v: Vec<(Series, &Value)> = (Series::ALL.iter())
        .filter_map(|&s| Some((s, given(s.key())?)))
        .collect();
    match (given("muscles"), arms_v.is_some() || !series_v.is_empty()) {
        (None, false) => return None,
        (Some(_), false) => {
            r.error(
                "/muscles",
                "muscles names the columns of moment_arms, lengths, force_scales or passive_forces; give at least one of them",
            );
            return None;
        }
        (None, true) => {
            let with: Vec<&str> = (arms_v.map(|_| "moment_arms").into_iter())
                .chain(series_v.iter().map(|(s, _)| s.key()))
                .collect();
            r.error(
                "/muscles",
                format!(
                    "{} is given, so muscles (the names of its columns) is required",
                    with.join(", ")
                ),
            );
            return None;
        }
        (Some(_), true) => {}
    }
    let muscles = name_list(r, obj, "muscles", MAX_MUSCLES, false)?;
    let p = n_postures?;
    let n = muscles.len();
    let mut out = MuscleColumns {
        muscles,
        ..MuscleColumns::default()
    };
    let mut ok = true;
    if let (Some(av), Some(ds)) = (arms_v, dofs) {
        let m = ds.len();
        if p.saturating_mul(m).saturating_mul(n) > MAX_MOMENT_ARM_VALUES {
            r.error(
                "/moment_arms",
                format!(
                    "postures x dofs x muscles = {p} x {m} x {n} exceeds the limit of {MAX_MOMENT_ARM_VALUES} values"
                ),
            );
            ok = false;
        } else {
            out.moment_arms = per_posture_matrices(
                r,
                av,
                "/moment_arms",
                p,
                m,
                n,
                "one per dof, each with one value per muscle",
            );
            ok &= out.moment_arms.is_some();
        }
    }
    for (s, v) in series_v {
        let path = child("", s.key());
        if p.saturating_mul(n) > MAX_SERIES_VALUES {
            r.error(
                &path,
                format!(
                    "postures x muscles = {p} x {n} exceeds the limit of {MAX_SERIES_VALUES} values"
                ),
            );
            ok = false;
            continue;
        }
        let rows = per_posture(r, v, &path, p, |r, row, at| {
            let x = r.vector(row, at, Some(n))?;
            for (j, &xj) in x.iter().enumerate() {
                if !s.admits(xj) {
                    r.error(
                        child(at, j),
                        format!("expected a number {}, found {xj}", s.expected()),
                    );
                    return None;
                }
            }
            Some(x)
        });
        ok &= rows.is_some();
        *out.series_mut(s) = rows;
    }
    ok.then_some(out)
}

/// The optional `endpoint_jacobians`: one 6 x dofs matrix per posture.
fn read_jacobians(
    r: &mut Reader,
    obj: &Map<String, Value>,
    m: Option<usize>,
    n_postures: Option<usize>,
) -> Option<Vec<DMatrix<f64>>> {
    let v = obj.get("endpoint_jacobians").filter(|v| !v.is_null())?;
    let (m, p) = (m?, n_postures?);
    if p.saturating_mul(6 * m) > MAX_MOMENT_ARM_VALUES {
        r.error(
            "/endpoint_jacobians",
            format!(
                "postures x 6 x dofs = {p} x 6 x {m} exceeds the limit of {MAX_MOMENT_ARM_VALUES} values"
            ),
        );
        return None;
    }
    per_posture_matrices(
        r,
        v,
        "/endpoint_jacobians",
        p,
        6,
        m,
        "vx vy vz wx wy wz, each with one value per dof",
    )
}

/// One `rows x cols` matrix per posture at `path`.
fn per_posture_matrices(
    r: &mut Reader,
    v: &Value,
    path: &str,
    p: usize,
    rows: usize,
    cols: usize,
    what: &str,
) -> Option<Vec<DMatrix<f64>>> {
    per_posture(r, v, path, p, |r, mv, at| {
        r.matrix(mv, at, rows, cols, what)
    })
}

/// An array of one item per posture (`p`), each read by `item`; None if any
/// item (or the count) is wrong.
fn per_posture<T>(
    r: &mut Reader,
    v: &Value,
    path: &str,
    p: usize,
    mut item: impl FnMut(&mut Reader, &Value, &str) -> Option<T>,
) -> Option<Vec<T>> {
    let items = r.array(v, path)?;
    if items.len() != p {
        r.error(
            path,
            format!(
                "expected one entry per posture ({p}), found {}",
                items.len()
            ),
        );
        return None;
    }
    let out: Vec<T> = (items.iter().enumerate())
        .filter_map(|(k, x)| item(r, x, &child(path, k)))
        .collect();
    (out.len() == p).then_some(out)
}

/// A required array of unique names (1..=max entries).
fn name_list(
    r: &mut Reader,
    obj: &Map<String, Value>,
    key: &str,
    max: usize,
    required: bool,
) -> Option<Vec<String>> {
    let path = child("", key);
    let v = if required {
        r.required(obj, key, "")?
    } else {
        obj.get(key)?
    };
    let items = r.array(v, &path)?;
    if items.is_empty() {
        r.error(&path, "expected at least one entry");
        return None;
    }
    if items.len() > max {
        r.error(
            &path,
            format!("at most {max} entries are accepted, found {}", items.len()),
        );
        return None;
    }
    let names: Vec<Option<String>> = (items.iter().enumerate())
        .map(|(i, v)| r.name(v, &child(&path, i)))
        .collect();
    let named: Vec<_> = (names.iter().enumerate())
        .filter_map(|(i, n)| Some((child(&path, i), n.clone()?)))
        .collect();
    let before = r.has_errors();
    check_unique(r, &named, key.trim_end_matches('s'));
    if names.iter().any(Option::is_none) || (!before && r.has_errors()) {
        return None;
    }
    Some(names.into_iter().flatten().collect())
}
