//! Stored results, shared by the store (which keeps their bytes) and the
//! jobs (which write and render them): the encoding (`codec`), the named
//! arrays every kind stores (`layout`), and the reusable writers that serve
//! them on demand, narrowed by `?muscles=` and `?alphas=` (`narrowing`):
//! JSON written member by member as frames are decoded (`json`), and tables
//! as CSV, NPY (`table`) and NPZ (`npz`).
//!
//! Everything is written to an `io::Write` as the stored frames are decoded: a
//! render holds at most `table::BLOCK_VALUES` decoded values (8 MiB) at a
//! time, plus the results stored whole as JSON (small kinds), whatever the
//! result's size. Invalid narrowing is reported before the first byte is
//! written. What a kind's JSON and table hold is the kind's own
//! (`crate::jobs::kinds`).

pub mod codec;
pub mod error;
pub mod json;
pub mod layout;
pub mod narrowing;
pub mod npz;
pub mod table;
