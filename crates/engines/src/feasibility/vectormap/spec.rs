//! What a sweep is asked: the alphas and muscles whose bounds it computes,
//! and the back-off that keeps the alpha = 1 bound LPs feasible.

/// At alpha = 1 the bound LPs' feasible set is the optimal face of the max-force
/// LP and has no interior; solving at (1 - 1e-9) alpha c keeps a rounding error
/// in c from emptying it. The effect on any bound is below 1e-7 for slopes < 100.
pub const ALPHA_BACKOFF: f64 = 1e-9;

/// Parameters of a sweep: which alphas and which muscles get bounds.
#[derive(Debug, Clone, PartialEq)]
pub struct SweepSpec {
    pub alphas: Vec<f64>,
    /// Indices of the muscles whose bounds are computed.
    pub muscles: Vec<usize>,
}
