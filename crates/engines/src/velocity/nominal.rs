//! Nominal normalised fibre velocities from joint kinematics (the paper's Eqs. 2-4).

use crate::model::motion::bind::BoundMotion;
use crate::model::{FieldError, Invalid};

/// Largest accepted |velocity| bound, fibre lengths per second. Anything beyond
/// is a unit or time-step mistake, and the bound keeps the Monte Carlo's
/// fixed-point sums (see `monte_carlo`) far from overflow.
pub const MAX_ABS_VELOCITY: f64 = 1e12;

/// The dof index of the entry that carries a muscle's length residual (see
/// [`Kinematics`]): no dof, so no moment-arm factor.
pub const LENGTH_RESIDUAL: usize = usize::MAX;

/// The motion's kinematics folded into the moment arms, one dense series per
/// (dof, muscle) pair that moves the muscle:
///
/// base_ijk = -r_ijk dtheta_ik / (dt_k l_o,j)
///
/// so that the normalised velocity of muscle j over interval k is
/// vbar_jk = sum_i base_ijk (Eq. 2-4: s = -R^T dtheta, v = s / dt, vbar = v / l_o),
/// positive = lengthening. When the motion carries muscle j's musculotendon
/// lengths L_jk (OpenSim's own path lengths), the nominal velocity is their
/// change instead, (L_j,k+1 - L_jk) / (dt_k l_o,j): one more entry, dof
/// [`LENGTH_RESIDUAL`], holds the part the moment arms do not explain,
///
/// base_*jk = (L_j,k+1 - L_jk) / (dt_k l_o,j) - sum_i base_ijk
///
/// (the trapezoid rule's error, and the length jumps of path points that switch
/// on or off). A Monte Carlo iteration with moment-arm factors f_ij and
/// fibre-length factors g_j gives vbar_jk = (1/g_j) (sum_i f_ij base_ijk +
/// base_*jk): the moment-arm uncertainty perturbs the length change the moment
/// arms account for, around the nominal.
#[derive(Debug, Clone)]
pub struct Kinematics {
    /// m: the model's dofs (draw indices are laid out over all of them).
    pub n_dofs: usize,
    /// n: the model's muscles.
    pub n_muscles: usize,
    /// K = postures - 1.
    pub n_intervals: usize,
    /// (dof i, muscle j) of each entry; muscle-major, dof-minor, a muscle's
    /// length residual (dof [`LENGTH_RESIDUAL`]) last.
    pub entries: Vec<(usize, usize)>,
    /// base[e * K + k] for entry e, interval k.
    pub base: Vec<f64>,
    /// Entries of muscle j are `muscle_start[j]..muscle_start[j + 1]`.
    pub muscle_start: Vec<usize>,
    /// Interval midpoints (s).
    pub time_s: Vec<f64>,
    /// l_o of each muscle (m).
    pub optimal_fiber_length: Vec<f64>,
}

