//! The Monte Carlo against brute force: every statistic of small runs, bit-identical
//! across instruction sets, thread counts and splits.

use super::config::*;
use super::kernels::*;
use super::*;
use crate::numerics::splitmix::uniform;

/// A deterministic pseudo-random f64 in [0, 1) (test data only).
fn rand01(i: u64) -> f64 {
    uniform(0x5EED, i)
}

/// `kernel::<V>(args)` with the lane type V of `isa`.
macro_rules! in_lanes {
    ($isa:expr, $kernel:ident($($arg:expr),* $(,)?)) => {
        match $isa {
            Isa::Scalar => $kernel::<f64>($($arg),*),
            #[cfg(target_arch = "x86_64")]
            Isa::Avx2 => $kernel::<x86::Avx>($($arg),*),
            #[cfg(target_arch = "x86_64")]
            Isa::Avx512 => $kernel::<x86::Avx512>($($arg),*),
        }
    };
}

/// `f` run with every instruction set this CPU has.
fn for_each_isa(mut f: impl FnMut(Isa)) {
    for isa in Isa::available() {
        f(isa)
    }
}

fn bins_in(isa: Isa, x: &[f64], lo_inv: (f64, f64), top: f64) -> (Vec<f64>, (f64, f64)) {
    let mut bins = vec![0.0; x.len()];
    let inf = (f64::INFINITY, f64::NEG_INFINITY);
    let r = in_lanes!(isa, bins_tile(x, lo_inv, top, &mut bins, inf));
    (bins, r)
}

#[test]
fn bins_are_floor_clamped_in_every_instruction_set() {
    // y = x exactly (lo = 0, 1 / width = 1): floor(y) clamped to 0..=255; an
    // exact edge (integer y) may go to the bin below. NaN goes to bin 0.
    let mut y = vec![
        0.0, 1e-300, 1e-17, 0.3, 0.5, 0.99, 1.0, 1.5, 2.0, 127.5, 254.2, 254.99, 255.0, 255.5,
        255.999, 256.0, 300.0, 1e300, -0.0, -1e-17, -1.0, -1e300,
    ];
    y.extend((0..100).map(|i| 258.0 * rand01(i) - 1.0));
    for_each_isa(|isa| {
        let (bins, _) = bins_in(isa, &y, (0.0, 1.0), 255.0);
        for (&y, &b) in y.iter().zip(&bins) {
            let got = (b.to_bits() & 255) as f64;
            let want = y.floor().clamp(0.0, 255.0);
            let edge = y == y.floor() && (1.0..=255.0).contains(&y);
            assert!(
                got == want || (edge && got == want - 1.0),
                "{isa:?}: y = {y}: bin {got}, want {want}"
            );
        }
        let special = [f64::NAN, f64::INFINITY, f64::NEG_INFINITY];
        let (bins, _) = bins_in(isa, &special, (0.0, 1.0), 63.0);
        let got: Vec<u64> = bins.iter().map(|b| b.to_bits() & 255).collect();
        assert_eq!(got, [0, 63, 0], "{isa:?}");
    });
}

#[test]
fn bins_and_extremes_agree_across_instruction_sets() {
    // 263 values: full lanes and a scalar remainder in every instruction set.
    let x: Vec<f64> = (0..263).map(|i| 10.0 * rand01(i) - 4.0).collect();
    let (lo, w) = (-4.5, 11.0 / 64.0);
    let reference = bins_in(Isa::Scalar, &x, (lo, 1.0 / w), 63.0);
    let mn = x.iter().copied().fold(f64::INFINITY, f64::min);
    let mx = x.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    assert_eq!(reference.1, (mn, mx));
    for (&v, &b) in x.iter().zip(&reference.0) {
        let b = (b.to_bits() & 255) as f64;
        // Bin b covers [lo + b w, lo + (b + 1) w] up to rounding.
        assert!(
            lo + b * w <= v + 1e-12 && v <= lo + (b + 1.0) * w + 1e-12,
            "{v} {b}"
        );
    }
    for_each_isa(|isa| {
        let r = bins_in(isa, &x, (lo, 1.0 / w), 63.0);
        assert_eq!(r.1, reference.1, "{isa:?}");
        let bits = |b: &[f64]| b.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        assert_eq!(bits(&r.0), bits(&reference.0), "{isa:?}");
    });
}

