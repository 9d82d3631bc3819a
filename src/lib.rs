//! musclefeas: feasibility analysis of tendon-driven limbs (Valero-Cuevas et al. 2015,
//! J Biomech 48:2887) as a library and an HTTP service.
//!
//! Data flows one way: HTTP (`api`) -> `jobs` -> pure engines (`feasibility`,
//! `velocity`) -> `store` -> HTTP. The engines never see HTTP or SQL types.

pub mod access;
pub mod api;
pub mod config;
pub mod connections;
pub mod control;
pub mod feasibility;
pub mod figures;
pub mod jobs;
pub mod lp;
pub mod model;
pub mod numerics;
pub mod result;
pub mod sampling;
pub mod sphere;
pub mod store;
pub mod telemetry;
pub mod velocity;
