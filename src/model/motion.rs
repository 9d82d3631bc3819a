//! Motions (joint-angle histories) for velocity analyses: FORMAT.md's JSON form
//! and OpenSim `.mot`/`.sto` files.
//!
//! JSON form (FORMAT.md, with the optional extensions marked):
//!
//! ```json
//! {
//!   "name": "backhand-disc-throw",
//!   "source": "...",
//!   "dofs": ["shoulder_rot", "elbow_flex"],
//!   "dt": 0.01,
//!   "angles_deg": [[0.0, 90.0], [1.5, 88.0], "... one row per posture"]
//! }
//! ```
//!
//! - exactly one of `dt` (s, > 0; posture k at time k dt) or `times` (extension:
//!   one strictly increasing time per posture, s, for non-uniform sampling);
//! - exactly one of `angles_deg` or `angles_rad` (extension), one row per posture,
//!   one value per entry of `dofs`;
//! - optional `muscles` + `moment_arms` (extension, posture-dependent moment arms
//!   as OpenSim's MuscleAnalysis exports them): `muscles` names the columns, and
//!   `moment_arms` holds one matrix per posture, each with one row per entry of
//!   `dofs` and one column per entry of `muscles` (metres, FORMAT.md's sign).
//!   Interval k then uses r_ij = (r_ij(theta_k) + r_ij(theta_{k+1})) / 2. Muscles
//!   of the model not listed keep the model's constant moment arms. From OpenSim,
//!   [`Motion::attach_opensim_moment_arms`] reads MuscleAnalysis's per-coordinate
//!   `*_MomentArm_<coordinate>.sto` files into this form.
//!
//! OpenSim `.mot`/`.sto` files: [`Motion::from_opensim`]; [`Motion::from_bytes`]
//! accepts either form. Limits: [`MAX_POSTURES`], [`MAX_MOMENT_ARM_VALUES`],
//! [`MAX_OPENSIM_BYTES`], and the model limits on dofs and muscles.
//!
//! Binding a motion to a model ([`Motion::bind`]) matches dofs by name in any order:
//! motion columns the model lacks are ignored, model dofs the motion lacks are
//! held still, and both are reported. Values of the model's translational dofs
//! are metres, whatever the angle unit (as in OpenSim `.mot` files).

use nalgebra::DMatrix;
use serde_json::{Map, Value, json};

use super::fields::{Invalid, Reader, check_unique, child, name_problem, parse_json};
use super::limb::{LimbModel, MAX_DOFS, MAX_MUSCLES, matrix_rows};

/// Most postures accepted in one motion (100,000: 1000 s at 100 Hz).
pub const MAX_POSTURES: usize = 100_000;
/// Most numbers accepted in the optional per-posture moment arms
/// (postures x dofs x muscles), 10,000,000 (80 MB as f64).
pub const MAX_MOMENT_ARM_VALUES: usize = 10_000_000;
/// Longest accepted OpenSim motion file, in bytes (256 MiB).
pub const MAX_OPENSIM_BYTES: usize = 256 << 20;

/// Fields of the JSON form; any other is refused (a misspelt optional field is
/// not silently dropped). `id`, as `GET /v1/motions/{id}` returns it, is ignored.
pub const MOTION_FIELDS: [&str; 10] = [
    "name",
    "source",
    "dofs",
    "dt",
    "times",
    "angles_deg",
    "angles_rad",
    "muscles",
    "moment_arms",
    "id",
];

/// How posture times are given.
#[derive(Debug, Clone, PartialEq)]
pub enum Timing {
    /// Posture k at time k dt (s).
    Uniform { dt: f64 },
    /// One strictly increasing time per posture (s).
    Times(Vec<f64>),
}

/// Unit of the stored angles (kept as given so the canonical form is lossless).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum AngleUnit {
    Degrees,
    Radians,
}

/// Per-posture moment arms carried by a motion.
#[derive(Debug, Clone, PartialEq)]
pub struct PostureMomentArms {
    /// Muscle names, one per column.
    pub muscles: Vec<String>,
    /// One matrix per posture, rows = the motion's dofs, columns = `muscles` (m).
    pub matrices: Vec<DMatrix<f64>>,
}

/// A validated motion: at least two postures at strictly increasing times.
#[derive(Debug, Clone, PartialEq)]
pub struct Motion {
    pub name: String,
    pub source: Option<String>,
    /// Dof names, one per column of `angles`.
    pub dofs: Vec<String>,
    pub timing: Timing,
    pub unit: AngleUnit,
    /// Joint angles in `unit`, one row per posture, one value per dof.
    pub angles: Vec<Vec<f64>>,
    pub moment_arms: Option<PostureMomentArms>,
}

