//! The static force task of one limb: R F a = J^T [f; 0], lo <= a <= hi.

use std::collections::BTreeMap;

use nalgebra::{DMatrix, DVector, Vector3};
use serde_json::Value;

use crate::model::LimbModel;
use crate::model::fields::{Invalid, Reader, child};

/// Per-muscle activation limits [lo, hi] within [0, 1] (default [0, 1]):
/// `[0, 0]` models a lost muscle, `[0.6, 1]` a hypertonic floor, `[0, 0.5]` weakness.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ActivationLimits(pub BTreeMap<String, (f64, f64)>);

impl ActivationLimits {
    /// Reads `{"sol": [0, 0], ...}` at `path`: each [lo, hi] with 0 <= lo <= hi <= 1.
    /// Muscle names are checked against the model by `ForceProblem::new`.
    pub fn read(r: &mut Reader, v: &Value, path: &str) -> Option<Self> {
        let obj = r.object(v, path)?;
        let mut out = BTreeMap::new();
        for (name, lim) in obj {
            let p = child(path, name);
            let Some(x) = r.vector(lim, &p, Some(2)) else {
                continue;
            };
            if !(0.0 <= x[0] && x[0] <= x[1] && x[1] <= 1.0) {
                r.error(
                    &p,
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

    /// The lower and upper limit of each of `model`'s muscles, in its order
    /// ([0, 1] where not given); a name the model lacks is refused.
    pub fn bounds(&self, model: &LimbModel) -> Result<(Vec<f64>, Vec<f64>), Invalid> {
        let n = model.n_muscles();
        let (mut lower, mut upper) = (vec![0.0; n], vec![1.0; n]);
        for (name, &(lo, hi)) in &self.0 {
            let i = model.muscle_index(name).ok_or_else(|| {
                Invalid::one(
                    child("/activation_limits", name),
                    format!("unknown muscle {name:?}"),
                )
            })?;
            lower[i] = lo;
            upper[i] = hi;
        }
        Ok((lower, upper))
    }
}

/// A limb prepared for force analyses.
#[derive(Debug, Clone)]
pub struct ForceProblem {
    /// A = R diag(F), m x n: joint torque per unit activation.
    pub a: DMatrix<f64>,
    /// J_v^T, m x 3: joint torque per unit endpoint force (zero endpoint moment).
    pub jv_t: DMatrix<f64>,
    pub lower: Vec<f64>,
    pub upper: Vec<f64>,
    pub muscles: Vec<String>,
}

impl ForceProblem {
    pub fn new(model: &LimbModel, limits: &ActivationLimits) -> Result<Self, Invalid> {
        let j = model.require_jacobian()?;
        let (lower, upper) = limits.bounds(model)?;
        Ok(Self::at_posture(
            model.torque_matrix(),
            j,
            lower,
            upper,
            model.muscle_names(),
        ))
    }

    /// The limb at one posture of a motion: A = R_k diag(F_k) and the
    /// endpoint Jacobian J_k (6 x m; its linear rows 0..3 give J_v).
    pub fn at_posture(
        a: DMatrix<f64>,
        j: &DMatrix<f64>,
        lower: Vec<f64>,
        upper: Vec<f64>,
        muscles: Vec<String>,
    ) -> Self {
        ForceProblem {
            a,
            jv_t: j.rows(0, 3).transpose(),
            lower,
            upper,
            muscles,
        }
    }

    /// A joint-torque task without an endpoint (A a = tau for a given tau, as
    /// in a motion's frames): `a` = A, J_v^T zero.
    pub fn of_torques(
        a: DMatrix<f64>,
        lower: Vec<f64>,
        upper: Vec<f64>,
        muscles: Vec<String>,
    ) -> Self {
        let m = a.nrows();
        ForceProblem {
            a,
            jv_t: DMatrix::zeros(m, 3),
            lower,
            upper,
            muscles,
        }
    }

    pub fn n_dofs(&self) -> usize {
        self.a.nrows()
    }

    pub fn n_muscles(&self) -> usize {
        self.a.ncols()
    }

    /// tau_d = J_v^T d: the joint torques that hold a unit force along d.
    pub fn tau(&self, d: &Vector3<f64>) -> DVector<f64> {
        &self.jv_t * d
    }

    pub fn muscle_index(&self, name: &str) -> Option<usize> {
        self.muscles.iter().position(|m| m == name)
    }

    /// Each muscle's line of action: the endpoint force f_j it produces alone at
    /// full activation, J_v^T f_j = R_j F_j (column j of A), in the least-squares
    /// sense when the limb has more than 3 dofs: (J_v J_v^T) f_j = J_v A_j.
    /// None when J_v^T has rank below 3. Over its limits the muscle produces
    /// the segment from lower_j f_j to upper_j f_j.
    pub fn lines_of_action(&self) -> Option<Vec<Vector3<f64>>> {
        let normal = (self.jv_t.transpose() * &self.jv_t).cholesky()?;
        let f = normal.solve(&(self.jv_t.transpose() * &self.a));
        Some(
            f.column_iter()
                .map(|c| Vector3::new(c[0], c[1], c[2]))
                .collect(),
        )
    }
}
