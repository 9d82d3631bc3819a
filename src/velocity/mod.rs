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
pub mod result;
pub mod rng;

use serde_json::{Value, json};

use crate::control::{Cancelled, Control};
use crate::model::fields::{Reader, child};
use crate::model::{Invalid, LimbModel, Motion};

pub use monte_carlo::{ConvergenceQuantity, McConfig, MonteCarloStats};
pub use nominal::Kinematics;
pub use result::{Exceedance, LengthChanges, UnknownMuscles, VelocityResult, narrow_json};

/// Most Monte Carlo iterations accepted.
pub const MAX_ITERATIONS: u64 = 10_000_000;
/// Iterations when `monte_carlo` is given without `iterations`.
pub const DEFAULT_ITERATIONS: u64 = 1000;
/// Moment-arm spread when not given (the paper's +-25%).
pub const DEFAULT_MOMENT_ARM_SPREAD: f64 = 0.25;
/// Largest accepted fibre-length spread (l_o scaled by down to 0.1).
pub const MAX_FIBER_LENGTH_SPREAD: f64 = 0.9;
/// Default threshold on |vbar|, fibre lengths per second (the paper's 5).
pub const DEFAULT_THRESHOLD: f64 = 5.0;
/// Largest accepted seed: 2^53 - 1, so that every seed is exact as a JSON
/// number in any client and in content-derived ids.
pub const MAX_SEED: u64 = (1 << 53) - 1;
/// Most Monte Carlo work accepted: iterations x (non-zero moment-arm series x
/// intervals + muscles x intervals), about a few minutes of one core.
pub const MAX_WORK: u64 = 200_000_000_000;

/// Most muscles x intervals of one analysis (the nominal series and result
/// size): 5,000,000.
pub const MAX_RESULT_CELLS: usize = 5_000_000;
/// Most (moving dof, muscle, interval) terms of one analysis (the memory of
/// base_ijk, 8 bytes each): 20,000,000.
pub const MAX_TERMS: usize = 20_000_000;
/// |L_j,k+1 - L_jk - (-sum_i r_ij dtheta_ik)| (m) above which an interval of a
/// muscle whose motion carries lengths and per-posture moment arms is named
/// as a path switch: a jump in length the moment arms do not explain (a
/// conditional path point switching, a wrapping surface engaging). 0.1 mm: the
/// trapezoid rule's own error stays below 0.03 mm on a 60 Hz walk.
pub const PATH_SWITCH_TOLERANCE: f64 = 1e-4;

/// `monte_carlo` parameters.
#[derive(Debug, Clone, PartialEq)]
pub struct MonteCarloParams {
    pub iterations: u64,
    /// Each non-zero moment arm is scaled by an independent U[1 - s, 1 + s) factor.
    pub moment_arm_spread: f64,
    /// Each l_o is scaled by an independent U[1 - s, 1 + s) factor (0: off).
    pub fiber_length_spread: f64,
    pub seed: u64,
}

/// Parameters of a fibre-velocity analysis.
#[derive(Debug, Clone, PartialEq)]
pub struct VelocityParams {
    /// None: nominal velocities only.
    pub monte_carlo: Option<MonteCarloParams>,
    /// Threshold on |vbar| (fibre lengths / s), > 0.
    pub threshold: f64,
    /// Muscle for the convergence test (default: the muscle with the largest
    /// nominal value of `convergence_quantity`).
    pub convergence_muscle: Option<String>,
    /// Per-iteration quantity averaged by the convergence test (default: peak
    /// lengthening). `peak_shortening` reproduces the paper's choice under its
    /// reversed label (its "lengthening" infraspinatus is physically shortening).
    pub convergence_quantity: ConvergenceQuantity,
}

impl Default for VelocityParams {
    fn default() -> Self {
        VelocityParams {
            monte_carlo: None,
            threshold: DEFAULT_THRESHOLD,
            convergence_muscle: None,
            convergence_quantity: ConvergenceQuantity::PeakLengthening,
        }
    }
}

