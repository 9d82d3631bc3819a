//! Motions (joint-angle histories) for velocity analyses: FORMAT.md's JSON form
//! and OpenSim `.mot`/`.sto` files.

/// A validated motion: postures at strictly increasing times.
#[derive(Debug, Clone, PartialEq)]
pub struct Motion {
    pub name: String,
    pub source: Option<String>,
    /// Dof names, one per column of `angles_rad`.
    pub dofs: Vec<String>,
    /// Time of each posture (s), strictly increasing.
    pub times: Vec<f64>,
    /// Joint angles (radians), one row per posture.
    pub angles_rad: Vec<Vec<f64>>,
}