impl Motion {
    /// Parses a motion file of either form: JSON (first non-blank byte `{`) or an
    /// OpenSim `.mot`/`.sto` text file.
    pub fn from_bytes(bytes: &[u8]) -> Result<Self, Invalid> {
        let first = bytes.iter().find(|b| !b.is_ascii_whitespace());
        if first == Some(&b'{') {
            return Self::from_json_bytes(bytes);
        }
        if bytes.len() > MAX_OPENSIM_BYTES {
            return Err(Invalid::one(
                "",
                format!("motion file larger than {MAX_OPENSIM_BYTES} bytes"),
            ));
        }
        match std::str::from_utf8(bytes) {
            Ok(text) => Self::from_opensim(text),
            Err(e) => Err(Invalid::one(
                "",
                format!(
                    "neither JSON nor UTF-8 text (invalid byte at offset {})",
                    e.valid_up_to()
                ),
            )),
        }
    }

    /// Parses and validates the JSON form, reporting every faulty field.
    pub fn from_json_bytes(text: &[u8]) -> Result<Self, Invalid> {
        Self::from_value(&parse_json(text)?)
    }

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

        let (unit, n_postures, angles) =
            read_angles(&mut r, obj, dofs.as_ref().map(Vec::len).or(raw_dof_count));

        let timing = read_timing(&mut r, obj, n_postures);

