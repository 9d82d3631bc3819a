//! The Python side of the tests and benchmarks: a virtual environment with
//! the repository's `musclefeas` package installed editable with its
//! `opensim` and `test` extras (OpenSim 4.6 from PyPI), made and kept up to
//! date by `python/test-venv.sh` under `target/python-venv` (or
//! `$MUSCLEFEAS_PYTHON_VENV`; the interpreter that creates it is
//! `$MUSCLEFEAS_PYTHON`, else `python3.11`, else `python3`).

use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::Mutex;

static SETUP: Mutex<()> = Mutex::new(());

pub fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// The real OpenSim files: `$MUSCLEFEAS_OPENSIM`, default `../shared/opensim`.
pub fn opensim_dir() -> PathBuf {
    std::env::var_os("MUSCLEFEAS_OPENSIM")
        .map(PathBuf::from)
        .unwrap_or_else(|| repo().join("../shared/opensim"))
}

/// Runs `cmd`; its stdout, or a panic with its output if it fails.
fn run(cmd: &mut Command, what: &str) -> Vec<u8> {
    let out = cmd
        .output()
        .unwrap_or_else(|e| panic!("{what}: cannot run {cmd:?}: {e}"));
    assert!(
        out.status.success(),
        "{what} failed ({}):\n{}\n{}",
        out.status,
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    out.stdout
}

/// The venv's python, set up first if needed by `python/test-venv.sh` (which
/// returns at once when the environment is ready, and prints its python).
pub fn python() -> PathBuf {
    let _guard = SETUP.lock().unwrap_or_else(|e| e.into_inner());
    let out = run(
        Command::new("bash").arg(repo().join("python/test-venv.sh")),
        "setting up the Python environment (python/test-venv.sh)",
    );
    PathBuf::from(String::from_utf8_lossy(&out).trim())
}

/// Runs `python args...` in `dir` with `envs`; returns (success, stdout + stderr).
pub fn run_python(dir: &Path, args: &[&str], envs: &[(&str, String)]) -> (bool, String) {
    let mut cmd = Command::new(python());
    cmd.args(args).current_dir(dir);
    for (k, v) in envs {
        cmd.env(k, v);
    }
    let out = cmd.output().expect("running python");
    let text = format!(
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    (out.status.success(), text)
}
