//! Tasks: the loads a motion analysis asks the muscles to produce, frame by
//! frame, as generalized forces tau (one per dof: N m for a rotational dof, N
//! for a translational one) or as an endpoint wrench in ground (turned into
//! tau = J^T w with each frame's Jacobian by the analysis, not here).
//!
//! JSON form:
//!
//! ```json
//! {"name": "walk-id", "source": "...", "times": [0.5, 0.5167],
//!  "dofs": ["hip_flexion_r", "knee_angle_r"], "dof_kinds": ["rotational", "rotational"],
//!  "generalized_forces": [[12.0, -30.5], [11.2, -29.0]]}
//! {"name": "push", "times": [0, 1], "endpoint_force": [[0, -50, 0], [0, -60, 0]]}
//! ```
//!
//! - `times`: 1 to [`MAX_TASK_FRAMES`] strictly increasing times (s);
//! - exactly one of `generalized_forces` (one row of one value per entry of
//!   `dofs` per time; `dofs` required, `dof_kinds` optional as in a model) and
//!   `endpoint_force` (one `[fx, fy, fz]` or `[fx, fy, fz, mx, my, mz]` per
//!   time, N and N m, all rows alike; no `dofs`);
//! - `ignored_columns`: columns of an OpenSim file that were not generalized
//!   forces (kept as a record).
//!
//! OpenSim inverse-dynamics output ([`Task::from_opensim`]): a `.sto` whose
//! columns are `time`, `<coordinate>_moment` (rotational, N m) and
//! `<coordinate>_force` (translational, N); other columns are ignored and
//! listed in `ignored_columns`. Every value must be finite; errors name the
//! field (JSON Pointer) or the line and column.

use nalgebra::DVector;
use serde_json::{Map, Value, json};

use super::fields::check_increasing;
use super::fields::{Invalid, Reader, check_unique, child, parse_json};
use super::limb::{DofKind, LimbModel, read_dof_kinds};
use super::limits::MAX_DOFS;
use super::storage::{Spec, read_table, text_of};

/// Most frames (times) of one task.
pub const MAX_TASK_FRAMES: usize = 100_000;
/// Most numbers of one task (frames x values per frame), 10,000,000.
pub const MAX_TASK_VALUES: usize = 10_000_000;
/// Most columns of an OpenSim inverse-dynamics file (before the
/// generalized-force columns, at most [`MAX_DOFS`], are picked out).
pub const MAX_TASK_COLUMNS: usize = 10_000;
/// Slack on the task's time range in [`Task::at`]: 1e-9 relative (at least 1e-9
/// s), so that the times of a motion sampled like the task fall inside.
pub const TIME_SLACK: f64 = 1e-9;

/// Fields of the JSON form (`id`, as a store returns it, is ignored).
pub const TASK_FIELDS: [&str; 9] = [
    "name",
    "source",
    "times",
    "dofs",
    "dof_kinds",
    "generalized_forces",
    "endpoint_force",
    "ignored_columns",
    "id",
];

/// What a task asks for at each of its times.
#[derive(Debug, Clone, PartialEq)]
pub enum Load {
    /// tau, one row per time, one value per dof (N m rotational, N translational).
    GeneralizedForces {
        dofs: Vec<String>,
        /// One kind per dof when the task says (from an OpenSim file's suffixes).
        dof_kinds: Option<Vec<DofKind>>,
        values: Vec<Vec<f64>>,
    },
    /// An endpoint force (3 values) or wrench (6: force then moment) in ground
    /// per time.
    EndpointForce { values: Vec<Vec<f64>> },
}

/// A validated task.
#[derive(Debug, Clone, PartialEq)]
pub struct Task {
    pub name: String,
    pub source: Option<String>,
    /// Strictly increasing (s).
    pub times: Vec<f64>,
    pub load: Load,
    /// Columns of the OpenSim file that are not generalized forces.
    pub ignored_columns: Vec<String>,
}

impl Task {
    /// Either form: JSON (first non-blank byte `{`) or OpenSim `.sto` text.
    pub fn from_bytes(bytes: &[u8]) -> Result<Self, Invalid> {
        if bytes.iter().find(|b| !b.is_ascii_whitespace()) == Some(&b'{') {
            return Self::from_value(&parse_json(bytes)?);
        }
        Self::from_opensim(text_of(bytes)?)
    }

