//! A motion matched to a model: which columns drive which dofs, which muscles
//! take their per-frame data from the motion, and the per-frame quantities an
//! analysis uses (R_k, F_k, passive forces, J_k, length changes).

use nalgebra::{DMatrix, DVector};
use serde_json::{Value, json};

use super::super::fields::Invalid;
use super::super::limb::LimbModel;
use super::{Motion, Series};

impl Motion {
    /// Matches this motion to `model` by dof name, in any order. Motion columns
    /// that are not model dofs are ignored (a raw inverse-kinematics file of a
    /// full-body model fits a model of some of its coordinates); model dofs the
    /// motion lacks are held still; at least one column must be used. Muscles of
    /// the optional per-posture muscle columns that are not model muscles are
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
        let mut muscle_col = vec![None; model.n_muscles()];
        if let Some(c) = &self.muscles {
            let mut ignored = Vec::new();
            for (k, m) in c.muscles.iter().enumerate() {
                match model.muscle_index(m) {
                    Some(j) => muscle_col[j] = Some(k),
                    None => ignored.push(m.clone()),
                }
            }
            let split = || {
                let (mut given, mut absent) = (Vec::new(), Vec::new());
                for (mus, c) in model.muscles.iter().zip(&muscle_col) {
                    match c {
                        Some(_) => given.push(mus.name.clone()),
                        None => absent.push(mus.name.clone()),
                    }
                }
                SeriesUse {
                    given,
                    absent,
                    ignored: ignored.clone(),
                }
            };
            columns.moment_arms = c.moment_arms.as_ref().map(|_| split());
            for s in Series::ALL {
                if c.series(s).is_some() {
                    columns.series.push((s, split()));
                }
            }
        }
        Ok(BoundMotion {
            motion: self,
            model,
            motion_col,
            muscle_col,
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
    /// How each per-posture muscle series the motion has is used.
    pub series: Vec<(Series, SeriesUse)>,
}

/// Which model muscles take a per-posture quantity from the motion.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct SeriesUse {
    /// Model muscles the motion gives it for.
    pub given: Vec<String>,
    /// Model muscles the motion does not give it for (the model's constant).
    pub absent: Vec<String>,
    /// Muscles of the motion that are not model muscles.
    pub ignored: Vec<String>,
}

/// The moment arms' [`SeriesUse`]: `given` muscles have posture-dependent
/// moment arms, `absent` ones the model's constant R.
pub type MomentArmUse = SeriesUse;

impl SeriesUse {
    /// Model muscles with per-posture values (the moment arms' name for `given`).
    pub fn posture_dependent(&self) -> &[String] {
        &self.given
    }

    /// Model muscles without (the moment arms' name for `absent`).
    pub fn constant(&self) -> &[String] {
        &self.absent
    }
}

impl ColumnUse {
    /// `{used, ignored, missing[, moment_arms: {posture_dependent, constant,
    /// ignored}][, lengths|force_scales|passive_forces: {given, absent, ignored}]}`.
    pub fn to_json(&self) -> Value {
        let mut o = json!({"used": self.used, "ignored": self.ignored, "missing": self.missing});
        if let Some(a) = &self.moment_arms {
            o["moment_arms"] = json!({
                "posture_dependent": a.given,
                "constant": a.absent,
                "ignored": a.ignored,
            });
        }
        for (s, u) in &self.series {
            o[s.key()] = json!({"given": u.given, "absent": u.absent, "ignored": u.ignored});
        }
        o
    }

    /// How the series `s` is used, when the motion has it.
    pub fn series_use(&self, s: Series) -> Option<&SeriesUse> {
        self.series.iter().find(|(x, _)| *x == s).map(|(_, u)| u)
    }
}

/// A motion matched to a model (see [`Motion::bind`]). Indices are the
/// model's: dof i, muscle j; posture k, interval k (postures k and k+1).
#[derive(Debug, Clone)]
pub struct BoundMotion<'a> {
    pub motion: &'a Motion,
    pub model: &'a LimbModel,
    /// For each model dof, the motion column that drives it (None: held still).
    motion_col: Vec<Option<usize>>,
    /// For each model muscle, its column in the motion's muscle columns.
    muscle_col: Vec<Option<usize>>,
    pub columns: ColumnUse,
}

