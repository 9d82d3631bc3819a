//! Force vectormaps: per direction d the maximal force c(d) and, for each alpha
//! and muscle, the range of that muscle's activation over every activation that
//! produces alpha c(d) d.
//!
//! Max force:   c(d) = max c  s.t.  A a - c tau_d = 0,  lo <= a <= hi,  c >= 0.
//! Min force:   c_min(d), the same LP minimised: 0 unless activation floors make
//!              zero force impossible; the forces along d are then [c_min(d), c(d)].
//! Bounds:      min / max a_j  s.t.  A a = alpha (1 - ALPHA_BACKOFF) c(d) tau_d,  lo <= a <= hi,
//!              for each alpha with alpha c(d) >= c_min(d) (else that task is infeasible).
//! (A = R diag(F), tau_d = J_v^T d.)
//!
//! The parts: `spec` what a sweep is asked, `map` what it gives, `lps` the
//! single LPs of a direction (and a worker's scratch space), `slots` their
//! numbering for warm starts, `plan` what a sweep learns once at zero force,
//! `ranges` a sweep that reports each bound's range over directions,
//! `cover` which of its directions can hold a range's end,
//! `direction` the walk over one direction's bound LPs, `sweep` the
//! directions' order, chunks and the parallel run with its merge.

mod cover;
mod direction;
mod lps;
mod map;
mod plan;
mod ranges;
mod slots;
mod spec;
mod sweep;

pub use lps::{
    MaxForce, Workspace, activation_bound, bound_at, force_range, max_force, zero_force_feasible,
};
pub use map::{DirectionStatus, Vectormap, alpha_one, spread, widen};
pub use ranges::{RANGE_VALUES, RANGES_CHUNK, RangeSweep};
pub use slots::SweepLp;
pub use spec::{ALPHA_BACKOFF, SweepSpec};
pub use sweep::{
    SWEEP_CHUNK, is_permutation, ranges_in_order, sweep_chunks, vectormap, vectormap_in_order,
    visiting_order,
};
