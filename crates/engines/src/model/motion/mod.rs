//! Motions (joint-angle histories, with optional per-frame muscle and endpoint
//! data) for the motion analyses: FORMAT.md's JSON form and OpenSim
//! `.mot`/`.sto` files.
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
//! - optional per-frame muscle columns (extension): `muscles` names them, and
//!   each of `moment_arms` (one dofs x muscles matrix per posture, metres,
//!   FORMAT.md's sign; interval k then uses r_ij = (r_ij(theta_k) +
//!   r_ij(theta_{k+1})) / 2), `lengths` (musculotendon lengths, m),
//!   `force_scales` (dimensionless, >= 0) and `passive_forces` (passive fibre
//!   force along the tendon, N, >= 0) holds one row of one value per muscle per
//!   posture; at least one of them comes with `muscles`. Muscles of the model
//!   not listed keep the model's constants. From OpenSim,
//!   [`Motion::attach_opensim_moment_arms`] reads MuscleAnalysis's
//!   per-coordinate `*_MomentArm_<coordinate>.sto` files into this form;
//! - optional `endpoint_jacobians` (extension): one 6 x dofs matrix per posture
//!   (rows vx vy vz wx wy wz, columns the motion's `dofs`);
//! - optional `conversion` (extension, [`super::conversion`]).
//!
//! OpenSim `.mot`/`.sto` files: [`Motion::from_opensim`]; [`Motion::from_bytes`]
//! accepts either form. Limits: [`crate::model::limits`] (postures, per-posture
//! values, file size, and the model limits on dofs and muscles).
//!
//! Binding a motion to a model ([`Motion::bind`], `bind.rs`) matches dofs by
//! name in any order: motion columns the model lacks are ignored, model dofs the
//! motion lacks are held still, and both are reported. Values of the model's
//! translational dofs are metres, whatever the angle unit (as in OpenSim `.mot`
//! files).

pub mod bind;
mod json;
pub(crate) mod opensim;

use nalgebra::DMatrix;
use serde_json::{Map, Value, json};

use super::fields::{Invalid, Reader, check_increasing, parse_json};
use super::limb::matrix_rows;
use super::limits::MAX_POSTURES;

/// Fields of the JSON form; any other is refused (a misspelt optional field is
/// not silently dropped). `id`, as `GET /v1/motions/{id}` returns it, is ignored.
pub const MOTION_FIELDS: [&str; 15] = [
    "name",
    "source",
    "dofs",
    "dt",
    "times",
    "angles_deg",
    "angles_rad",
    "muscles",
    "moment_arms",
    "lengths",
    "force_scales",
    "passive_forces",
    "endpoint_jacobians",
    "conversion",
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

/// A per-posture muscle series: one kind of value per posture and muscle.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Series {
    /// Musculotendon length L (m).
    Lengths,
    /// Factor on the maximal isometric force (dimensionless, >= 0).
    ForceScales,
    /// Passive fibre force along the tendon (N, >= 0).
    PassiveForces,
}

impl Series {
    pub const ALL: [Series; 3] = [Series::Lengths, Series::ForceScales, Series::PassiveForces];

    /// The JSON member.
    pub fn key(self) -> &'static str {
        match self {
            Series::Lengths => "lengths",
            Series::ForceScales => "force_scales",
            Series::PassiveForces => "passive_forces",
        }
    }

    /// Whether a value is admissible: lengths > 0, the others >= 0.
    fn admits(self, x: f64) -> bool {
        x.is_finite()
            && match self {
                Series::Lengths => x > 0.0,
                _ => x >= 0.0,
            }
    }

    /// What `admits` requires, for messages.
    fn expected(self) -> &'static str {
        match self {
            Series::Lengths => "> 0 (m)",
            Series::ForceScales => ">= 0",
            Series::PassiveForces => ">= 0 (N)",
        }
    }
}

/// Per-posture data of named muscles (the columns of `muscles`).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct MuscleColumns {
    /// Muscle names, one per column.
    pub muscles: Vec<String>,
    /// One matrix per posture, rows = the motion's dofs, columns = `muscles` (m).
    pub moment_arms: Option<Vec<DMatrix<f64>>>,
    /// Musculotendon lengths, one row per posture (m).
    pub lengths: Option<Vec<Vec<f64>>>,
    /// Force scales, one row per posture.
    pub force_scales: Option<Vec<Vec<f64>>>,
    /// Passive fibre forces along the tendon, one row per posture (N).
    pub passive_forces: Option<Vec<Vec<f64>>>,
}

