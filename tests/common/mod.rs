//! Shared test helpers: the published models in ../shared/models (override with
//! MUSCLEFEAS_MODELS), and a real server on a loopback port with a real SQLite file.
#![allow(dead_code)]

use std::path::PathBuf;

use musclefeas::model::LimbModel;

/// Directory of the published models.
pub fn models_dir() -> PathBuf {
    std::env::var_os("MUSCLEFEAS_MODELS")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../shared/models"))
}

pub fn model_bytes(file: &str) -> Vec<u8> {
    let path = models_dir().join(file);
    std::fs::read(&path).unwrap_or_else(|e| panic!("reading {}: {e}", path.display()))
}

pub fn load_model(file: &str) -> LimbModel {
    LimbModel::from_json_bytes(&model_bytes(file)).expect("published model is valid")
}

pub const CATS: [&str; 3] = ["cat-birdy.json", "cat-nikey.json", "cat-russl.json"];

/// A real `musclefeas serve` process on a loopback port with its own SQLite file.
pub struct Server {
    child: Option<std::process::Child>,
    pub base: String,
    pub db: PathBuf,
    pub dir: std::sync::Arc<tempfile::TempDir>,
    extra: Vec<String>,
}

impl Server {
    /// Starts a server on a fresh database.
    pub fn start(extra: &[&str]) -> Server {
        let dir = std::sync::Arc::new(tempfile::tempdir().expect("tempdir"));
        let db = dir.path().join("test.db");
        Self::start_on(dir, db, extra)
    }

    fn start_on(dir: std::sync::Arc<tempfile::TempDir>, db: PathBuf, extra: &[&str]) -> Server {
        use std::io::BufRead;
        let mut child = std::process::Command::new(env!("CARGO_BIN_EXE_musclefeas"))
            .args(["serve", "--listen", "127.0.0.1:0", "--database"])
            .arg(&db)
            .args(extra)
            .env("RUST_LOG", "info")
            .stderr(std::process::Stdio::piped())
            .stdout(std::process::Stdio::null())
            .spawn()
            .expect("spawn musclefeas");
        let stderr = child.stderr.take().expect("stderr");
        let (tx, rx) = std::sync::mpsc::channel();
        std::thread::spawn(move || {
            let mut tx = Some(tx);
            for line in std::io::BufReader::new(stderr)
                .lines()
                .map_while(Result::ok)
            {
                if std::env::var_os("MUSCLEFEAS_TEST_LOG").is_some() {
                    eprintln!("[server] {line}");
                }
                if line.contains("musclefeas ready")
                    && let Some(addr) = line
                        .split_whitespace()
                        .find_map(|w| w.strip_prefix("addr="))
                    && let Some(tx) = tx.take()
                {
                    let _ = tx.send(addr.to_string());
                }
            }
        });
        let addr = rx
            .recv_timeout(std::time::Duration::from_secs(30))
            .expect("server did not report ready within 30 s");
        Server {
            child: Some(child),
            base: format!("http://{addr}"),
            db,
            dir,
            extra: extra.iter().map(|s| s.to_string()).collect(),
        }
    }

    pub fn url(&self, path: &str) -> String {
        format!("{}{path}", self.base)
    }

    /// kill -9: no chance to clean up.
    pub fn kill(&mut self) {
        if let Some(mut c) = self.child.take() {
            let _ = c.kill();
            let _ = c.wait();
        }
    }

    /// SIGTERM, then wait for the process to exit.
    pub fn terminate(&mut self) -> std::process::ExitStatus {
        let mut c = self.child.take().expect("running");
        unsafe_sigterm(c.id());
        c.wait().expect("wait")
    }

    /// A new process on the same database file.
    pub fn restart(mut self) -> Server {
        self.kill();
        let extra: Vec<String> = self.extra.clone();
        let refs: Vec<&str> = extra.iter().map(String::as_str).collect();
        Self::start_on(self.dir.clone(), self.db.clone(), &refs)
    }
}

fn unsafe_sigterm(pid: u32) {
    let _ = std::process::Command::new("kill")
        .args(["-TERM", &pid.to_string()])
        .status();
}

impl Drop for Server {
    fn drop(&mut self) {
        self.kill();
    }
}

pub fn client() -> reqwest::Client {
    reqwest::Client::builder()
        .timeout(std::time::Duration::from_secs(120))
        .build()
        .expect("client")
}

/// POSTs a model file's bytes; returns its id.
pub async fn post_model(c: &reqwest::Client, s: &Server, bytes: Vec<u8>) -> String {
    let r = c
        .post(s.url("/v1/models"))
        .header("content-type", "application/json")
        .body(bytes)
        .send()
        .await
        .expect("post model");
    assert!(
        r.status().is_success(),
        "{}",
        r.text().await.unwrap_or_default()
    );
    r.json::<serde_json::Value>().await.unwrap()["id"]
        .as_str()
        .unwrap()
        .to_string()
}

/// POSTs a job; returns the response JSON (asserting 202).
pub async fn post_job(
    c: &reqwest::Client,
    s: &Server,
    body: &serde_json::Value,
) -> serde_json::Value {
    let r = c
        .post(s.url("/v1/jobs"))
        .json(body)
        .send()
        .await
        .expect("post job");
    let status = r.status();
    let v: serde_json::Value = r.json().await.unwrap();
    assert_eq!(status, 202, "{v}");
    v
}

/// Polls a job until it is finished; returns its final JSON.
pub async fn wait_job(c: &reqwest::Client, s: &Server, id: &str, secs: u64) -> serde_json::Value {
    let deadline = std::time::Instant::now() + std::time::Duration::from_secs(secs);
    loop {
        let v: serde_json::Value = c
            .get(s.url(&format!("/v1/jobs/{id}")))
            .send()
            .await
            .unwrap()
            .json()
            .await
            .unwrap();
        if ["succeeded", "failed", "cancelled"].contains(&v["status"].as_str().unwrap()) {
            return v;
        }
        assert!(
            std::time::Instant::now() < deadline,
            "job {id} not finished after {secs} s: {v}"
        );
        tokio::time::sleep(std::time::Duration::from_millis(50)).await;
    }
}

pub fn demo_model() -> Vec<u8> {
    std::fs::read(PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("examples/demo-leg.json"))
        .expect("demo model")
}