#[test]
fn cell_kernel_matches_the_plain_sum_in_every_instruction_set() {
    // Three entries, 44 intervals, a tile of 261 iterations (not a multiple
    // of any lane count).
    let (ne, kk, tl, stride) = (3, 44, 261, 264);
    let w: Vec<f64> = (0..ne * stride).map(|i| 0.5 + rand01(i as u64)).collect();
    let base: Vec<f64> = (0..ne * kk)
        .map(|i| 4.0 * rand01(10_000 + i as u64) - 2.0)
        .collect();
    let k = 17;
    let (lo, inv) = (-6.0, 256.0 / 12.0);
    let pm0: Vec<f64> = (0..tl).map(|t| rand01(20_000 + t as u64) - 0.5).collect();
    // Reference: the nominal's summation order, one value at a time.
    let v: Vec<f64> = (0..tl)
        .map(|t| {
            let mut v = w[t] * base[k];
            for e in 1..ne {
                v += w[e * stride + t] * base[e * kk + k];
            }
            v
        })
        .collect();
    let want_max: Vec<f64> = v.iter().zip(&pm0).map(|(&v, &p)| v.max(p)).collect();
    let want_min: Vec<f64> = v.iter().zip(&pm0).map(|(&v, &p)| v.min(p)).collect();
    let want_bins: Vec<u64> = v
        .iter()
        .map(|&v| (((v - lo) * inv).floor().clamp(0.0, 255.0)) as u64)
        .collect();
    let mn = v.iter().copied().fold(0.25, f64::min);
    let mx = v.iter().copied().fold(-0.25, f64::max);
    for_each_isa(|isa| {
        let (mut pmax, mut pmin, mut bins) = (pm0.clone(), pm0.clone(), vec![0.0; tl]);
        let r = in_lanes!(
            isa,
            cell_tile(
                &w,
                stride,
                0..ne,
                &base,
                kk,
                k,
                &mut pmax,
                &mut pmin,
                &mut bins,
                (lo, inv),
                (0.25, -0.25),
            )
        );
        assert_eq!(r, (mn, mx), "{isa:?}");
        assert_eq!(pmax, want_max, "{isa:?}");
        assert_eq!(pmin, want_min, "{isa:?}");
        // Random data: no value sits exactly on a bin edge.
        let got: Vec<u64> = bins.iter().map(|b| b.to_bits() & 255).collect();
        assert_eq!(got, want_bins, "{isa:?}");
    });
}

#[test]
fn lane_sums_add_every_value() {
    for n in [0u64, 1, 7, 8, 9, 263] {
        let x: Vec<f64> = (0..n).map(|i| i as f64).collect();
        assert_eq!(sum_lanes(&x), (n * n.saturating_sub(1) / 2) as f64, "{n}");
    }
}

/// A toy problem: 3 dofs, 4 muscles (one with no entry), `kk` intervals.
fn toy_kinematics(kk: usize) -> Kinematics {
    let (m, n) = (3, 4);
    let entries = vec![(0, 0), (1, 0), (2, 0), (1, 1), (0, 3), (2, 3)];
    let base = (0..entries.len() * kk)
        .map(|i| 6.0 * rand01(30_000 + i as u64) - 3.0)
        .collect();
    Kinematics {
        n_dofs: m,
        n_muscles: n,
        n_intervals: kk,
        entries,
        base,
        muscle_start: vec![0, 3, 4, 4, 6],
        time_s: (0..kk).map(|k| k as f64).collect(),
        optimal_fiber_length: vec![0.1; n],
    }
}

/// Pass 1 over block ranges (uneven, out of order, each through its stored
/// columns), combined, then finished: the statistics of the run done at once,
/// bit for bit.
#[test]
fn a_run_split_into_block_ranges_gives_the_bits_of_the_whole_run() {
    // Many intervals make blocks short, so 5,000 iterations are many blocks.
    let kin = toy_kinematics(4000);
    let cfg = McConfig {
        iterations: 5_000,
        moment_arm_spread: 0.25,
        fiber_length_spread: 0.2,
        seed: 3,
        threshold: 2.0,
        convergence_muscle: 0,
        convergence_quantity: ConvergenceQuantity::PeakShortening,
    };
    let block = block_iterations(&kin, &cfg);
    assert!(block < 500, "blocks of {block} iterations");
    let whole = run(&kin, &cfg, &Control::new()).unwrap();
    let n = cfg.iterations;
    for cuts in [
        vec![0, n],
        vec![0, block, 7 * block, n],
        vec![0, n - n % block, n],
    ] {
        let mut parts: Vec<Partial> = cuts
            .windows(2)
            .map(|w| {
                let p = partial(&kin, &cfg, w[0]..w[1], &Control::new()).unwrap();
                let cols: std::collections::HashMap<_, _> = p.columns().into_iter().collect();
                Partial::from_columns(&kin, &cfg, |name| cols.get(name).cloned()).unwrap()
            })
            .collect();
        parts.reverse();
        let all = parts.into_iter().reduce(Partial::combine).unwrap();
        let got = finish(&kin, &cfg, all, &Control::new()).unwrap();
        assert_eq!(format!("{got:?}"), format!("{whole:?}"), "cuts {cuts:?}");
    }
    // Columns of the wrong length are refused.
    assert!(Partial::from_columns(&kin, &cfg, |_| Some(vec![0.0])).is_err());
}

#[test]
fn statistics_are_identical_in_every_instruction_set() {
    let kin = toy_kinematics(9);
    for (fiber, quantity) in [
        (0.0, ConvergenceQuantity::PeakLengthening),
        (0.3, ConvergenceQuantity::PeakMagnitude),
    ] {
        let cfg = McConfig {
            iterations: 3001,
            moment_arm_spread: 0.25,
            fiber_length_spread: fiber,
            seed: 9,
            threshold: 2.0,
            convergence_muscle: 3,
            convergence_quantity: quantity,
        };
        let reference = run_with(&kin, &cfg, &Control::new(), Isa::Scalar).unwrap();
        for_each_isa(|isa| {
            let got = run_with(&kin, &cfg, &Control::new(), isa).unwrap();
            // Debug text compares f64 bit patterns (NaN included) exactly.
            assert_eq!(format!("{got:?}"), format!("{reference:?}"), "{isa:?}");
        });
    }
}
