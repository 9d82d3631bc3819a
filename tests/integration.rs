//! The integration tests, one module per file of tests/ and one test binary
//! (`autotests = false` in Cargo.toml): the shared helpers (tests/common) and
//! every dependency are compiled and linked once, and the tests of all modules
//! share the test threads and one PostgreSQL cluster. Run one module with
//! `cargo test --release --test integration MODULE::`.

#[macro_use]
mod common;

mod access;
mod api;
mod chaos;
mod cli;
mod connections;
mod dashboard;
mod docs;
mod durability;
mod edge;
mod errors;
mod feasibility;
mod figures;
mod flood;
mod floors;
mod hardening;
mod keep;
mod kinds;
mod map_figures;
mod mc_workers;
mod metrics;
mod motion_feasibility;
mod motion_samples;
mod motion_vectormap;
mod opensim;
mod outages;
mod properties;
mod results;
mod sampling;
mod scale;
mod security;
mod simplex;
mod streaming;
mod upgrade;
mod validation;
mod velocity;
mod velocity_motions;
mod velocity_table;
mod whole_tables;

/// Every file of tests/ is declared above: with `autotests = false`, a file
/// that is not would compile into nothing and its tests would never run.
#[test]
fn every_test_file_is_a_module() {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("tests");
    let root = include_str!("integration.rs");
    let mut missing = vec![];
    for entry in std::fs::read_dir(&dir).expect("tests/") {
        let name = entry
            .expect("entry")
            .file_name()
            .into_string()
            .expect("UTF-8");
        if let Some(module) = name.strip_suffix(".rs")
            && module != "integration"
            && !root.contains(&format!("\nmod {module};\n"))
        {
            missing.push(name);
        }
    }
    assert!(
        missing.is_empty(),
        "not declared in tests/integration.rs: {missing:?}"
    );
}
