//! The numerical engines of musclefeas (Valero-Cuevas et al. 2015, J Biomech
//! 48:2887): pure computation on typed parameters, with no HTTP, SQL or async
//! types in reach (this crate does not depend on them).
//!
//! `model` (limbs, motions, tasks) and `sphere` (direction sets) describe a
//! problem; `lp` solves its linear programs; `feasibility`, `velocity` and
//! `sampling` are the analyses; `control` lets a caller cancel a long run and
//! read its progress; `numerics` holds the random generator and the run-time
//! choice of vector instructions.

pub mod control;
pub mod feasibility;
pub mod lp;
pub mod model;
pub mod numerics;
pub mod sampling;
pub mod sphere;
pub mod velocity;
