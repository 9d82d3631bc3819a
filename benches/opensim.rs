//! Conversion speed of `musclefeas-opensim` (python/benchmarks/convert.py) in
//! the package's virtual environment (set up on first use, see
//! tests/common/python.rs): gait2392's right leg at one posture, and the
//! 211-frame walk with per-frame moment arms. `cargo bench --bench opensim`.

#[path = "../tests/common/python.rs"]
#[allow(dead_code)]
mod python;

fn main() {
    let (ok, out) = python::run_python(
        &python::repo().join("python"),
        &["benchmarks/convert.py"],
        &[(
            "MUSCLEFEAS_OPENSIM",
            python::opensim_dir().display().to_string(),
        )],
    );
    print!("{out}");
    assert!(ok, "benchmark failed");
}