impl BoundMotion<'_> {
    pub fn n_postures(&self) -> usize {
        self.motion.n_postures()
    }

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
        self.arms().is_some() && self.muscle_col[j].is_some()
    }

    fn arms(&self) -> Option<&Vec<DMatrix<f64>>> {
        self.motion.muscles.as_ref()?.moment_arms.as_ref()
    }

    /// Muscle j's value of series `s` at posture k, when the motion gives it.
    fn series_at(&self, s: Series, j: usize, k: usize) -> Option<f64> {
        let rows = self.motion.muscles.as_ref()?.series(s)?;
        Some(rows[k][self.muscle_col[j]?])
    }

    /// r_ij at posture k: the motion's when it carries per-posture moment arms
    /// for muscle j and dof i is one of its columns, else the model's constant.
    pub fn moment_arm_at(&self, i: usize, j: usize, k: usize) -> f64 {
        match (self.arms(), self.muscle_col[j], self.motion_col[i]) {
            (Some(mats), Some(col), Some(row)) => mats[k][(row, col)],
            _ => self.model.moment_arms[(i, j)],
        }
    }

    /// r_ij used over interval k: the mean of its two postures' moment arms
    /// (the model's constant R_ij where the motion has none).
    pub fn moment_arm(&self, i: usize, j: usize, k: usize) -> f64 {
        match (self.arms(), self.muscle_col[j], self.motion_col[i]) {
            (Some(mats), Some(col), Some(row)) => {
                0.5 * (mats[k][(row, col)] + mats[k + 1][(row, col)])
            }
            _ => self.model.moment_arms[(i, j)],
        }
    }

    /// R_k (model dofs x model muscles) at posture k, by [`Self::moment_arm_at`].
    pub fn moment_arms_at(&self, k: usize) -> DMatrix<f64> {
        let (m, n) = (self.model.n_dofs(), self.model.n_muscles());
        DMatrix::from_fn(m, n, |i, j| self.moment_arm_at(i, j, k))
    }

    /// Whether the motion gives muscle j's musculotendon length at every posture.
    pub fn has_lengths(&self, j: usize) -> bool {
        self.series_at(Series::Lengths, j, 0).is_some()
    }

    /// L_j(k+1) - L_j(k) (m) from the motion's lengths, when it has them.
    pub fn length_change(&self, j: usize, k: usize) -> Option<f64> {
        Some(self.series_at(Series::Lengths, j, k + 1)? - self.series_at(Series::Lengths, j, k)?)
    }

    /// The length change over interval k that the moment arms give:
    /// -sum_i r_ij dq_ik with r the interval's mean (m).
    pub fn length_change_from_moment_arms(&self, j: usize, k: usize) -> f64 {
        -(0..self.model.n_dofs())
            .filter(|&i| self.drives(i))
            .map(|i| self.moment_arm(i, j, k) * self.dtheta(i, k))
            .sum::<f64>()
    }

    /// F_k (N) at posture k: max_isometric_force_j times the motion's force
    /// scale of muscle j at k, or the model's strength where it has none.
    pub fn strengths_at(&self, k: usize) -> DVector<f64> {
        DVector::from_iterator(
            self.model.n_muscles(),
            (self.model.muscles.iter().enumerate()).map(|(j, mus)| {
                match self.series_at(Series::ForceScales, j, k) {
                    Some(s) => mus.max_isometric_force * s,
                    None => mus.strength(),
                }
            }),
        )
    }

    /// A_k = R_k diag(F_k): joint torques per unit activation at posture k.
    pub fn torque_matrix_at(&self, k: usize) -> DMatrix<f64> {
        let mut a = self.moment_arms_at(k);
        for (j, f) in self.strengths_at(k).iter().enumerate() {
            a.column_mut(j).scale_mut(*f);
        }
        a
    }

    /// f_k (N): each muscle's passive fibre force along the tendon at posture
    /// k, 0 where the motion gives none (see `columns` for which).
    pub fn passive_forces_at(&self, k: usize) -> DVector<f64> {
        DVector::from_iterator(
            self.model.n_muscles(),
            (0..self.model.n_muscles())
                .map(|j| self.series_at(Series::PassiveForces, j, k).unwrap_or(0.0)),
        )
    }

    /// R_k f_k: the joint moments of the passive fibre forces at posture k
    /// (N m, or N for a translational dof), which the activations add to.
    pub fn passive_torques_at(&self, k: usize) -> DVector<f64> {
        self.moment_arms_at(k) * self.passive_forces_at(k)
    }

    /// J_k (6 x model dofs) at posture k from the motion's endpoint Jacobians,
    /// columns in the model's dof order. None when the motion has none, or
    /// when a model dof has no motion column (its column at the frame is not
    /// known: [`ColumnUse::missing`] names such dofs).
    pub fn jacobian_at(&self, k: usize) -> Option<DMatrix<f64>> {
        let j = &self.motion.endpoint_jacobians.as_ref()?[k];
        let cols: Option<Vec<usize>> = self.motion_col.iter().copied().collect();
        let cols = cols?;
        Some(DMatrix::from_fn(6, cols.len(), |r, i| j[(r, cols[i])]))
    }
}
