//! Jobs: the kinds (`kinds`, one module each), validated requests with
//! content-derived ids (`spec`) and the inputs they read (`inputs`), running
//! them whole or split into chunks (`run`, through the kinds' `split::Split`;
//! `part_cache` keeps the parts a process stored for the merge), why a job
//! fails (`error`), and the worker pool (`runner`).

pub mod cost;
pub mod error;
pub mod inputs;
pub mod kinds;
pub(crate) mod part_cache;
pub mod run;
pub mod runner;
pub mod spec;
pub mod split;
