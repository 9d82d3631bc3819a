//! Motions from OpenSim storage files ([`crate::model::storage`]): every
//! non-time column a dof, and MuscleAnalysis moment-arm files.

use nalgebra::DMatrix;

use super::super::fields::{Invalid, Reader};
use super::super::limits::{MAX_DOFS, MAX_MOMENT_ARM_VALUES};
use super::super::storage::{Spec, read_table};
use super::{AngleUnit, Motion, MuscleColumns, Timing};

impl Motion {
    /// Parses an OpenSim motion/storage file (`.mot`, `.sto`) with
    /// `inDegrees=yes|no` in its header and at least 2 rows: every non-time
    /// column becomes a dof.
    pub fn from_opensim(text: &str) -> Result<Self, Invalid> {
        let t = read_table(
            text,
            &Spec {
                what: "joint-angle",
                max_columns: MAX_DOFS,
                min_rows: 2,
                row_noun: "postures",
                min_rows_why: "velocities need an interval",
                require_in_degrees: true,
            },
        )?;
        Ok(Motion {
            name: t.name.unwrap_or_else(|| "opensim-motion".to_string()),
            source: Some("OpenSim motion file".to_string()),
            dofs: t.columns.into_iter().map(|(_, n)| n).collect(),
            timing: Timing::Times(t.times),
            unit: if t.in_degrees == Some(false) {
                AngleUnit::Radians
            } else {
                AngleUnit::Degrees
            },
            angles: t.rows,
            muscles: None,
            endpoint_jacobians: None,
            conversion: None,
        })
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
        match &mut self.muscles {
            None => {
                self.muscles = Some(MuscleColumns {
                    muscles,
                    moment_arms: Some(matrices),
                    ..MuscleColumns::default()
                })
            }
            Some(c) if c.muscles == muscles => c.moment_arms = Some(matrices),
            Some(c) => {
                return Err(Invalid::one(
                    "moment_arm_files",
                    format!(
                        "the files' muscles ({}) are not the motion's muscle columns ({})",
                        muscles.join(", "),
                        c.muscles.join(", ")
                    ),
                ));
            }
        }
        Ok(())
    }
}
