//! OpenSim benchmarks in the package's virtual environment (set up on first
//! use, see tests/common/python.rs): the conversion speed of
//! `musclefeas-opensim` (python/benchmarks/convert.py: gait2392's right leg at
//! one posture, the 211-frame walk with per-frame moment arms), and
//! `motion_feasibility` on that walk against OpenSim's StaticOptimization and
//! scipy (python/benchmarks/motion.py, on a server it starts from this
//! build's binary). `cargo bench --bench opensim`.

#[path = "../tests/common/python.rs"]
#[allow(dead_code)]
mod python;

fn main() {
    for script in ["benchmarks/convert.py", "benchmarks/motion.py"] {
        let (ok, out) = python::run_python(
            &python::repo().join("python"),
            &[script],
            &[
                (
                    "MUSCLEFEAS_OPENSIM",
                    python::opensim_dir().display().to_string(),
                ),
                (
                    "MUSCLEFEAS_BIN",
                    env!("CARGO_BIN_EXE_musclefeas").to_string(),
                ),
            ],
        );
        print!("{out}");
        assert!(ok, "benchmark {script} failed");
    }
}