impl MuscleColumns {
    pub fn series(&self, s: Series) -> Option<&Vec<Vec<f64>>> {
        match s {
            Series::Lengths => self.lengths.as_ref(),
            Series::ForceScales => self.force_scales.as_ref(),
            Series::PassiveForces => self.passive_forces.as_ref(),
        }
    }

    fn series_mut(&mut self, s: Series) -> &mut Option<Vec<Vec<f64>>> {
        match s {
            Series::Lengths => &mut self.lengths,
            Series::ForceScales => &mut self.force_scales,
            Series::PassiveForces => &mut self.passive_forces,
        }
    }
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
    /// Per-posture muscle data, when the motion carries any.
    pub muscles: Option<MuscleColumns>,
    /// One endpoint Jacobian (6 x dofs) per posture.
    pub endpoint_jacobians: Option<Vec<DMatrix<f64>>>,
    /// The converter's report ([`super::conversion`]), kept as given.
    pub conversion: Option<Value>,
}

impl Motion {
    /// Parses a motion file of either form: JSON (first non-blank byte `{`) or an
    /// OpenSim `.mot`/`.sto` text file.
    pub fn from_bytes(bytes: &[u8]) -> Result<Self, Invalid> {
        let first = bytes.iter().find(|b| !b.is_ascii_whitespace());
        if first == Some(&b'{') {
            return Self::from_json_bytes(bytes);
        }
        Self::from_opensim(crate::model::storage::text_of(bytes)?)
    }

    /// Parses and validates the JSON form, reporting every faulty field.
    pub fn from_json_bytes(text: &[u8]) -> Result<Self, Invalid> {
        Self::from_value(&parse_json(text)?)
    }

    /// Whether the motion carries per-posture moment arms.
    pub fn has_posture_moment_arms(&self) -> bool {
        self.muscles
            .as_ref()
            .is_some_and(|c| c.moment_arms.is_some())
    }

    /// Re-checks the invariants the parsers establish (the fields are public, so a
    /// motion built in code may break them): at least 2 postures, one finite angle
    /// per dof in each, valid timing, the shapes and values of the per-posture data.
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
        if let Some(c) = &self.muscles {
            let n = c.muscles.len();
            if let Some(mats) = &c.moment_arms {
                check_matrices(&mut r, "/moment_arms", mats, p, m, n);
            }
            for s in Series::ALL {
                let Some(rows) = c.series(s) else { continue };
                let bad = rows.len() != p
                    || rows
                        .iter()
                        .any(|row| row.len() != n || !row.iter().all(|&x| s.admits(x)));
                if bad {
                    r.error(
                        format!("/{}", s.key()),
                        format!(
                            "expected one row of {n} numbers {} per posture ({p})",
                            s.expected()
                        ),
                    );
                }
            }
        }
        if let Some(mats) = &self.endpoint_jacobians {
            check_matrices(&mut r, "/endpoint_jacobians", mats, p, 6, m);
        }
        r.finish(())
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
        if let Some(c) = &self.muscles {
            o.insert("muscles".into(), json!(c.muscles));
            if let Some(mats) = &c.moment_arms {
                o.insert("moment_arms".into(), matrices(mats));
            }
            for s in Series::ALL {
                if let Some(rows) = c.series(s) {
                    o.insert(s.key().into(), json!(rows));
                }
            }
        }
        if let Some(mats) = &self.endpoint_jacobians {
            o.insert("endpoint_jacobians".into(), matrices(mats));
        }
        if let Some(c) = &self.conversion {
            o.insert("conversion".into(), c.clone());
        }
        Value::Object(o)
    }
}

/// Matrices as arrays of rows.
fn matrices(mats: &[DMatrix<f64>]) -> Value {
    Value::Array(mats.iter().map(matrix_rows).collect())
}

/// Requires one finite `rows x cols` matrix per posture (`p`) at `path`.
fn check_matrices(
    r: &mut Reader,
    path: &str,
    mats: &[DMatrix<f64>],
    p: usize,
    rows: usize,
    cols: usize,
) {
    if mats.len() != p {
        r.error(
            path,
            format!(
                "expected one matrix per posture ({p}), found {}",
                mats.len()
            ),
        );
    }
    for (k, a) in mats.iter().enumerate() {
        if a.nrows() != rows || a.ncols() != cols || a.iter().any(|x| !x.is_finite()) {
            r.error(
                format!("{path}/{k}"),
                format!("expected a {rows} x {cols} matrix of finite numbers"),
            );
        }
    }
}

#[cfg(test)]
mod tests;
