//! Jobs: validated specs with content-derived ids (`spec`), running them through
//! the engines (`run`), splitting large sweeps and Monte Carlo jobs into chunks
//! and merging them (`chunks`, `velocity_chunks`, `force_mc_chunks`), the worker
//! pool (`runner`), and rendering stored results (`render`).

pub mod activation_samples;
pub mod chunks;
pub mod force_mc_chunks;
pub mod render;
pub mod run;
pub mod runner;
pub mod spec;
pub mod velocity_chunks;

pub use spec::{JobSpec, Prepared, prepare};
