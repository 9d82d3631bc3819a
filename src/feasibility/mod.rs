//! Feasible force and activation sets of a tendon-driven limb (the paper's cat
//! hindlimb analyses): max force vectormaps, activation bounds, cross-individual
//! statistics. Pure computation: no I/O.

pub mod problem;
pub mod stats;
pub mod vectormap;

pub use problem::{ActivationLimits, ForceProblem};
pub use vectormap::{DirectionStatus, SweepSpec, Vectormap, vectormap};