    /// Validates the JSON form; every error names its JSON Pointer.
    pub fn from_value(v: &Value) -> Result<Self, Invalid> {
        let mut r = Reader::new();
        let Some(obj) = r.object(v, "") else {
            return Err(r.finish(()).unwrap_err());
        };
        r.reject_unknown(obj, "", &TASK_FIELDS);
        let name = r.required(obj, "name", "").and_then(|v| r.name(v, "/name"));
        let source =
            (obj.get("source").filter(|v| !v.is_null())).and_then(|v| r.text(v, "/source"));
        let times = r.required(obj, "times", "").and_then(|v| {
            let t = r.vector(v, "/times", None)?;
            if t.is_empty() || t.len() > MAX_TASK_FRAMES {
                r.error(
                    "/times",
                    format!("expected 1 to {MAX_TASK_FRAMES} times, found {}", t.len()),
                );
                return None;
            }
            check_increasing(&mut r, &t, |k| format!("/times/{k}")).then_some(t)
        });
        let ignored_columns = match obj.get("ignored_columns").filter(|v| !v.is_null()) {
            Some(v) => names(&mut r, v, "/ignored_columns", 0..=MAX_TASK_COLUMNS, false),
            None => Some(Vec::new()),
        };
        // With faulty times the row count is still known: check the rows too.
        let raw_times = obj.get("times").and_then(Value::as_array).map(Vec::len);
        let load = read_load(&mut r, obj, times.as_ref().map(Vec::len).or(raw_times));
        if r.has_errors() {
            return Err(r.finish(()).unwrap_err());
        }
        match (name, times, load, ignored_columns) {
            (Some(name), Some(times), Some(load), Some(ignored_columns)) => Ok(Task {
                name,
                source,
                times,
                load,
                ignored_columns,
            }),
            _ => Err(Invalid::one("", "invalid task")),
        }
    }

    /// OpenSim inverse-dynamics output: `<coordinate>_moment` and
    /// `<coordinate>_force` columns are the dofs (rotational, translational);
    /// the others are listed in `ignored_columns`.
    pub fn from_opensim(text: &str) -> Result<Self, Invalid> {
        let t = read_table(
            text,
            &Spec {
                what: "data",
                max_columns: MAX_TASK_COLUMNS,
                min_rows: 1,
                row_noun: "rows",
                min_rows_why: "one per time",
                require_in_degrees: false,
            },
        )?;
        let mut r = Reader::new();
        let (mut dofs, mut kinds, mut cols, mut ignored) = (vec![], vec![], vec![], vec![]);
        for (c, (path, label)) in t.columns.iter().enumerate() {
            let split = (label
                .strip_suffix("_moment")
                .map(|d| (d, DofKind::Rotational)))
            .or_else(|| (label.strip_suffix("_force")).map(|d| (d, DofKind::Translational)));
            match split {
                Some((d, kind)) if !d.is_empty() => {
                    dofs.push((path.clone(), d.to_string()));
                    kinds.push(kind);
                    cols.push(c);
                }
                _ => ignored.push(label.clone()),
            }
        }
        check_unique(&mut r, &dofs, "generalized-force coordinate");
        if dofs.is_empty() {
            r.error(
                "line 1",
                "no generalized-force columns (<coordinate>_moment or <coordinate>_force)",
            );
        } else if dofs.len() > MAX_DOFS {
            r.error(
                "line 1",
                format!(
                    "at most {MAX_DOFS} generalized-force columns are accepted, found {}",
                    dofs.len()
                ),
            );
        }
        if t.times.len().saturating_mul(dofs.len()) > MAX_TASK_VALUES {
            r.error(
                "line 1",
                format!("more than {MAX_TASK_VALUES} generalized-force values"),
            );
        }
        let values = (t.rows.iter())
            .map(|row| cols.iter().map(|&c| row[c]).collect())
            .collect();
        r.finish(Task {
            name: t
                .name
                .unwrap_or_else(|| "opensim-inverse-dynamics".to_string()),
            source: Some("OpenSim inverse-dynamics file".to_string()),
            times: t.times,
            load: Load::GeneralizedForces {
                dofs: dofs.into_iter().map(|(_, d)| d).collect(),
                dof_kinds: Some(kinds),
                values,
            },
            ignored_columns: ignored,
        })
    }

    pub fn n_frames(&self) -> usize {
        self.times.len()
    }

