//! The Python side of the tests and benchmarks: a virtual environment with
//! the repository's `musclefeas` package installed editable with its
//! `opensim` and `test` extras (OpenSim 4.6 from PyPI), created on first use
//! under `target/python-venv` (or `$MUSCLEFEAS_PYTHON_VENV`) and reused while
//! `python/pyproject.toml` is unchanged. The interpreter that creates it is
//! `$MUSCLEFEAS_PYTHON`, else `python3.11` (OpenSim's wheel), else `python3`.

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

fn run(cmd: &mut Command, what: &str) {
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
}

fn base_interpreter() -> String {
    if let Ok(p) = std::env::var("MUSCLEFEAS_PYTHON") {
        return p;
    }
    for p in ["python3.11", "python3"] {
        if Command::new(p)
            .arg("--version")
            .output()
            .is_ok_and(|o| o.status.success())
        {
            return p.to_string();
        }
    }
    panic!("no Python found: install python3.11 or set MUSCLEFEAS_PYTHON");
}

/// The venv's python, set up if needed.
pub fn python() -> PathBuf {
    let _guard = SETUP.lock().unwrap_or_else(|e| e.into_inner());
    let venv = std::env::var_os("MUSCLEFEAS_PYTHON_VENV")
        .map(PathBuf::from)
        .unwrap_or_else(|| repo().join("target/python-venv"));
    let py = venv.join("bin/python");
    if !py.exists() {
        run(
            Command::new(base_interpreter())
                .args(["-m", "venv"])
                .arg(&venv),
            "creating the Python virtual environment",
        );
    }
    let project = repo().join("python/pyproject.toml");
    let want = std::fs::read_to_string(&project).expect("python/pyproject.toml");
    let stamp = venv.join("musclefeas-installed.toml");
    if std::fs::read_to_string(&stamp).ok().as_deref() != Some(want.as_str()) {
        let pkg = format!("{}[opensim,test]", repo().join("python").display());
        run(
            Command::new(&py).args(["-m", "pip", "install", "--quiet", "--editable", &pkg]),
            "pip install musclefeas[opensim,test]",
        );
        std::fs::write(&stamp, want).expect("writing the venv stamp");
    }
    py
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
