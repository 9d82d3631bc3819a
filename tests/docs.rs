//! Executable documentation: every ```sh / ```bash / ```python block of
//! README.md and docs/*.md runs, in the order of its file, in one bash with
//! `set -euo pipefail` against a real server of its own (started here on a
//! loopback port with a fresh SQLite database; `BASE` is its URL, `musclefeas`
//! the binary under test on `PATH`, the repository's root the working
//! directory, `mktemp` under a directory removed afterwards). A block shown
//! with its output (a ```text block right after it) must print exactly that,
//! where a line `...` stands for any lines. A block that cannot run here is
//! marked `<!-- not run: REASON -->` on the line before its fence, and the
//! reason must be given.

use crate::common;

use common::*;
use std::path::{Path, PathBuf};

/// One fenced block of a Markdown file.
#[derive(Debug)]
struct Block {
    /// 1-based line of its opening fence.
    line: usize,
    /// 0-based line of its closing fence.
    end: usize,
    lang: String,
    text: String,
    /// The reason given by a `<!-- not run: ... -->` marker before it.
    not_run: Option<String>,
    /// The ```text block right after it: the output it must print.
    output: Option<String>,
}

/// The fenced blocks of `text`, with their markers and shown outputs.
fn blocks(text: &str) -> Vec<Block> {
    let lines: Vec<&str> = text.lines().collect();
    let mut out: Vec<Block> = vec![];
    let mut i = 0;
    while i < lines.len() {
        let Some(lang) = lines[i].trim_start().strip_prefix("```") else {
            i += 1;
            continue;
        };
        let start = i;
        let mut body = vec![];
        i += 1;
        while i < lines.len() && lines[i].trim_start() != "```" {
            body.push(lines[i]);
            i += 1;
        }
        let end = i;
        i += 1;
        let prev = (0..start)
            .rev()
            .map(|k| lines[k].trim())
            .find(|l| !l.is_empty())
            .unwrap_or("");
        let not_run = prev
            .strip_prefix("<!-- not run:")
            .and_then(|r| r.strip_suffix("-->"))
            .map(|r| r.trim().to_string());
        let text = body.join("\n") + "\n";
        if lang.trim() == "text"
            && let Some(last) = out.last_mut()
            && last.output.is_none()
            && lines[last.end + 1..start]
                .iter()
                .all(|l| l.trim().is_empty())
        {
            last.output = Some(text);
            continue;
        }
        out.push(Block {
            line: start + 1,
            end,
            lang: lang.trim().to_string(),
            text,
            not_run,
            output: None,
        });
    }
    out
}

/// Whether the printed `got` is the shown `want`, where a `want` line `...`
/// matches any number of lines; trailing spaces are ignored.
fn output_matches(want: &str, got: &str) -> bool {
    fn go(w: &[&str], g: &[&str]) -> bool {
        match w.split_first() {
            None => g.is_empty(),
            Some((&"...", rest)) => (0..=g.len()).any(|k| go(rest, &g[k..])),
            Some((first, rest)) => g
                .split_first()
                .is_some_and(|(h, grest)| h == first && go(rest, grest)),
        }
    }
    let w: Vec<&str> = want.lines().map(str::trim_end).collect();
    let g: Vec<&str> = got.lines().map(str::trim_end).collect();
    go(&w, &g)
}

fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// The documents whose blocks run: README.md and every docs/*.md.
fn documents() -> Vec<String> {
    let mut docs = vec!["README.md".to_string()];
    let mut more: Vec<String> = std::fs::read_dir(repo().join("docs"))
        .expect("docs/")
        .map(|e| e.expect("entry").file_name().into_string().expect("UTF-8"))
        .filter(|n| n.ends_with(".md"))
        .map(|n| format!("docs/{n}"))
        .collect();
    more.sort();
    docs.extend(more);
    docs
}