    /// The task's values at time `t` (s), linearly interpolated between the
    /// two times around it: one per dof, or the endpoint force/wrench as given.
    /// A time outside [first, last] (beyond [`TIME_SLACK`]) is refused, naming
    /// it and the range.
    pub fn at(&self, t: f64) -> Result<Vec<f64>, Invalid> {
        let rows = match &self.load {
            Load::GeneralizedForces { values, .. } | Load::EndpointForce { values } => values,
        };
        let (first, last) = (self.times[0], self.times[self.times.len() - 1]);
        let slack = |x: f64| TIME_SLACK * x.abs().max(1.0);
        if !t.is_finite() || t < first - slack(first) || t > last + slack(last) {
            return Err(Invalid::one(
                "/times",
                format!(
                    "time {t} s is outside the task {:?}'s times [{first}, {last}] s",
                    self.name
                ),
            ));
        }
        // Segment [k, k+1] holding t (the last one for t at or past `last`).
        let k = self
            .times
            .partition_point(|&x| x <= t)
            .clamp(1, self.times.len())
            - 1;
        if k + 1 == self.times.len() {
            return Ok(rows[k].clone());
        }
        let w = ((t - self.times[k]) / (self.times[k + 1] - self.times[k])).clamp(0.0, 1.0);
        Ok((rows[k].iter().zip(&rows[k + 1]))
            .map(|(a, b)| a + w * (b - a))
            .collect())
    }

    /// The endpoint wrench [f; m] at time `t` (moments 0 when the task gives
    /// forces only); None for a generalized-force task.
    pub fn wrench_at(&self, t: f64) -> Option<Result<[f64; 6], Invalid>> {
        let Load::EndpointForce { .. } = self.load else {
            return None;
        };
        Some(self.at(t).map(|v| {
            let mut w = [0.0; 6];
            w[..v.len()].copy_from_slice(&v);
            w
        }))
    }

    /// tau at time `t` in `model`'s dof order, for a generalized-force task
    /// (None for an endpoint task). Every model dof needs a task column, of the
    /// model's kind when the task gives kinds; task dofs the model lacks are
    /// ignored (see [`Task::columns_for`]).
    pub fn generalized_forces_at(
        &self,
        model: &LimbModel,
        t: f64,
    ) -> Option<Result<DVector<f64>, Invalid>> {
        let Load::GeneralizedForces { .. } = self.load else {
            return None;
        };
        Some(self.columns_for(model).and_then(|(cols, _)| {
            let row = self.at(t)?;
            Ok(DVector::from_iterator(
                cols.len(),
                cols.iter().map(|&c| row[c]),
            ))
        }))
    }

    /// For each model dof, its task column, and the task dofs the model lacks
    /// (ignored). Errors at `/dofs`: a model dof without a column, or whose
    /// kind differs from the task's (a `_force` column for a rotational dof).
    pub fn columns_for(&self, model: &LimbModel) -> Result<(Vec<usize>, Vec<String>), Invalid> {
        let Load::GeneralizedForces {
            dofs, dof_kinds, ..
        } = &self.load
        else {
            return Err(Invalid::one("/dofs", "an endpoint-force task has no dofs"));
        };
        let mut r = Reader::new();
        let mut cols = Vec::with_capacity(model.n_dofs());
        for (i, d) in model.dofs.iter().enumerate() {
            match dofs.iter().position(|x| x == d) {
                None => r.error(
                    "/dofs",
                    format!(
                        "model dof {d:?} has no generalized force in task {:?} (its dofs: {})",
                        self.name,
                        dofs.join(", ")
                    ),
                ),
                Some(c) => {
                    if let Some(kinds) = dof_kinds
                        && kinds[c] != model.dof_kinds[i]
                    {
                        r.error(
                            child("/dof_kinds", c),
                            format!(
                                "task dof {d:?} is {} but the model's is {}",
                                kinds[c].name(),
                                model.dof_kinds[i].name()
                            ),
                        );
                    }
                    cols.push(c);
                }
            }
        }
        let ignored = (dofs.iter())
            .filter(|d| model.dof_index(d).is_none())
            .cloned()
            .collect();
        r.finish((cols, ignored))
    }

    /// The canonical JSON form (re-parses to an equal task).
    pub fn to_canonical_json(&self) -> Value {
        let mut o = Map::new();
        o.insert("name".into(), json!(self.name));
        if let Some(s) = &self.source {
            o.insert("source".into(), json!(s));
        }
        o.insert("times".into(), json!(self.times));
        match &self.load {
            Load::GeneralizedForces {
                dofs,
                dof_kinds,
                values,
            } => {
                o.insert("dofs".into(), json!(dofs));
                if let Some(k) = dof_kinds {
                    let names: Vec<&str> = k.iter().map(|k| k.name()).collect();
                    o.insert("dof_kinds".into(), json!(names));
                }
                o.insert("generalized_forces".into(), json!(values));
            }
            Load::EndpointForce { values } => {
                o.insert("endpoint_force".into(), json!(values));
            }
        }
        if !self.ignored_columns.is_empty() {
            o.insert("ignored_columns".into(), json!(self.ignored_columns));
        }
        Value::Object(o)
    }
}

