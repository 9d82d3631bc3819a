//! The command line as the README and `--help` describe it: comma-separated
//! vectors, usage strings, defaults, and errors that name the file or flag.

use crate::common;

use common::*;
use serde_json::Value;

/// Runs `musclefeas <args>`; returns (success, stdout, stderr).
fn run(args: &[&str]) -> (bool, String, String) {
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_musclefeas"))
        .args(args)
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .expect("run musclefeas");
    (
        out.status.success(),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

fn ok_json(args: &[&str]) -> Value {
    let (ok, out, err) = run(args);
    assert!(ok, "musclefeas {args:?}: {err}");
    serde_json::from_str(&out).expect("JSON on stdout")
}

fn fails_with(args: &[&str]) -> String {
    let (ok, _, err) = run(args);
    assert!(!ok, "musclefeas {args:?} succeeded");
    assert!(!err.contains(": :"), "{err}");
    err
}

#[test]
fn vectors_are_comma_separated() {
    let model = models_dir().join("cat-birdy.json");
    let model = model.to_str().unwrap();
    let up = ok_json(&["polytope", "--model", model, "--slice-normal", "0,0,1"]);
    assert_eq!(up["slice"]["normal"], serde_json::json!([0.0, 0.0, 1.0]));
    // A negative first component is a value, not a flag; the normal is normalised.
    let down = ok_json(&["polytope", "--model", model, "--slice-normal", "0,0,-2"]);
    assert_eq!(down["slice"]["normal"], serde_json::json!([0.0, 0.0, -1.0]));
    // The same plane: the same slice area (1e-8 relative; only rounding differs).
    let (a, b) = (
        up["slice"]["area"].as_f64().unwrap(),
        down["slice"]["area"].as_f64().unwrap(),
    );
    assert!((a - b).abs() <= 1e-8 * a, "{a} vs {b}");

    for bad in ["0,0", "0 0 1", "0,0,1,1", "x,0,1"] {
        let err = fails_with(&["polytope", "--model", model, "--slice-normal", bad]);
        assert!(err.contains("--slice-normal"), "{bad}: {err}");
        assert!(err.contains("x,y,z"), "{bad}: {err}");
    }
}

#[test]
fn usage_strings_and_defaults_match_the_readme() {
    let (ok, help, _) = run(&["stats", "--help"]);
    assert!(ok);
    assert!(help.contains("--models <MODEL>..."), "{help}");
    assert!(!help.contains("<MODELS> <MODELS>"), "{help}");

    let (_, help, _) = run(&["vectormap", "--help"]);
    assert!(help.contains("default: 1000 directions"), "{help}");
    let v = ok_json(&[
        "vectormap",
        "--model",
        "examples/demo-leg.json",
        "--alphas",
        "1",
    ]);
    assert_eq!(v["max_force"].as_array().unwrap().len(), 1000);
    let err = fails_with(&[
        "vectormap",
        "--model",
        "examples/demo-leg.json",
        "--fibonacci",
        "10",
        "--points",
        "dirs.json",
    ]);
    assert!(
        err.contains("--fibonacci") && err.contains("--points"),
        "{err}"
    );

    // The chunk sizes' defaults are written in their help (they are optional:
    // given, they split jobs always), so the text follows the constants.
    use musclefeas::jobs::split::{DEFAULT_CHUNK_ITERATIONS, DEFAULT_CHUNK_LPS};
    let (_, help, _) = run(&["serve", "--help"]);
    let of = |flag: &str| {
        let at = help
            .find(flag)
            .unwrap_or_else(|| panic!("{flag} in {help}"));
        help[at..].split("\n      --").next().unwrap().to_string()
    };
    let lps = of("--chunk-lps <");
    assert!(
        lps.contains(&format!("(default: {DEFAULT_CHUNK_LPS},")),
        "{lps}"
    );
    let iterations = of("--chunk-iterations <");
    assert!(
        iterations.contains(&format!("default {DEFAULT_CHUNK_ITERATIONS};")),
        "{iterations}"
    );

    // `worker` takes only a PostgreSQL URL, and its help says so.
    let (_, help, _) = run(&["worker", "--help"]);
    assert!(help.contains("postgres://"), "{help}");
    assert!(!help.contains("musclefeas.db"), "{help}");
    let err = fails_with(&["worker"]);
    assert!(err.contains("--database"), "{err}");
    let err = fails_with(&["worker", "--database", "x.db"]);
    assert!(err.contains("postgres://"), "{err}");

    let one = models_dir().join("cat-birdy.json");
    let err = fails_with(&["stats", "--models", one.to_str().unwrap()]);
    assert!(err.contains("--models: expected two or more"), "{err}");
}

#[test]
fn errors_name_the_file_or_the_flag() {
    let dir = tempfile::tempdir().unwrap();
    let file = |name: &str, text: &str| {
        let p = dir.path().join(name);
        std::fs::write(&p, text).unwrap();
        p.to_str().unwrap().to_string()
    };
    let empty = file("empty.json", "\n");
    let err = fails_with(&["vectormap", "--model", &empty]);
    assert!(
        err.contains(&format!("{empty}: the file is empty")),
        "{err}"
    );

    let not_json = file("not.json", "muscles?");
    let err = fails_with(&["vectormap", "--model", &not_json]);
    assert!(
        err.contains(&format!("{not_json}: malformed JSON")),
        "{err}"
    );

    let partial = file("partial.json", r#"{"name": "x"}"#);
    let err = fails_with(&["vectormap", "--model", &partial]);
    assert!(
        err.contains(&format!("{partial}: /dofs: required field is missing")),
        "{err}"
    );

    let missing = dir.path().join("missing.json");
    let err = fails_with(&["vectormap", "--model", missing.to_str().unwrap()]);
    assert!(
        err.contains(&format!("reading {}", missing.display())),
        "{err}"
    );

    let motion = file("throw.mot", "time\tx\n0\t1\n");
    let err = fails_with(&[
        "velocity",
        "--model",
        "examples/demo-leg.json",
        "--motion",
        &motion,
    ]);
    assert!(
        err.contains(&format!("{motion}: line 1: no `endheader` line")),
        "{err}"
    );

    // Job parameters are named by their flags.
    let err = fails_with(&[
        "vectormap",
        "--model",
        "examples/demo-leg.json",
        "--fibonacci",
        "10",
        "--muscles",
        "nope",
    ]);
    assert!(err.contains("--muscles: unknown muscle \"nope\""), "{err}");
    let err = fails_with(&[
        "vectormap",
        "--model",
        "examples/demo-leg.json",
        "--fibonacci",
        "10",
        "--alphas",
        "2",
    ]);
    assert!(err.contains("--alphas: "), "{err}");
}

#[test]
fn the_example_motion_runs_on_the_demo_model() {
    let v = ok_json(&[
        "velocity",
        "--model",
        "examples/demo-leg.json",
        "--motion",
        "examples/demo-kick.mot",
        "--iterations",
        "500",
        "--seed",
        "1",
    ]);
    assert_eq!(v["time_s"].as_array().unwrap().len(), 50);
    assert_eq!(v["exceeding"][0]["muscle"], "flexor", "{}", v["exceeding"]);
}

/// The replaced `--chunk-directions` (and its environment variable) is refused
/// with the name of its successor, so an old deployment is told, not ignored.
#[test]
fn the_replaced_chunk_flag_is_refused_by_name() {
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("m.db");
    let db = db.to_str().unwrap();
    let args = ["serve", "--listen", "127.0.0.1:0", "--database", db];
    let err = fails_with(&[&args[..], &["--chunk-directions", "2048"]].concat());
    assert!(err.contains("replaced by --chunk-lps"), "{err}");
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_musclefeas"))
        .args(args)
        .env("MUSCLEFEAS_CHUNK_DIRECTIONS", "2048")
        .output()
        .expect("run musclefeas");
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        !out.status.success() && err.contains("MUSCLEFEAS_CHUNK_LPS"),
        "{err}"
    );
}
