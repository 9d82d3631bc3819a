//! Uniform samples of the feasible activation set of a force task,
//!
//!   FAS(d, alpha) = {a in [lo, hi]^n : R F a = J^T [alpha c(d) d; 0]},
//!
//! a convex polytope of dimension n - rank(R F) (24 for a cat), by hit-and-run
//! Markov chains in an orthonormal basis of the null space of R F, rounded by the
//! set's maximum-volume inscribed ellipsoid and started at its centre,
//! with split-R-hat and effective sample sizes to judge them and summaries
//! (marginals, correlations, classical cost functions) of the samples.
//! Pure computation: no I/O.

pub mod centre;
pub mod diagnostics;
pub mod ellipsoid;
pub mod geometry;
pub mod normal;
pub mod report;
pub mod rounding;
pub mod summary;
pub mod task;
pub mod walk;

pub use task::{SampleError, SamplerSpec, Status, TaskSamples, sample_task};
pub use walk::Walk;
