//! Muscle fibre velocities from joint kinematics and their Monte Carlo over
//! uncertain moment arms (Valero-Cuevas et al. 2015, "Human arm model").
//!
//! For a posture change dtheta over dt (the paper's Eqs. 2-4, FORMAT.md):
//!
//! s = -R^T dtheta,   v = s / dt,   vbar = v / l_o
//!
//! with dtheta_i in rad for a rotational dof and in m for a translational one
//! (whose row of R is then dimensionless). s is the musculotendon length change,
//! taken as the fibre's: the tendon is assumed rigid (and pennation constant).
//!
//! in fibre lengths per second, with the **physical sign: positive = lengthening
//! (eccentric), negative = shortening (concentric)**. The paper writes the same
//! equation but labels negative values "eccentric"; under its own moment-arm
//! convention that label is reversed (FORMAT.md, SOURCES.md). Results say so.
//!
//! Entry point: [`analyse`]. Pure computation: no I/O, no HTTP types.

pub mod monte_carlo;
pub mod nominal;
pub mod params;
pub mod result;

use crate::control::{Cancelled, Control};
use crate::model::{Invalid, LimbModel, Motion};

pub use monte_carlo::{ConvergenceQuantity, McConfig, MonteCarloStats};
pub use nominal::Kinematics;
pub use params::{
    DEFAULT_ITERATIONS, DEFAULT_MOMENT_ARM_SPREAD, DEFAULT_THRESHOLD, MAX_FIBER_LENGTH_SPREAD,
    MAX_ITERATIONS, MAX_RESULT_CELLS, MAX_SEED, MAX_TERMS, MAX_WORK, MonteCarloParams,
    PATH_SWITCH_TOLERANCE, VelocityParams,
};
pub use result::{Exceedance, LengthChanges, UnknownMuscles, VelocityResult, narrow_json};

