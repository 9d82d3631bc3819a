//! Feasible force and activation sets of a tendon-driven limb (the paper's cat
//! hindlimb analyses): max force vectormaps, activation bounds, cross-individual
//! statistics, the force polytope, its Monte Carlo, and the classical optimum.
//! Pure computation: no I/O.

pub mod curves;
pub mod face;
pub mod hull;
pub mod montecarlo;
pub mod motion;
pub mod motion_map;
pub mod motion_samples;
pub mod optimum;
pub mod polytope;
pub mod power_cone;
pub mod problem;
pub mod stats;
pub mod vectormap;

pub use montecarlo::{ForceMonteCarlo, ForceMonteCarloParams, MonteCarloSpec, force_monte_carlo};
pub use optimum::{Optimum, OptimumParams, optimum};
pub use polytope::{Polygon, Polytope, PolytopeParams, PolytopeSpec, feasible_force_polytope};
pub use problem::{ActivationLimits, ForceProblem};
pub use vectormap::{DirectionStatus, SweepSpec, Vectormap, vectormap};
