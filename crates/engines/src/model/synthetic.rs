//! Synthetic limbs of any size, for benchmarks and tests of the solvers at model
//! sizes no measured limb has: forces F_j ~ U[50, 1000] N, moment arms
//! R_ij ~ U[-0.05, 0.05] m and an endpoint Jacobian J_kl ~ U[-0.5, 0.5], all from a
//! seeded SplitMix64 stream, so a seed names one model on every machine.

use nalgebra::DMatrix;

use super::{DofKind, LimbModel, Muscle};
use crate::numerics::splitmix::SplitMix64;

/// A limb with `dofs` rotational dofs and `muscles` muscles drawn from `seed`
/// (see the module docs for the distributions).
pub fn synthetic_limb(seed: u64, dofs: usize, muscles: usize) -> LimbModel {
    let mut rng = SplitMix64::new(seed);
    // Uniform in [lo, hi) from the stream's next 53 bits.
    let mut uniform = |lo: f64, hi: f64| lo + (hi - lo) * rng.next_f64();
    let list = (0..muscles)
        .map(|j| Muscle {
            name: format!("m{j}"),
            max_isometric_force: uniform(50.0, 1000.0),
            force_scale: 1.0,
            optimal_fiber_length: None,
        })
        .collect();
    let moment_arms = DMatrix::from_fn(dofs, muscles, |_, _| uniform(-0.05, 0.05));
    let jacobian = DMatrix::from_fn(6, dofs, |_, _| uniform(-0.5, 0.5));
    LimbModel {
        name: format!("synthetic-{dofs}x{muscles}-{seed}"),
        description: None,
        source: None,
        dofs: (0..dofs).map(|i| format!("q{i}")).collect(),
        dof_kinds: vec![DofKind::Rotational; dofs],
        muscles: list,
        moment_arms,
        posture_deg: None,
        endpoint_jacobian: Some(jacobian),
        conversion: None,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn draws_are_in_range_and_seeded() {
        let a = synthetic_limb(7, 7, 50);
        let b = synthetic_limb(7, 7, 50);
        let c = synthetic_limb(8, 7, 50);
        assert_eq!(a.moment_arms, b.moment_arms);
        assert_ne!(a.moment_arms, c.moment_arms);
        assert!(a.moment_arms.iter().all(|r| (-0.05..0.05).contains(r)));
        assert!(
            a.muscles
                .iter()
                .all(|m| (50.0..1000.0).contains(&m.max_isometric_force))
        );
        let j = a.endpoint_jacobian.as_ref().expect("jacobian");
        assert_eq!(j.shape(), (6, 7));
        assert!(j.iter().all(|v| (-0.5..0.5).contains(v)));
    }
}
