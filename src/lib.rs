//! musclefeas: feasibility analysis of tendon-driven limbs (Valero-Cuevas et al. 2015,
//! J Biomech 48:2887) as a library and an HTTP service.
//!
//! Data flows one way: HTTP (`api`) -> `jobs` -> pure engines (`feasibility`,
//! `velocity`) -> `store` -> HTTP. The engines never see HTTP or SQL types:
//! they are the crate `musclefeas_engines` (crates/engines), which depends on
//! no HTTP or SQL crate, re-exported here under their module names.

pub mod access;
pub mod api;
pub mod config;
pub mod connections;
pub mod figures;
pub mod jobs;
pub mod result;
pub mod store;
pub mod telemetry;

pub use musclefeas_engines::{
    control, feasibility, lp, model, numerics, sampling, sphere, velocity,
};
