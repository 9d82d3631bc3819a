//! Which LP solver a force job uses, and a fresh solver of that choice.

use serde::{Deserialize, Serialize};
use utoipa::ToSchema;

use super::LpSolver;
use super::clarabel::Clarabel;
use super::fallback::Fallback;
use super::simplex::Simplex;

/// Which LP solver a force job uses.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize, ToSchema)]
#[serde(rename_all = "lowercase")]
pub enum SolverChoice {
    /// The warm-started simplex with clarabel as fallback.
    #[default]
    Fast,
    /// clarabel for every LP (slower; for cross-checks).
    Reference,
}

/// A fresh solver of the chosen kind (one per worker chunk).
pub fn make_solver(choice: SolverChoice) -> Box<dyn LpSolver> {
    match choice {
        SolverChoice::Fast => Box::new(Fallback::new(Simplex::new())),
        SolverChoice::Reference => Box::new(Clarabel::new()),
    }
}
