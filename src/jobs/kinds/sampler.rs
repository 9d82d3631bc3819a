//! The uniform sampler's options as requests give them: flat in an
//! `activation_samples` request, as the `samples` object of a
//! `motion_feasibility` request ([`SamplesRequest`]). One reading for both:
//! defaults, the samples-per-chain rule and the [`SamplerSpec`].

use serde::{Deserialize, Serialize};
use utoipa::ToSchema;

use crate::model::fields::Reader;
use crate::sampling::{SamplerSpec, Walk};

pub const DEFAULT_CHAINS: usize = 4;
pub const MAX_CHAINS: usize = 16;
/// Default steps between kept samples: the default walk needs 300-700 steps
/// per effective sample of its slowest muscle on the benchmark's tasks (cats
/// 24-D, the gait2392 leg 36-D), so 10,000 samples 200 steps apart give a
/// min-muscle ESS of 2,800-6,300 there (`benches/sampler.rs`, docs/performance.md).
pub const DEFAULT_THINNING: u64 = 200;
pub const MAX_THINNING: u64 = 10_000;
/// Default burn-in per chain, in steps: the chains start at the centre of the
/// set's maximum-volume inscribed ellipsoid, and this is 7 or more of the
/// slowest muscle's autocorrelation times on the benchmark's tasks.
pub const DEFAULT_BURN_IN: u64 = 5_000;
pub const MAX_BURN_IN: u64 = 10_000_000;
/// Default walk: coordinate hit-and-run gave 1.3-2.5x the min-muscle ESS per
/// CPU-second of hit-and-run over the benchmark's tasks (docs/performance.md).
pub const DEFAULT_WALK: Walk = Walk::Coordinate;
/// Default seed of the chains' streams.
pub(crate) const DEFAULT_SEED: u64 = 1;

/// The random walk.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum WalkName {
    HitAndRun,
    CoordinateHitAndRun,
}

impl From<WalkName> for Walk {
    fn from(w: WalkName) -> Walk {
        match w {
            WalkName::HitAndRun => Walk::HitAndRun,
            WalkName::CoordinateHitAndRun => Walk::Coordinate,
        }
    }
}

impl From<Walk> for WalkName {
    fn from(w: Walk) -> WalkName {
        match w {
            Walk::HitAndRun => WalkName::HitAndRun,
            Walk::Coordinate => WalkName::CoordinateHitAndRun,
        }
    }
}

/// Uniform samples of each feasible frame's activation set
/// {a in [lo, hi] : A_k a = tau_k}, summarised per frame and muscle.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
#[schema(as = FrameSamplesRequest)]
pub struct SamplesRequest {
    /// Samples per frame over all chains, 1 to 100,000 and at least 2 per
    /// chain (default 1,000).
    #[schema(minimum = 1, maximum = 100_000, default = 1_000)]
    pub samples: Option<usize>,
    /// Independent chains, 1 to 16 (default 4).
    #[schema(minimum = 1, maximum = 16, default = 4)]
    pub chains: Option<usize>,
    /// Steps between kept samples, 1 to 10,000 (default 200).
    #[schema(minimum = 1, maximum = 10_000, default = 200)]
    pub thinning: Option<u64>,
    /// Steps per chain before it keeps samples, 0 to 10,000,000 (default
    /// 5,000).
    #[schema(minimum = 0, maximum = 10_000_000, default = 5_000)]
    pub burn_in: Option<u64>,
    /// Seed of the chains' random streams, an unsigned 64-bit integer
    /// (default 1); frame k's chains draw from streams of (seed, the frame's
    /// posture index in the motion), whichever frames are asked.
    #[schema(minimum = 0, default = 1)]
    pub seed: Option<u64>,
    /// The walk (default `coordinate_hit_and_run`).
    pub walk: Option<WalkName>,
}

impl SamplesRequest {
    /// Records at `path` (the samples field) fewer than 2 samples per chain,
    /// `default_samples` standing in for an absent `samples`.
    pub fn check(&self, r: &mut Reader, path: &str, default_samples: usize) {
        let samples = self.samples.unwrap_or(default_samples);
        let chains = self.chains.unwrap_or(DEFAULT_CHAINS);
        if samples < 2 * chains {
            r.error(
                path,
                format!(
                    "expected at least 2 samples per chain ({} for {chains} chains), found {samples}",
                    2 * chains
                ),
            );
        }
    }

    /// The spec with the defaults filled in.
    pub fn spec(&self, default_samples: usize) -> SamplerSpec {
        SamplerSpec {
            samples: self.samples.unwrap_or(default_samples),
            chains: self.chains.unwrap_or(DEFAULT_CHAINS),
            thinning: self.thinning.unwrap_or(DEFAULT_THINNING),
            burn_in: self.burn_in.unwrap_or(DEFAULT_BURN_IN),
            seed: self.seed.unwrap_or(DEFAULT_SEED),
            walk: self.walk.map_or(DEFAULT_WALK, Walk::from),
        }
    }

    /// The canonical request of `spec`: every field given.
    pub fn canonical(spec: &SamplerSpec) -> Self {
        SamplesRequest {
            samples: Some(spec.samples),
            chains: Some(spec.chains),
            thinning: Some(spec.thinning),
            burn_in: Some(spec.burn_in),
            seed: Some(spec.seed),
            walk: Some(spec.walk.into()),
        }
    }
}
