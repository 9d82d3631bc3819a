//! Size limits of the model documents: models, motions and their per-posture
//! series. The request schemas and the limits table of docs/operations.md quote these.

/// Largest accepted number of muscles (n).
pub const MAX_MUSCLES: usize = 2000;
/// Largest accepted number of degrees of freedom (m).
pub const MAX_DOFS: usize = 100;
/// Most postures accepted in one motion (100,000: 1000 s at 100 Hz).
pub const MAX_POSTURES: usize = 100_000;
/// Most numbers accepted in the optional per-posture moment arms
/// (postures x dofs x muscles), 10,000,000 (80 MB as f64); the same limit
/// holds for the endpoint Jacobians (postures x 6 x dofs).
pub const MAX_MOMENT_ARM_VALUES: usize = 10_000_000;
/// Most numbers accepted in each per-posture muscle series (`lengths`,
/// `force_scales`, `passive_forces`: postures x muscles), 10,000,000.
pub const MAX_SERIES_VALUES: usize = 10_000_000;
/// Longest accepted OpenSim motion file, in bytes (256 MiB).
pub const MAX_OPENSIM_BYTES: usize = 256 << 20;
