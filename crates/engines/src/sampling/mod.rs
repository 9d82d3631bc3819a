//! Uniform samples of a polytope {a in [lo, hi]^n : A a = b} (`set`): the
//! feasible activation set of a force task (`task`),
//!
//!   FAS(d, alpha) = {a in [lo, hi]^n : R F a = J^T [alpha c(d) d; 0]},
//!
//! a convex polytope of dimension n - rank(R F) (24 for a cat), or of a motion
//! frame's joint moments (A_k a = tau_k), by hit-and-run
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
pub mod set;
pub mod spec;
pub mod summary;
pub mod task;
pub mod walk;

pub use spec::{SampleError, SamplerSpec, Status};
pub use task::{TaskSamples, sample_task};
pub use walk::Walk;
