//! Jobs: the kinds (`kinds`, one module each), validated specs with
//! content-derived ids (`spec`), running them through
//! the engines (`run`), splitting large sweeps and Monte Carlo jobs into chunks
//! and merging them (`chunks`; `part_cache` keeps the parts a process stored for
//! the merge), the worker pool (`runner`), the stored arrays of
//! every result (`layout`), and rendering stored results (`render`).

pub mod chunks;
pub mod kinds;
pub mod layout;
pub mod part_cache;
pub mod render;
pub mod run;
pub mod runner;
pub mod spec;

pub use spec::{JobSpec, Prepared, prepare};