impl Kinematics {
    /// Builds base_ijk (and base_*jk where the motion has lengths) from a bound
    /// motion. Entries whose series is all zero (held dof, zero moment arm) are
    /// left out. Errors: a muscle without
    /// `optimal_fiber_length` (at `/muscles/j/optimal_fiber_length`), or
    /// velocities beyond [`MAX_ABS_VELOCITY`].
    pub fn new(bound: &BoundMotion) -> Result<Self, Invalid> {
        let model = bound.model;
        let (m, n, kk) = (model.n_dofs(), model.n_muscles(), bound.n_intervals());
        let mut errors = Vec::new();
        let mut l_o = Vec::with_capacity(n);
        for (j, mus) in model.muscles.iter().enumerate() {
            match mus.optimal_fiber_length {
                Some(l) => l_o.push(l),
                None => {
                    errors.push(FieldError::new(
                        format!("/muscles/{j}/optimal_fiber_length"),
                        format!(
                            "muscle {:?} has no optimal_fiber_length (resting fibre length l_o, m); velocity analyses need it for every muscle",
                            mus.name
                        ),
                    ));
                    l_o.push(f64::NAN);
                }
            }
        }
        if !errors.is_empty() {
            return Err(Invalid(errors));
        }
        let motion = bound.motion;
        let dt: Vec<f64> = (0..kk).map(|k| motion.interval_dt(k)).collect();
        let time_s = (0..kk).map(|k| motion.interval_midpoint(k)).collect();
        let mut entries = Vec::new();
        let mut base = Vec::new();
        let mut muscle_start = Vec::with_capacity(n + 1);
        let mut series = vec![0.0; kk];
        for (j, &l_oj) in l_o.iter().enumerate() {
            muscle_start.push(entries.len());
            for i in (0..m).filter(|&i| bound.drives(i)) {
                let mut any = false;
                for k in 0..kk {
                    // `+ 0.0` turns -0.0 into +0.0, so w * base never yields -0.0.
                    let s = -bound.moment_arm(i, j, k) * bound.dtheta(i, k) / (dt[k] * l_oj) + 0.0;
                    any |= s != 0.0;
                    series[k] = s;
                }
                if any {
                    entries.push((i, j));
                    base.extend_from_slice(&series);
                }
            }
            if bound.has_lengths(j) {
                // The moment arms' sum in the nominal's order, then the residual.
                let first = muscle_start[j];
                let mut any = false;
                for k in 0..kk {
                    let explained = (first..entries.len()).fold(0.0, |acc, e| {
                        if e == first {
                            base[e * kk + k]
                        } else {
                            acc + base[e * kk + k]
                        }
                    });
                    let dl = bound.length_change(j, k).expect("has lengths");
                    let s = dl / (dt[k] * l_oj) - explained + 0.0;
                    any |= s != 0.0;
                    series[k] = s;
                }
                if any {
                    entries.push((LENGTH_RESIDUAL, j));
                    base.extend_from_slice(&series);
                }
            }
        }
        muscle_start.push(entries.len());
        let kin = Kinematics {
            n_dofs: m,
            n_muscles: n,
            n_intervals: kk,
            entries,
            base,
            muscle_start,
            time_s,
            optimal_fiber_length: l_o,
        };
        // sum_i |base_ijk| bounds |vbar| for factors in [0, 2] up to a factor 2 / (1 - spread_l).
        for j in 0..n {
            for k in 0..kk {
                let s: f64 = kin.entries_of(j).map(|e| kin.base[e * kk + k].abs()).sum();
                if !s.is_finite() || s > MAX_ABS_VELOCITY {
                    return Err(Invalid::one(
                        "",
                        format!(
                            "muscle {:?}: |velocity| bound {s:e} fibre lengths/s at interval {k} exceeds {MAX_ABS_VELOCITY:e}; check dt, angle units and moment-arm units",
                            model.muscles[j].name
                        ),
                    ));
                }
            }
        }
        Ok(kin)
    }

    /// Entry indices of muscle j.
    pub fn entries_of(&self, j: usize) -> std::ops::Range<usize> {
        self.muscle_start[j]..self.muscle_start[j + 1]
    }

    /// Series base_ij. for entry e.
    pub fn series(&self, e: usize) -> &[f64] {
        &self.base[e * self.n_intervals..(e + 1) * self.n_intervals]
    }

    /// Nominal vbar_jk = sum_i base_ijk, one row per muscle (the summation order
    /// is the Monte Carlo's, so unit factors reproduce these bits exactly).
    pub fn nominal(&self) -> Vec<Vec<f64>> {
        (0..self.n_muscles)
            .map(|j| {
                let es = self.entries_of(j);
                if es.is_empty() {
                    return vec![0.0; self.n_intervals];
                }
                let mut v = self.series(es.start).to_vec();
                for e in es.start + 1..es.end {
                    for (vk, b) in v.iter_mut().zip(self.series(e)) {
                        *vk += b;
                    }
                }
                v
            })
            .collect()
    }
}