        let moment_arms = read_posture_moment_arms(&mut r, obj, dofs.as_deref(), n_postures);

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
                moment_arms,
            }),
            _ => Err(Invalid::one("", "invalid motion")),
        }
    }

    /// Parses an OpenSim motion/storage file (`.mot`, `.sto`): header lines up to
    /// `endheader` (`inDegrees=yes|no` required; `nRows`/`nColumns` checked when
    /// present; a first line without `=` is the name), then a line of column labels
    /// containing `time`, then one row of numbers per posture, separated by tabs or
    /// spaces. Every non-time column becomes a dof. Errors name the line and column
    /// (path `line L` or `line L, column NAME`, lines counted from 1).
    pub fn from_opensim(text: &str) -> Result<Self, Invalid> {
        let mut r = Reader::new();
        let lines: Vec<&str> = text.lines().collect();
        let Some(end) = lines
            .iter()
            .position(|l| l.trim().eq_ignore_ascii_case("endheader"))
        else {
            return Err(Invalid::one(
                "line 1",
                "no `endheader` line: an OpenSim .mot/.sto file starts with a header ending in `endheader`",
            ));
        };
        let OpensimHeader {
            name,
            in_degrees,
            n_rows,
            n_cols,
        } = read_opensim_header(&mut r, &lines[..end]);
        if in_degrees.is_none() {
            r.error(
                format!("line {}", end + 1),
                "the header has no inDegrees=yes|no line; add one so the angle unit is unambiguous",
            );
        }
        // Column labels: first non-blank line after endheader.
        let mut idx = end + 1;
        while idx < lines.len() && lines[idx].trim().is_empty() {
            idx += 1;
        }
        let Some(label_line) = lines.get(idx) else {
            r.error(
                format!("line {}", end + 1),
                "no column labels after endheader",
            );
            return Err(r.finish(()).unwrap_err());
        };
        let label_no = idx + 1;
        let labels = opensim_labels(label_line);
        let Some(time_col) = labels.iter().position(|l| l.eq_ignore_ascii_case("time")) else {
            r.error(
                format!("line {label_no}"),
                format!("no `time` column among the labels {labels:?}"),
            );
            return Err(r.finish(()).unwrap_err());
        };
        let named = check_opensim_columns(&mut r, &labels, time_col, label_no, n_cols);
        if r.has_errors() {
            return Err(r.finish(()).unwrap_err());
        }

        let (times, angles, time_lines) =
            read_opensim_rows(&mut r, &lines, idx + 1, &labels, time_col);
        if let Some((nr, at)) = n_rows
            && nr != times.len()
            && !r.has_errors()
        {
            r.error(
                format!("line {at}"),
                format!("nRows={nr} but the file has {} data rows", times.len()),
            );
        }
        if times.len() < 2 && !r.has_errors() {
            r.error(
                format!("line {}", label_no + 1),
                format!(
                    "expected at least 2 postures (velocities need an interval), found {}",
                    times.len()
                ),
            );
        }
        let labels_time = labels[time_col].clone();
        if !r.has_errors() {
            check_increasing(&mut r, &times, |k| {
                format!("line {}, column {labels_time}", time_lines[k])
            });
        }
        let dofs = named.into_iter().map(|(_, n)| n).collect();
        r.finish(Motion {
            name: name.unwrap_or_else(|| "opensim-motion".to_string()),
            source: Some("OpenSim motion file".to_string()),
            dofs,
            timing: Timing::Times(times),
            unit: if in_degrees == Some(false) {
                AngleUnit::Radians
            } else {
                AngleUnit::Degrees
            },
            angles,
            moment_arms: None,
        })
    }

    /// Re-checks the invariants the parsers establish (the fields are public, so a
    /// motion built in code may break them): at least 2 postures, one finite angle
    /// per dof in each, valid timing, per-posture moment-arm shapes.
    pub fn validate(&self) -> Result<(), Invalid> {
        let mut r = Reader::new();
        let (p, m) = (self.angles.len(), self.dofs.len());
        if !(2..=MAX_POSTURES).contains(&p) {
            r.error(
                "/angles_deg",
                format!("expected 2 to {MAX_POSTURES} postures, found {p}"),
            );
        }
        if m == 0 {
            r.error("/dofs", "expected at least one entry");
        }
        for (k, row) in self.angles.iter().enumerate() {
            if row.len() != m || row.iter().any(|x| !x.is_finite()) {
                r.error(
                    format!("/angles_deg/{k}"),
                    format!("expected {m} finite numbers"),
                );
            }
        }
        match &self.timing {
            Timing::Uniform { dt } if !(dt.is_finite() && *dt > 0.0) => {
                r.error("/dt", format!("expected a finite number > 0, found {dt}"))
            }
            Timing::Uniform { .. } => {}
            Timing::Times(t) => {
                if t.len() != p {
                    r.error("/times", format!("expected {p} numbers, found {}", t.len()));
                } else if t.iter().any(|x| !x.is_finite()) {
                    r.error("/times", "expected finite numbers");
                } else {
                    check_increasing(&mut r, t, |k| format!("/times/{k}"));
                }
            }
        }
        if let Some(pm) = &self.moment_arms {
            let n = pm.muscles.len();
            if pm.matrices.len() != p {
                r.error(
                    "/moment_arms",
                    format!(
                        "expected one matrix per posture ({p}), found {}",
                        pm.matrices.len()
                    ),
                );
            }
            for (k, a) in pm.matrices.iter().enumerate() {
                if a.nrows() != m || a.ncols() != n || a.iter().any(|x| !x.is_finite()) {
                    r.error(
                        format!("/moment_arms/{k}"),
                        format!("expected a {m} x {n} matrix of finite numbers"),
                    );
                }
            }
        }
        r.finish(())
    }

    /// Attaches posture-dependent moment arms from OpenSim MuscleAnalysis output:
    /// one `.sto` per coordinate (`<name>_MomentArm_<coordinate>.sto`), given as
    /// (coordinate, file text), with a `time` column and one column per muscle
    /// (metres; values are used as written). Every dof of the motion needs a file;
    /// all files must list the same muscles and the motion's times (to 1e-9 s).
    /// Errors name `moment_arm_files/<coordinate>` and the file's line/column.
    pub fn attach_opensim_moment_arms(
        &mut self,
        files: &[(String, String)],
    ) -> Result<(), Invalid> {
        let mut r = Reader::new();
        let p = self.n_postures();
        let mut tables: Vec<Option<Motion>> = vec![None; self.dofs.len()];
        for (coord, text) in files {
            let at = format!("moment_arm_files/{coord}");
            let Some(i) = self.dofs.iter().position(|d| d == coord) else {
                r.error(
                    &at,
                    format!(
                        "coordinate {coord:?} is not a dof of the motion ({})",
                        self.dofs.join(", ")
                    ),
                );
                continue;
            };
            match Motion::from_opensim(text) {
                Err(Invalid(errs)) => {
                    for e in errs {
                        r.error(format!("{at}: {}", e.path), e.message);
                    }
                }
                Ok(t) if t.n_postures() != p => r.error(
                    &at,
                    format!(
                        "expected {p} rows (the motion's postures), found {}",
                        t.n_postures()
                    ),
                ),
                Ok(t) => {
                    if let Some(k) = (0..p).find(|&k| {
                        (t.time(k) - self.time(k)).abs() > 1e-9 * self.time(k).abs().max(1.0)
                    }) {
                        r.error(
                            &at,
                            format!(
                                "row {} has time {} but the motion's posture {k} is at {}",
                                k + 1,
                                t.time(k),
                                self.time(k)
                            ),
                        );
                    } else if tables[i].is_some() {
                        r.error(&at, "a second file for this coordinate");
                    } else {
                        tables[i] = Some(t);
                    }
                }
            }
        }
        for (i, t) in tables.iter().enumerate() {
            if t.is_none() && !r.has_errors() {
                r.error(
                    format!("moment_arm_files/{}", self.dofs[i]),
                    "missing: every dof of the motion needs a moment-arm file",
                );
            }
        }
        if r.has_errors() {
            return Err(r.finish(()).unwrap_err());
        }
        let tables: Vec<Motion> = tables.into_iter().flatten().collect();
        let muscles = tables[0].dofs.clone();
        let cols: Vec<Vec<usize>> = tables
            .iter()
            .map(|t| {
                muscles
                    .iter()
                    .filter_map(|m| t.dofs.iter().position(|x| x == m))
                    .collect()
            })
            .collect();
        // `tables` is in dof order: every dof has exactly one file.
        for (i, (t, c)) in tables.iter().zip(&cols).enumerate() {
            if c.len() != muscles.len() || t.dofs.len() != muscles.len() {
                r.error(
                    format!("moment_arm_files/{}", self.dofs[i]),
                    format!(
                        "expected the same muscle columns as the first file ({})",
                        muscles.join(", ")
                    ),
                );
            }
        }
        if r.has_errors() {
            return Err(r.finish(()).unwrap_err());
        }
        let (m, n) = (self.dofs.len(), muscles.len());
        if p.saturating_mul(m).saturating_mul(n) > MAX_MOMENT_ARM_VALUES {
            return Err(Invalid::one(
                "moment_arm_files",
                format!(
                    "postures x dofs x muscles exceeds the limit of {MAX_MOMENT_ARM_VALUES} values"
                ),
            ));
        }
        let matrices = (0..p)
            .map(|k| DMatrix::from_fn(m, n, |i, j| tables[i].angles[k][cols[i][j]]))
            .collect();
        self.moment_arms = Some(PostureMomentArms { muscles, matrices });
        Ok(())
    }

    pub fn n_postures(&self) -> usize {
        self.angles.len()
    }

    pub fn n_intervals(&self) -> usize {
        self.angles.len().saturating_sub(1)
    }

    /// Time of posture k (s).
    pub fn time(&self, k: usize) -> f64 {
        match &self.timing {
            Timing::Uniform { dt } => k as f64 * dt,
            Timing::Times(t) => t[k],
        }
    }

    /// Duration dt_k of interval k (between postures k and k+1), s.
    pub fn interval_dt(&self, k: usize) -> f64 {
        match &self.timing {
            Timing::Uniform { dt } => *dt,
            Timing::Times(t) => t[k + 1] - t[k],
        }
    }

    /// Midpoint of interval k (s), where its velocity is time-stamped.
    pub fn interval_midpoint(&self, k: usize) -> f64 {
        match &self.timing {
            Timing::Uniform { dt } => (k as f64 + 0.5) * dt,
            Timing::Times(t) => 0.5 * (t[k] + t[k + 1]),
        }
    }

    /// Angle change theta_{k+1} - theta_k of dof column `c` over interval k, radians.
    pub fn dtheta_rad(&self, c: usize, k: usize) -> f64 {
        let d = self.angles[k + 1][c] - self.angles[k][c];
        match self.unit {
            AngleUnit::Degrees => d.to_radians(),
            AngleUnit::Radians => d,
        }
    }

    /// The canonical JSON form (re-parses to an equal motion; equal motions give
    /// equal bytes under `canonical_bytes`).
    pub fn to_canonical_json(&self) -> Value {
        let mut o = Map::new();
        o.insert("name".into(), json!(self.name));
        if let Some(s) = &self.source {
            o.insert("source".into(), json!(s));
        }
        o.insert("dofs".into(), json!(self.dofs));
        match &self.timing {
            Timing::Uniform { dt } => o.insert("dt".into(), json!(dt)),
            Timing::Times(t) => o.insert("times".into(), json!(t)),
        };
        let key = match self.unit {
            AngleUnit::Degrees => "angles_deg",
            AngleUnit::Radians => "angles_rad",
        };
        o.insert(key.into(), json!(self.angles));
        if let Some(pm) = &self.moment_arms {
            o.insert("muscles".into(), json!(pm.muscles));
            o.insert(
                "moment_arms".into(),
                Value::Array(pm.matrices.iter().map(matrix_rows).collect()),
            );
        }
        Value::Object(o)
    }

    /// Matches this motion to `model` by dof name, in any order. Motion columns
    /// that are not model dofs are ignored (a raw inverse-kinematics file of a
    /// full-body model fits a model of some of its coordinates); model dofs the
    /// motion lacks are held still; at least one column must be used. Muscles of
    /// the optional per-posture moment arms that are not model muscles are
    /// ignored likewise. [`BoundMotion::columns`] reports all of it.
    pub fn bind<'a>(&'a self, model: &'a LimbModel) -> Result<BoundMotion<'a>, Invalid> {
        self.validate()?;
        let mut motion_col = vec![None; model.n_dofs()];
        let mut columns = ColumnUse::default();
        for (k, d) in self.dofs.iter().enumerate() {
            match model.dof_index(d) {
                Some(i) => {
                    motion_col[i] = Some(k);
                    columns.used.push(d.clone());
                }
                None => columns.ignored.push(d.clone()),
            }
        }
        columns.missing = (model.dofs.iter().zip(&motion_col))
            .filter(|(_, c)| c.is_none())
            .map(|(d, _)| d.clone())
            .collect();
        if columns.used.is_empty() {
            return Err(Invalid::one(
                "/dofs",
                format!(
                    "none of the motion's columns ({}) is a dof of model {:?} (its dofs: {})",
                    self.dofs.join(", "),
                    model.name,
                    model.dofs.join(", ")
                ),
            ));
        }
        let mut arm_col = vec![None; model.n_muscles()];
        if let Some(pm) = &self.moment_arms {
            let mut arms = MomentArmUse::default();
            for (k, m) in pm.muscles.iter().enumerate() {
                match model.muscle_index(m) {
                    Some(j) => arm_col[j] = Some(k),
                    None => arms.ignored.push(m.clone()),
                }
            }
            for (j, c) in arm_col.iter().enumerate() {
                let name = model.muscles[j].name.clone();
                match c {
                    Some(_) => arms.posture_dependent.push(name),
                    None => arms.constant.push(name),
                }
            }
            columns.moment_arms = Some(arms);
        }
        Ok(BoundMotion {
            motion: self,
            model,
            motion_col,
            arm_col,
            columns,
        })
    }
}