/// The load of the JSON form: exactly one of `generalized_forces` (with `dofs`)
/// and `endpoint_force`, one row per time (`n`, when the times are known).
fn read_load(r: &mut Reader, obj: &Map<String, Value>, n: Option<usize>) -> Option<Load> {
    let given = |k: &str| obj.get(k).filter(|v| !v.is_null());
    match (given("generalized_forces"), given("endpoint_force")) {
        (Some(v), None) => {
            let dofs = match given("dofs") {
                Some(d) => names(r, d, "/dofs", 1..=MAX_DOFS, true),
                None => {
                    r.error(
                        "/dofs",
                        "required with generalized_forces (the names of its columns)",
                    );
                    None
                }
            };
            // With faulty dof names the row length is still known.
            let raw = given("dofs").and_then(Value::as_array).map(Vec::len);
            let m = dofs.as_ref().map(Vec::len).or(raw);
            let dof_kinds = match (given("dof_kinds"), m) {
                (Some(_), Some(m)) => read_dof_kinds(r, obj, m).map(Some),
                (Some(_), None) => None,
                (None, _) => Some(None),
            };
            let values = rows(r, v, "/generalized_forces", n, m?, &[m?])?;
            Some(Load::GeneralizedForces {
                dofs: dofs?,
                dof_kinds: dof_kinds?,
                values,
            })
        }
        (None, Some(v)) => {
            for k in ["dofs", "dof_kinds"] {
                if given(k).is_some() {
                    r.error(
                        child("", k),
                        "an endpoint_force task has no dofs (the analysis maps the force with each frame's Jacobian)",
                    );
                }
            }
            let width = v
                .as_array()
                .and_then(|a| a.first())
                .and_then(Value::as_array)
                .map_or(3, Vec::len);
            let values = rows(r, v, "/endpoint_force", n, width, &[3, 6])?;
            Some(Load::EndpointForce { values })
        }
        (Some(_), Some(_)) => {
            r.error(
                "/endpoint_force",
                "give either generalized_forces or endpoint_force, not both",
            );
            None
        }
        (None, None) => {
            r.error(
                "/generalized_forces",
                "required field is missing (or give endpoint_force)",
            );
            None
        }
    }
}

/// One row of `width` finite numbers per time (`n`), `width` one of `allowed`,
/// within [`MAX_TASK_VALUES`].
fn rows(
    r: &mut Reader,
    v: &Value,
    path: &str,
    n: Option<usize>,
    width: usize,
    allowed: &[usize],
) -> Option<Vec<Vec<f64>>> {
    let items = r.array(v, path)?;
    let n = n?;
    if items.len() != n {
        r.error(
            path,
            format!("expected one row per time ({n}), found {}", items.len()),
        );
        return None;
    }
    if !allowed.contains(&width) {
        r.error(
            child(path, 0),
            format!("expected [fx, fy, fz] or [fx, fy, fz, mx, my, mz], found {width} values"),
        );
        return None;
    }
    if n.saturating_mul(width) > MAX_TASK_VALUES {
        r.error(path, format!("more than {MAX_TASK_VALUES} values"));
        return None;
    }
    let out: Vec<Vec<f64>> = (items.iter().enumerate())
        .filter_map(|(k, row)| r.vector(row, &child(path, k), Some(width)))
        .collect();
    (out.len() == n).then_some(out)
}

/// An array of `count` names (unique when `unique`).
fn names(
    r: &mut Reader,
    v: &Value,
    path: &str,
    count: std::ops::RangeInclusive<usize>,
    unique: bool,
) -> Option<Vec<String>> {
    let items = r.array(v, path)?;
    if !count.contains(&items.len()) {
        r.error(
            path,
            format!(
                "expected {} to {} names, found {}",
                count.start(),
                count.end(),
                items.len()
            ),
        );
        return None;
    }
    let named: Vec<Option<(String, String)>> = (items.iter().enumerate())
        .map(|(i, x)| Some((child(path, i), r.name(x, &child(path, i))?)))
        .collect();
    let named: Option<Vec<(String, String)>> = named.into_iter().collect();
    let named = named?;
    if unique {
        let before = r.has_errors();
        check_unique(r, &named, "dof");
        if !before && r.has_errors() {
            return None;
        }
    }
    Some(named.into_iter().map(|(_, n)| n).collect())
}

#[cfg(test)]
mod tests;