impl VelocityParams {
    /// Reads `monte_carlo` ({iterations 1..=10^7 (default 1000), moment_arm_spread
    /// in [0, 1) (default 0.25), fiber_length_spread in [0, 0.9] (default 0),
    /// seed 0..=2^53-1 (default 0)}; null or absent: no Monte Carlo), `threshold`
    /// (> 0, default 5), `convergence_muscle` (a name) and `convergence_quantity`
    /// (`peak_lengthening` (default), `peak_shortening`, `peak_magnitude`) from `v`;
    /// other members of `v` are ignored (it may be a whole job request). Error
    /// paths are `path_prefix` + the member's pointer, e.g. `/monte_carlo/seed`.
    pub fn from_value(v: &Value, path_prefix: &str) -> Result<Self, Invalid> {
        let mut r = Reader::new();
        let Some(obj) = r.object(v, path_prefix) else {
            return Err(r.finish(()).unwrap_err());
        };
        let mut out = VelocityParams::default();
        if let Some(t) = obj.get("threshold").filter(|v| !v.is_null()) {
            let p = child(path_prefix, "threshold");
            if let Some(t) = r.number_where(t, &p, "> 0 (fibre lengths per second)", |x| x > 0.0) {
                out.threshold = t;
            }
        }
        if let Some(c) = obj.get("convergence_muscle").filter(|v| !v.is_null()) {
            out.convergence_muscle = r.name(c, &child(path_prefix, "convergence_muscle"));
        }
        if let Some(q) = obj.get("convergence_quantity").filter(|v| !v.is_null()) {
            let p = child(path_prefix, "convergence_quantity");
            if let Some(name) = r.string(q, &p) {
                match ConvergenceQuantity::parse(&name) {
                    Some(q) => out.convergence_quantity = q,
                    None => r.error(
                        p,
                        format!(
                            "expected one of {}, found {name:?}",
                            ConvergenceQuantity::NAMES.join(", ")
                        ),
                    ),
                }
            }
        }
        if let Some(mc) = obj.get("monte_carlo").filter(|v| !v.is_null()) {
            let path = child(path_prefix, "monte_carlo");
            if let Some(m) = r.object(mc, &path) {
                for k in m.keys() {
                    if ![
                        "iterations",
                        "moment_arm_spread",
                        "fiber_length_spread",
                        "seed",
                    ]
                    .contains(&k.as_str())
                    {
                        r.error(
                            child(&path, k),
                            "unknown member; expected iterations, moment_arm_spread, fiber_length_spread or seed",
                        );
                    }
                }
                let get = |k: &str| m.get(k).filter(|v| !v.is_null());
                let mut p = MonteCarloParams {
                    iterations: DEFAULT_ITERATIONS,
                    moment_arm_spread: DEFAULT_MOMENT_ARM_SPREAD,
                    fiber_length_spread: 0.0,
                    seed: 0,
                };
                if let Some(x) = get("iterations")
                    && let Some(n) = r.count(x, &child(&path, "iterations"), 1, MAX_ITERATIONS)
                {
                    p.iterations = n as u64;
                }
                if let Some(x) = get("moment_arm_spread")
                    && let Some(s) =
                        r.number_where(x, &child(&path, "moment_arm_spread"), "in [0, 1)", |s| {
                            (0.0..1.0).contains(&s)
                        })
                {
                    p.moment_arm_spread = s;
                }
                if let Some(x) = get("fiber_length_spread")
                    && let Some(s) = r.number_where(
                        x,
                        &child(&path, "fiber_length_spread"),
                        &format!("in [0, {MAX_FIBER_LENGTH_SPREAD}]"),
                        |s| (0.0..=MAX_FIBER_LENGTH_SPREAD).contains(&s),
                    )
                {
                    p.fiber_length_spread = s;
                }
                if let Some(x) = get("seed")
                    && let Some(s) = r.count(x, &child(&path, "seed"), 0, MAX_SEED)
                {
                    p.seed = s as u64;
                }
                out.monte_carlo = Some(p);
            }
        }
        r.finish(out)
    }

    /// All parameters with defaults filled in, for content-derived job ids.
    pub fn canonical(&self) -> Value {
        json!({
            "threshold": self.threshold,
            "convergence_muscle": self.convergence_muscle,
            "convergence_quantity": self.convergence_quantity.name(),
            "monte_carlo": self.monte_carlo.as_ref().map(|m| json!({
                "iterations": m.iterations,
                "moment_arm_spread": m.moment_arm_spread,
                "fiber_length_spread": m.fiber_length_spread,
                "seed": m.seed,
            })),
        })
    }
}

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
    columns: crate::model::motion::ColumnUse,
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
fn length_changes(bound: &crate::model::motion::BoundMotion) -> Option<LengthChanges> {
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