/// Which motion columns a bound motion uses (see [`Motion::bind`]).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ColumnUse {
    /// Motion columns that drive a model dof, in the motion's order.
    pub used: Vec<String>,
    /// Motion columns that are not model dofs.
    pub ignored: Vec<String>,
    /// Model dofs without a column (held still), in the model's order.
    pub missing: Vec<String>,
    /// How the per-posture moment arms are used, when the motion has them.
    pub moment_arms: Option<MomentArmUse>,
}

/// Which muscles take their moment arms from the motion's per-posture matrices.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct MomentArmUse {
    /// Model muscles with per-posture moment arms.
    pub posture_dependent: Vec<String>,
    /// Model muscles the motion has no moment arms for (the model's constant R).
    pub constant: Vec<String>,
    /// Muscles of the motion's moment arms that are not model muscles.
    pub ignored: Vec<String>,
}

impl ColumnUse {
    /// `{used, ignored, missing[, moment_arms: {posture_dependent, constant, ignored}]}`.
    pub fn to_json(&self) -> Value {
        let mut o = json!({"used": self.used, "ignored": self.ignored, "missing": self.missing});
        if let Some(a) = &self.moment_arms {
            o["moment_arms"] = json!({
                "posture_dependent": a.posture_dependent,
                "constant": a.constant,
                "ignored": a.ignored,
            });
        }
        o
    }
}