/// Runs the blocks of `doc` (a path relative to the repository) against a
/// fresh server; panics naming the block that failed or printed otherwise.
fn run_document(doc: &str) {
    let text = std::fs::read_to_string(repo().join(doc)).expect("document");
    let blocks = blocks(&text);
    let runnable = ["sh", "bash", "python"];
    for b in &blocks {
        if let Some(reason) = &b.not_run {
            assert!(
                !reason.is_empty(),
                "{doc}:{}: not run without a reason",
                b.line
            );
        } else if !runnable.contains(&b.lang.as_str()) && b.output.is_some() {
            panic!(
                "{doc}:{}: an output shown after a ```{} block",
                b.line, b.lang
            );
        }
    }
    let run: Vec<&Block> = blocks
        .iter()
        .filter(|b| b.not_run.is_none() && runnable.contains(&b.lang.as_str()))
        .collect();
    if run.is_empty() {
        return;
    }
    let s = Server::start(&[]);
    let work = tempfile::tempdir().expect("tempdir");
    let mut script = String::from("set -euo pipefail\n");
    for (k, b) in run.iter().enumerate() {
        let out = work.path().join(format!("{k}.out"));
        script += &format!("echo '>>> {doc}:{}' >&2\n", b.line);
        if b.lang == "python" {
            let file = work.path().join(format!("{k}.py"));
            std::fs::write(&file, &b.text).expect("write block");
            script += &format!("\"$DOCS_PYTHON\" {} > {}\n", file.display(), out.display());
        } else {
            script += &format!("{{\n{}}} > {}\n", b.text, out.display());
        }
    }
    let bin = Path::new(env!("CARGO_BIN_EXE_musclefeas"));
    let path = format!(
        "{}:{}",
        bin.parent().unwrap().display(),
        std::env::var("PATH").unwrap_or_default()
    );
    let mut cmd = std::process::Command::new("timeout");
    cmd.args(["600", "bash", "-c", &script])
        .current_dir(repo())
        .env("BASE", &s.base)
        .env("PATH", &path)
        // The blocks' `mktemp -d` directories go, and are removed, with ours.
        .env("TMPDIR", work.path())
        .env("MUSCLEFEAS_DATABASE", &s.database);
    // Python blocks, and shell blocks that run the Python package, use the
    // tests' virtual environment (python/test-venv.sh), whose bin/ comes
    // first on PATH after the binary's.
    let python = run
        .iter()
        .any(|b| b.lang == "python" || b.text.contains("python -m musclefeas"));
    if python {
        let py = crate::opensim::python::python();
        cmd.env(
            "PATH",
            format!("{}:{}", py.parent().unwrap().display(), path),
        );
        cmd.env("DOCS_PYTHON", py);
    }
    let started = std::time::Instant::now();
    let done = cmd.output().expect("run bash");
    let stderr = String::from_utf8_lossy(&done.stderr);
    let last = stderr
        .lines()
        .rfind(|l| l.starts_with(">>> "))
        .unwrap_or(">>> (before the first block)");
    assert!(
        done.status.success(),
        "the block at {} failed ({}):\n{stderr}",
        &last[4..],
        done.status
    );
    for (k, b) in run.iter().enumerate() {
        if let Some(want) = &b.output {
            let got = std::fs::read_to_string(work.path().join(format!("{k}.out")))
                .expect("block output");
            assert!(
                output_matches(want, &got),
                "{doc}:{}: printed\n{got}\nnot the shown\n{want}",
                b.line
            );
        }
    }
    eprintln!(
        "{doc}: {} blocks ran in {:.1} s",
        run.len(),
        started.elapsed().as_secs_f64()
    );
}

#[test]
fn the_block_reader_sees_markers_and_outputs() {
    let md = "a\n<!-- not run: docker -->\n```sh\ndocker ps\n```\n\n```sh\necho hi\n```\n```text\nhi\n```\n```bash\ntrue\n```\n";
    let b = blocks(md);
    assert_eq!(b.len(), 3, "{b:?}");
    assert_eq!(b[0].not_run.as_deref(), Some("docker"));
    assert_eq!(b[1].output.as_deref(), Some("hi\n"));
    assert!(b[1].not_run.is_none() && b[2].output.is_none());
    assert!(output_matches("a\n...\nd\n", "a\nb\nc\nd\n"));
    assert!(output_matches("a\n...\n", "a\n"));
    assert!(!output_matches("a\nb\n", "a\nc\n"));
    assert!(!output_matches("a\n", "a\nb\n"));
}

/// Every document is one of the tests below.
#[test]
fn every_document_is_run() {
    let tested = include_str!("docs.rs");
    for doc in documents() {
        assert!(
            tested.contains(&format!("run_document(\"{doc}\")")),
            "{doc} has no test in tests/docs.rs"
        );
    }
}

#[test]
fn readme() {
    run_document("README.md");
}

#[test]
fn guide() {
    run_document("docs/guide.md");
}

#[test]
fn operations() {
    run_document("docs/operations.md");
}

#[test]
fn methods() {
    run_document("docs/methods.md");
}

#[test]
fn performance() {
    run_document("docs/performance.md");
}

#[test]
fn api() {
    run_document("docs/api.md");
}

#[test]
fn format() {
    run_document("docs/FORMAT.md");
}

#[test]
fn opensim() {
    run_document("docs/opensim.md");
}

/// The Python package is the service's: `musclefeas.__version__` (which its
/// pyproject.toml reads as the package version) is Cargo.toml's version.
#[test]
fn python_package_version_is_the_services() {
    let init = std::fs::read_to_string(repo().join("python/src/musclefeas/__init__.py"))
        .expect("python/src/musclefeas/__init__.py");
    let version = init
        .lines()
        .find_map(|l| l.strip_prefix("__version__ = \""))
        .and_then(|v| v.strip_suffix('"'))
        .expect("a __version__ = \"...\" line");
    assert_eq!(version, env!("CARGO_PKG_VERSION"));
    let pyproject =
        std::fs::read_to_string(repo().join("python/pyproject.toml")).expect("pyproject");
    assert!(
        pyproject.contains("version = { attr = \"musclefeas.__version__\" }")
            && pyproject.contains("dynamic = [\"version\"]"),
        "python/pyproject.toml must take its version from musclefeas.__version__"
    );
    assert!(repo().join("python/src/musclefeas/py.typed").exists());
}