/// Why an analysis did not produce a result.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum VelocityError {
    /// The model, motion or parameters do not fit together; paths point into the
    /// model (`/muscles/j/...`), the motion (`/dofs/k`) or the parameters.
    #[error(transparent)]
    Invalid(#[from] Invalid),
    #[error(transparent)]
    Cancelled(#[from] Cancelled),
}

/// Nominal fibre velocities of `model` along `motion`, exceedances of the
/// threshold and, when requested, the Monte Carlo (see [`monte_carlo`]).
///
/// vbar_jk = -sum_i r_ijk (theta_{k+1,i} - theta_{k,i}) / (dt_k l_o,j), one value
/// per interval k (time-stamped at its midpoint), positive = lengthening.
pub fn analyse(
    model: &LimbModel,
    motion: &Motion,
    params: &VelocityParams,
    control: &Control,
) -> Result<VelocityResult, VelocityError> {
    let setup = Setup::new(model, motion, params)?;
    let monte_carlo = match &setup.monte_carlo {
        None => {
            control.set_total(1);
            control.advance(1);
            None
        }
        Some(cfg) => Some(monte_carlo::run(&setup.kin, cfg, control)?),
    };
    Ok(setup.result(model, motion, params, monte_carlo))
}

/// An analysis checked and ready for its Monte Carlo: the kinematics, the
/// nominal velocities and the Monte Carlo's configuration (None: not requested).
/// A split job builds it in every chunk and in the merge.
pub struct Setup {
    pub kin: Kinematics,
    pub monte_carlo: Option<McConfig>,
    nominal: Vec<Vec<f64>>,
    columns: crate::model::motion::bind::ColumnUse,
    length_changes: Option<LengthChanges>,
}

impl Setup {
    /// Binds the motion to the model and checks the limits (cells, terms, work).
    pub fn new(
        model: &LimbModel,
        motion: &Motion,
        params: &VelocityParams,
    ) -> Result<Setup, VelocityError> {
        let bound = motion.bind(model)?;
        let (n, kk) = (model.n_muscles(), motion.n_intervals());
        let cells = n.saturating_mul(kk);
        // One more series per muscle for a length residual.
        let terms = (motion.dofs.len() + 1).saturating_mul(cells);
        if cells > MAX_RESULT_CELLS || terms > MAX_TERMS {
            return Err(Invalid::one(
                "/angles_deg",
                format!(
                    "{n} muscles x {kk} intervals (x {} dofs) exceed the limits of {MAX_RESULT_CELLS} muscle-intervals and {MAX_TERMS} terms; use a shorter motion",
                    motion.dofs.len()
                ),
            )
            .into());
        }
        let kin = Kinematics::new(&bound)?;
        let nominal = kin.nominal();
        let monte_carlo = match &params.monte_carlo {
            None => None,
            Some(mc) => Some(mc_config(model, &kin, &nominal, params, mc)?),
        };
        Ok(Setup {
            kin,
            monte_carlo,
            nominal,
            columns: bound.columns.clone(),
            length_changes: length_changes(&bound),
        })
    }

    /// The analysis' result with the Monte Carlo's statistics.
    pub fn result(
        self,
        model: &LimbModel,
        motion: &Motion,
        params: &VelocityParams,
        monte_carlo: Option<MonteCarloStats>,
    ) -> VelocityResult {
        VelocityResult {
            model: model.name.clone(),
            motion: motion.name.clone(),
            muscles: model.muscle_names(),
            time_s: self.kin.time_s.clone(),
            exceeding: result::exceedances(&self.nominal, &self.kin.time_s, params.threshold),
            nominal: self.nominal,
            threshold: params.threshold,
            monte_carlo,
            params: params.clone(),
            columns: self.columns,
            length_changes: self.length_changes,
        }
    }
}

/// Which muscles' nominal velocities come from the motion's lengths, and the
/// intervals where their length change departs from the moment arms' by more
/// than [`PATH_SWITCH_TOLERANCE`] (for muscles with per-posture moment arms
/// too). None when the motion has no lengths for any model muscle.
fn length_changes(bound: &crate::model::motion::bind::BoundMotion) -> Option<LengthChanges> {
    let n = bound.model.n_muscles();
    let muscles: Vec<usize> = (0..n).filter(|&j| bound.has_lengths(j)).collect();
    if muscles.is_empty() {
        return None;
    }
    let switches = (muscles.iter().copied())
        .filter(|&j| bound.posture_dependent(j))
        .filter_map(|j| {
            let ks: Vec<usize> = (0..bound.n_intervals())
                .filter(|&k| {
                    let dl = bound.length_change(j, k).expect("has lengths");
                    (dl - bound.length_change_from_moment_arms(j, k)).abs() > PATH_SWITCH_TOLERANCE
                })
                .collect();
            (!ks.is_empty()).then_some((j, ks))
        })
        .collect();
    Some(LengthChanges { muscles, switches })
}

/// The Monte Carlo's configuration, checked against its limits (cells, work).
fn mc_config(
    model: &LimbModel,
    kin: &Kinematics,
    nominal: &[Vec<f64>],
    params: &VelocityParams,
    mc: &MonteCarloParams,
) -> Result<McConfig, Invalid> {
    let convergence_muscle = match &params.convergence_muscle {
        Some(name) => model.muscle_index(name).ok_or_else(|| {
            Invalid::one(
                "/convergence_muscle",
                format!("{name:?} is not a muscle of model {:?}", model.name),
            )
        })?,
        None => default_convergence_muscle(nominal, params.convergence_quantity),
    };
    let cells = kin.n_muscles * kin.n_intervals;
    if cells > monte_carlo::MAX_CELLS {
        return Err(Invalid::one(
            "/monte_carlo",
            format!(
                "the Monte Carlo accepts at most {} muscles x intervals, this model and motion have {cells}",
                monte_carlo::MAX_CELLS
            ),
        ));
    }
    let work = (kin.entries.len() as u64 * kin.n_intervals as u64 + cells as u64)
        .saturating_mul(mc.iterations);
    if work > MAX_WORK {
        return Err(Invalid::one(
            "/monte_carlo/iterations",
            format!(
                "{} iterations of this model and motion need {work} updates, more than the limit {MAX_WORK}; use fewer iterations",
                mc.iterations
            ),
        ));
    }
    Ok(McConfig {
        iterations: mc.iterations,
        moment_arm_spread: mc.moment_arm_spread,
        fiber_length_spread: mc.fiber_length_spread,
        seed: mc.seed,
        threshold: params.threshold,
        convergence_muscle,
        convergence_quantity: params.convergence_quantity,
    })
}

/// The muscle with the largest nominal value of the quantity: lengthening
/// (max_k vbar), shortening (-min_k vbar) or magnitude (max_k |vbar|); first on ties.
pub fn default_convergence_muscle(nominal: &[Vec<f64>], q: ConvergenceQuantity) -> usize {
    let mut best = (0, f64::NEG_INFINITY);
    for (j, row) in nominal.iter().enumerate() {
        let pmax = row.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        let pmin = row.iter().copied().fold(f64::INFINITY, f64::min);
        let p = match q {
            ConvergenceQuantity::PeakLengthening => pmax,
            ConvergenceQuantity::PeakShortening => -pmin,
            ConvergenceQuantity::PeakMagnitude => pmax.max(-pmin),
        };
        if p > best.1 {
            best = (j, p);
        }
    }
    best.0
}