/// A motion matched to a model (see [`Motion::bind`]).
#[derive(Debug, Clone)]
pub struct BoundMotion<'a> {
    pub motion: &'a Motion,
    pub model: &'a LimbModel,
    /// For each model dof, the motion column that drives it (None: held still).
    motion_col: Vec<Option<usize>>,
    /// For each model muscle, its column in the motion's per-posture moment arms.
    arm_col: Vec<Option<usize>>,
    pub columns: ColumnUse,
}

impl BoundMotion<'_> {
    pub fn n_intervals(&self) -> usize {
        self.motion.n_intervals()
    }

    /// dq_ik = q_{k+1,i} - q_{k,i} of model dof i, in rad for a rotational dof
    /// and in m for a translational one (whose motion values are metres whatever
    /// the motion's angle unit, as in OpenSim `.mot` files); 0 if held.
    pub fn dtheta(&self, i: usize, k: usize) -> f64 {
        match self.motion_col[i] {
            None => 0.0,
            Some(c) if self.model.is_translational(i) => {
                self.motion.angles[k + 1][c] - self.motion.angles[k][c]
            }
            Some(c) => self.motion.dtheta_rad(c, k),
        }
    }

    /// Whether model dof i moves in this motion (is driven by a column).
    pub fn drives(&self, i: usize) -> bool {
        self.motion_col[i].is_some()
    }

    /// Whether muscle j's moment arms vary with posture in this motion.
    pub fn posture_dependent(&self, j: usize) -> bool {
        self.arm_col[j].is_some()
    }

    /// r_ij used over interval k: the mean of its two postures' moment arms when
    /// the motion carries them for muscle j, else the model's constant R_ij.
    pub fn moment_arm(&self, i: usize, j: usize, k: usize) -> f64 {
        match (
            &self.motion.moment_arms,
            self.arm_col[j],
            self.motion_col[i],
        ) {
            (Some(pm), Some(col), Some(row)) => {
                0.5 * (pm.matrices[k][(row, col)] + pm.matrices[k + 1][(row, col)])
            }
            _ => self.model.moment_arms[(i, j)],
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

/// The optional per-posture moment arms of the JSON form: `muscles` (column
/// names) and `moment_arms` (one dofs x muscles matrix per posture) together,
/// within `MAX_MOMENT_ARM_VALUES`.
fn read_posture_moment_arms(
    r: &mut Reader,
    obj: &Map<String, Value>,
    dofs: Option<&[String]>,
    n_postures: Option<usize>,
) -> Option<PostureMomentArms> {
    let mut moment_arms = None;
    let muscles_v = obj.get("muscles").filter(|v| !v.is_null());
    let arms_v = obj.get("moment_arms").filter(|v| !v.is_null());
    match (muscles_v, arms_v) {
        (None, None) => {}
        (Some(_), None) => r.error(
            "/moment_arms",
            "muscles is given, so moment_arms (one dofs x muscles matrix per posture) is required",
        ),
        (None, Some(_)) => r.error(
            "/muscles",
            "moment_arms is given, so muscles (the names of its columns) is required",
        ),
        (Some(_), Some(av)) => {
            let muscles = name_list(r, obj, "muscles", MAX_MUSCLES, false);
            if let (Some(ms), Some(ds), Some(p)) = (&muscles, dofs, n_postures) {
                let (m, n) = (ds.len(), ms.len());
                if p.saturating_mul(m).saturating_mul(n) > MAX_MOMENT_ARM_VALUES {
                    r.error(
                        "/moment_arms",
                        format!(
                            "postures x dofs x muscles = {p} x {m} x {n} exceeds the limit of {MAX_MOMENT_ARM_VALUES} values"
                        ),
                    );
                } else if let Some(items) = r.array(av, "/moment_arms") {
                    if items.len() != p {
                        r.error(
                            "/moment_arms",
                            format!(
                                "expected one matrix per posture ({p}), found {}",
                                items.len()
                            ),
                        );
                    } else {
                        let mats: Vec<_> = (items.iter().enumerate())
                            .filter_map(|(k, mv)| {
                                r.matrix(
                                    mv,
                                    &format!("/moment_arms/{k}"),
                                    m,
                                    n,
                                    "one per dof, each with one value per muscle",
                                )
                            })
                            .collect();
                        if mats.len() == p {
                            moment_arms = Some(PostureMomentArms {
                                muscles: ms.clone(),
                                matrices: mats,
                            });
                        }
                    }
                }
            }
        }
    }
    moment_arms
}

/// What an OpenSim file's header says (the lines before `endheader`).
struct OpensimHeader {
    /// The first line without `=`.
    name: Option<String>,
    in_degrees: Option<bool>,
    /// `nRows` and `nColumns`, each with its line number.
    n_rows: Option<(usize, usize)>,
    n_cols: Option<(usize, usize)>,
}

/// Reads the header lines of an OpenSim file; errors name their line.
fn read_opensim_header(r: &mut Reader, header: &[&str]) -> OpensimHeader {
    let mut name = None;
    let mut in_degrees = None;
    let (mut n_rows, mut n_cols) = (None, None);
    for (i, line) in header.iter().enumerate() {
        let line = line.trim();
        let path = format!("line {}", i + 1);
        match line.split_once('=') {
            Some((k, v)) => {
                let (k, v) = (k.trim(), v.trim());
                if k.eq_ignore_ascii_case("inDegrees") {
                    match v.to_ascii_lowercase().as_str() {
                        "yes" => in_degrees = Some(true),
                        "no" => in_degrees = Some(false),
                        _ => r.error(
                            path,
                            format!("expected inDegrees=yes or inDegrees=no, found {v:?}"),
                        ),
                    }
                } else if k.eq_ignore_ascii_case("nRows") || k.eq_ignore_ascii_case("nColumns") {
                    match v.parse::<usize>() {
                        Ok(x) if k.eq_ignore_ascii_case("nRows") => n_rows = Some((x, i + 1)),
                        Ok(x) => n_cols = Some((x, i + 1)),
                        Err(_) => r.error(path, format!("expected {k}=<integer>, found {v:?}")),
                    }
                }
            }
            // The JSON form's name rules hold here too, so the canonical JSON
            // of a parsed file is itself a valid motion.
            None if name.is_none() && !line.is_empty() => {
                if let Some(problem) = name_problem(line) {
                    r.error(path, problem);
                }
                name = Some(line.to_string());
            }
            None => {}
        }
    }
    OpensimHeader {
        name,
        in_degrees,
        n_rows,
        n_cols,
    }
}

/// The column labels of an OpenSim file: tab-separated when the line has a tab
/// (labels may hold spaces), else whitespace-separated.
fn opensim_labels(line: &str) -> Vec<String> {
    let labels: Vec<String> = if line.contains('\t') {
        line.split('\t').map(|s| s.trim().to_string()).collect()
    } else {
        line.split_whitespace().map(str::to_string).collect()
    };
    // A trailing tab leaves an empty label; drop trailing empties only.
    let mut labels = labels;
    while labels.last().is_some_and(|s| s.is_empty()) {
        labels.pop();
    }
    labels
}

/// The joint-angle columns of an OpenSim file (all but `time_col`), as (error
/// path, name); checks the labels, their number and `nColumns` (value, line).
fn check_opensim_columns(
    r: &mut Reader,
    labels: &[String],
    time_col: usize,
    label_no: usize,
    n_cols: Option<(usize, usize)>,
) -> Vec<(String, String)> {
    let mut named = Vec::new();
    for (c, l) in labels.iter().enumerate() {
        if l.is_empty() {
            r.error(
                format!("line {label_no}, column {}", c + 1),
                "empty column label",
            );
        } else if let Some(problem) = name_problem(l) {
            r.error(
                format!("line {label_no}, column {}", c + 1),
                format!("column label: {problem}"),
            );
        } else if c != time_col {
            named.push((format!("line {label_no}, column {l}"), l.clone()));
        }
    }
    check_unique(r, &named, "column");
    if named.is_empty() {
        r.error(
            format!("line {label_no}"),
            "no joint-angle columns besides time",
        );
    }
    if named.len() > MAX_DOFS {
        r.error(
            format!("line {label_no}"),
            format!(
                "at most {MAX_DOFS} joint-angle columns are accepted, found {}",
                named.len()
            ),
        );
    }
    if let Some((nc, at)) = n_cols
        && nc != labels.len()
    {
        r.error(
            format!("line {at}"),
            format!(
                "nColumns={nc} but line {label_no} has {} column labels",
                labels.len()
            ),
        );
    }
    named
}

/// The data rows of an OpenSim file from line index `first`: the time and the
/// angles of each, and each row's line number; errors name line and column.
fn read_opensim_rows(
    r: &mut Reader,
    lines: &[&str],
    first: usize,
    labels: &[String],
    time_col: usize,
) -> (Vec<f64>, Vec<Vec<f64>>, Vec<usize>) {
    let ncol = labels.len();
    let mut times = Vec::new();
    let mut angles = Vec::new();
    let mut time_lines = Vec::new();
    for (i, line) in lines.iter().enumerate().skip(first) {
        if line.trim().is_empty() {
            continue;
        }
        let fields: Vec<&str> = line.split_whitespace().collect();
        if fields.len() != ncol {
            r.error(
                format!("line {}", i + 1),
                format!(
                    "expected {ncol} values (one per column label), found {}",
                    fields.len()
                ),
            );
            continue;
        }
        if times.len() >= MAX_POSTURES {
            r.error(
                format!("line {}", i + 1),
                format!("at most {MAX_POSTURES} postures (rows) are accepted"),
            );
            break;
        }
        let mut row = Vec::with_capacity(ncol - 1);
        let mut t = f64::NAN;
        for (c, f) in fields.iter().enumerate() {
            let x = match f.parse::<f64>() {
                Ok(x) if x.is_finite() => x,
                _ => {
                    r.error(
                        format!("line {}, column {}", i + 1, labels[c]),
                        format!("expected a finite number, found {f:?}"),
                    );
                    f64::NAN
                }
            };
            if c == time_col {
                t = x;
            } else {
                row.push(x);
            }
        }
        times.push(t);
        time_lines.push(i + 1);
        angles.push(row);
    }
    (times, angles, time_lines)
}

/// Requires `t` strictly increasing; reports the first offending index.
fn check_increasing(r: &mut Reader, t: &[f64], path: impl Fn(usize) -> String) -> bool {
    for k in 1..t.len() {
        if t[k] <= t[k - 1] || t[k].is_nan() {
            r.error(
                path(k),
                format!(
                    "times must be strictly increasing: {} does not exceed the previous time {}",
                    t[k],
                    t[k - 1]
                ),
            );
            return false;
        }
    }
    true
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

#[cfg(test)]
mod tests {
    use super::*;

    fn paths(e: Invalid) -> Vec<String> {
        e.0.into_iter().map(|e| e.path).collect()
    }

    #[test]
    fn parses_json_and_round_trips() {
        let v = json!({"name": "m", "dofs": ["a", "b"], "dt": 0.01,
                       "angles_deg": [[0, 0], [1, 2], [3, 4]]});
        let m = Motion::from_value(&v).unwrap();
        assert_eq!(m.n_intervals(), 2);
        assert_eq!(m.interval_dt(1), 0.01);
        assert!((m.dtheta_rad(1, 0) - 2f64.to_radians()).abs() < 1e-15);
        assert_eq!(Motion::from_value(&m.to_canonical_json()).unwrap(), m);
    }

    #[test]
    fn errors_name_fields() {
        let v = json!({"name": "m", "dofs": ["a", "a"], "times": [0, 0.1, 0.1],
                       "angles_deg": [[0, 0], [1, "x"], [3, 4]]});
        let p = paths(Motion::from_value(&v).unwrap_err());
        assert!(p.contains(&"/dofs/1".to_string()), "{p:?}");
        assert!(p.contains(&"/times/2".to_string()), "{p:?}");
        assert!(p.contains(&"/angles_deg/1/1".to_string()), "{p:?}");
        let v = json!({"name": "m", "dofs": ["a"], "dt": 0.01, "angles_deg": [[0]]});
        assert_eq!(paths(Motion::from_value(&v).unwrap_err()), ["/angles_deg"]);
        let v = json!({"name": "m", "dofs": ["a"], "dt": 0, "angles_deg": [[0], [1]]});
        assert_eq!(paths(Motion::from_value(&v).unwrap_err()), ["/dt"]);
    }

    #[test]
    fn posture_moment_arms_shape_is_checked() {
        let v = json!({"name": "m", "dofs": ["a"], "dt": 0.1, "angles_deg": [[0], [1]],
                       "muscles": ["x", "y"], "moment_arms": [[[0.01, 0.02]], [[0.01]]]});
        assert_eq!(
            paths(Motion::from_value(&v).unwrap_err()),
            ["/moment_arms/1/0"]
        );
    }

    #[test]
    fn unknown_fields_and_control_characters_are_named() {
        let v = json!({"name": "m\u{0}", "dofs": ["a", "b\u{7f}"], "dt": 0.01, "angle_deg": [],
                       "angles_deg": [[0, 0], [1, 2]], "source": "s\u{0}"});
        let e = Motion::from_value(&v).unwrap_err();
        assert!(
            e.0[0].message.contains("did you mean \"angles_deg\""),
            "{e:?}"
        );
        assert_eq!(paths(e), ["/angle_deg", "/name", "/source", "/dofs/1"]);
        let t = "name\u{0}\ninDegrees=yes\nendheader\ntime\ta\u{1}\tb\n0\t1\t1\n0.1\t2\t2\n";
        assert_eq!(
            paths(Motion::from_opensim(t).unwrap_err()),
            ["line 1", "line 4, column 2"]
        );
    }

    #[test]
    fn opensim_errors_name_line_and_column() {
        let t = "x\ninDegrees=yes\nendheader\ntime\ta\n0\t1\n0.1\tz\n";
        let e = Motion::from_opensim(t).unwrap_err();
        assert_eq!(paths(e), ["line 6, column a"]);
        let t = "x\nendheader\ntime\ta\n0\t1\n0.1\t2\n";
        assert_eq!(paths(Motion::from_opensim(t).unwrap_err()), ["line 2"]);
    }
}
