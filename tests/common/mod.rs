//! Shared test helpers: the published models in ../shared/models (override with
//! MUSCLEFEAS_MODELS), real server and worker processes on loopback ports with a
//! real SQLite file or a fresh database on the tests' PostgreSQL
//! ([`postgres`]: MUSCLEFEAS_TEST_POSTGRES, or a throw-away cluster).
#![allow(dead_code)]

pub mod postgres;

use std::path::{Path, PathBuf};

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

/// What `../shared/bench/scipy_baseline.py` measured: scipy's HiGHS per
/// max-force LP and per bound LP (s), and its one-core extrapolation of a
/// full sweep (s).
pub struct ScipyBaseline {
    pub max_lp_s: f64,
    pub bound_lp_s: f64,
    pub extrapolated_s: f64,
}

/// Runs the scipy baseline with `python` on `model` (100 directions timed,
/// extrapolated to a sweep of `full` directions at 6 alphas), printing its
/// report; None, with the reason printed, when it cannot run (no numpy or
/// scipy on that python).
pub fn scipy_baseline(python: &Path, model: &Path, full: usize) -> Option<ScipyBaseline> {
    let script = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../shared/bench/scipy_baseline.py"
    );
    let out = std::process::Command::new(python)
        .arg(script)
        .arg(model)
        .args(["--directions", "100", "--full", &full.to_string()])
        .output();
    let out = match out {
        Ok(out) if out.status.success() => out,
        Ok(out) => {
            let err = String::from_utf8_lossy(&out.stderr);
            println!(
                "scipy baseline not run: {}",
                err.lines().last().unwrap_or("")
            );
            return None;
        }
        Err(e) => {
            println!("scipy baseline not run: {e}");
            return None;
        }
    };
    let report = String::from_utf8_lossy(&out.stdout);
    print!("{report}");
    // "... max-force LP: 812 us/LP; bound LP: 640 us/LP" and "... extrapolated
    // 12345 s on one core".
    let after = |key: &str| -> Option<f64> {
        let rest = report.split(key).nth(1)?;
        rest.split_whitespace().next()?.parse().ok()
    };
    Some(ScipyBaseline {
        max_lp_s: after("max-force LP: ")? * 1e-6,
        bound_lp_s: after("bound LP: ")? * 1e-6,
        extrapolated_s: after("extrapolated ")?,
    })
}

/// The database a test server uses.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Backend {
    Sqlite,
    Postgres,
}

/// Runs `$name(backend)` as two tests, `$name::sqlite` and `$name::postgres`,
/// so the API suite runs on both backends from one body.
#[allow(unused_macros)]
macro_rules! on_both_backends {
    ($($name:ident),* $(,)?) => {
        $(
            mod $name {
                #[tokio::test]
                async fn sqlite() {
                    super::$name(crate::common::Backend::Sqlite).await
                }
                #[tokio::test]
                async fn postgres() {
                    super::$name(crate::common::Backend::Postgres).await
                }
            }
        )*
    };
}

/// The admin database URL of the tests' PostgreSQL (see [`postgres`]).
pub fn postgres_url() -> String {
    postgres::admin_url()
}

/// Runs one statement on the admin database `url` (on its own thread and
/// runtime, so it also works from Drop and inside async tests).
fn admin_sql(url: &str, sql: String) {
    let url = url.to_string();
    std::thread::spawn(move || {
        let rt = tokio::runtime::Builder::new_current_thread()
            .enable_all()
            .build()
            .expect("runtime");
        rt.block_on(async {
            use sqlx::Connection;
            let mut c = sqlx::PgConnection::connect(&url)
                .await
                .unwrap_or_else(|e| panic!("PostgreSQL at {url} is not reachable: {e}"));
            sqlx::raw_sql(sqlx::AssertSqlSafe(sql))
                .execute(&mut c)
                .await
                .expect("admin statement");
        })
    })
    .join()
    .expect("admin thread");
}

/// A fresh PostgreSQL database for one test (`mf_<random>`), dropped afterwards.
pub struct PgDb {
    pub url: String,
    name: String,
    /// The admin database URL of its server, where it is dropped at the end
    /// (None: on a test's own cluster, deleted whole).
    admin: Option<String>,
}

impl PgDb {
    /// On the tests' shared server.
    pub fn create() -> std::sync::Arc<PgDb> {
        let admin = postgres_url();
        let mut db = Self::named_on(&admin);
        db.admin = Some(admin);
        std::sync::Arc::new(db)
    }

    /// On a test's own cluster ([`postgres::OwnCluster`]), which may be down
    /// when this is dropped: deleted with the cluster, not dropped.
    pub fn create_on(cluster: &postgres::OwnCluster) -> std::sync::Arc<PgDb> {
        std::sync::Arc::new(Self::named_on(&cluster.url))
    }

    fn named_on(admin: &str) -> PgDb {
        use std::hash::{BuildHasher, Hasher};
        let mut h = std::collections::hash_map::RandomState::new().build_hasher();
        h.write_u32(std::process::id());
        let name = format!("mf_{:016x}", h.finish());
        admin_sql(admin, format!("CREATE DATABASE {name}"));
        let (server, _) = admin.rsplit_once('/').expect("a database URL");
        PgDb {
            url: format!("{server}/{name}"),
            name,
            admin: None,
        }
    }

    /// Runs a query on this database (e.g. to count rows).
    pub async fn scalar(&self, sql: &'static str) -> i64 {
        use sqlx::Connection;
        let mut c = sqlx::PgConnection::connect(&self.url)
            .await
            .expect("connect");
        sqlx::query_scalar(sql)
            .fetch_one(&mut c)
            .await
            .expect("query")
    }
}

impl Drop for PgDb {
    fn drop(&mut self) {
        if let Some(admin) = &self.admin {
            admin_sql(
                admin,
                format!("DROP DATABASE IF EXISTS {} WITH (FORCE)", self.name),
            );
        }
    }
}

/// Everything a process wrote to stderr (its log), as it arrives.
pub type Log = std::sync::Arc<std::sync::Mutex<String>>;

/// The log once `holds` is true of it, or None after `secs` seconds. A line
/// logged as a response is sent can reach the log after the client has the
/// response (stderr is read by another thread).
pub async fn wait_log(log: &Log, secs: u64, holds: impl Fn(&str) -> bool) -> Option<String> {
    let t = std::time::Instant::now();
    loop {
        let now = log.lock().unwrap().clone();
        if holds(&now) {
            return Some(now);
        }
        if t.elapsed() > std::time::Duration::from_secs(secs) {
            return None;
        }
        tokio::time::sleep(std::time::Duration::from_millis(20)).await;
    }
}

/// Spawns `musclefeas <args>` with `RUST_LOG=rust_log` and waits for the stderr
/// line containing `ready`; returns the process, the `addr=` of that line, if
/// any, and its log.
fn spawn_ready(
    args: &[String],
    rust_log: &str,
    ready: &'static str,
    tag: String,
) -> (std::process::Child, String, Log) {
    spawn_ready_with(
        std::process::Command::new(env!("CARGO_BIN_EXE_musclefeas")),
        args,
        rust_log,
        ready,
        tag,
    )
}

/// [`spawn_ready`] of a prepared command (e.g. with resource limits).
fn spawn_ready_with(
    mut command: std::process::Command,
    args: &[String],
    rust_log: &str,
    ready: &'static str,
    tag: String,
) -> (std::process::Child, String, Log) {
    use std::io::BufRead;
    let mut child = command
        .args(args)
        .env("RUST_LOG", rust_log)
        .stderr(std::process::Stdio::piped())
        .stdout(std::process::Stdio::null())
        .spawn()
        .expect("spawn musclefeas");
    let stderr = child.stderr.take().expect("stderr");
    let (tx, rx) = std::sync::mpsc::channel();
    let log = Log::default();
    let sink = log.clone();
    std::thread::spawn(move || {
        let mut tx = Some(tx);
        for line in std::io::BufReader::new(stderr)
            .lines()
            .map_while(Result::ok)
        {
            if std::env::var_os("MUSCLEFEAS_TEST_LOG").is_some() {
                eprintln!("[{tag}] {line}");
            }
            if let Ok(mut l) = sink.lock() {
                l.push_str(&line);
                l.push('\n');
            }
            if line.contains(ready)
                && let Some(tx) = tx.take()
            {
                let addr = line
                    .split_whitespace()
                    .find_map(|w| w.strip_prefix("addr="))
                    .unwrap_or_default();
                let _ = tx.send(addr.to_string());
            }
        }
    });
    let addr = rx
        .recv_timeout(std::time::Duration::from_secs(30))
        .unwrap_or_else(|_| panic!("musclefeas {} did not report ready within 30 s", args[0]));
    (child, addr, log)
}

/// A child process that is killed -9 when dropped.
pub struct Proc(Option<std::process::Child>);

impl Proc {
    /// kill -9: no chance to clean up.
    pub fn kill(&mut self) {
        if let Some(mut c) = self.0.take() {
            let _ = c.kill();
            let _ = c.wait();
        }
    }

    /// SIGTERM, then wait for the process to exit.
    pub fn terminate(&mut self) -> std::process::ExitStatus {
        self.sigterm();
        self.wait()
    }

    /// SIGTERM, without waiting (several processes can then drain at once).
    pub fn sigterm(&self) {
        unsafe_sigterm(self.0.as_ref().expect("running").id());
    }

    /// Waits for the process to exit.
    pub fn wait(&mut self) -> std::process::ExitStatus {
        self.0.take().expect("running").wait().expect("wait")
    }
}

impl Drop for Proc {
    fn drop(&mut self) {
        self.kill();
    }
}

/// The command line's `musclefeas vectormap --model <published model> <args>` JSON.
pub fn cli_vectormap(model: &str, args: &[&str]) -> serde_json::Value {
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_musclefeas"))
        .arg("vectormap")
        .args(args)
        .arg("--model")
        .arg(models_dir().join(model))
        .output()
        .expect("run musclefeas vectormap");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).expect("CLI JSON")
}

/// A real `musclefeas serve` process on a loopback port with its own database:
/// a SQLite file, or a fresh PostgreSQL database.
pub struct Server {
    pub process: Proc,
    pub base: String,
    pub database: String,
    pub dir: std::sync::Arc<tempfile::TempDir>,
    pub pg: Option<std::sync::Arc<PgDb>>,
    /// The server's log (RUST_LOG=info, or trace for `start_traced`).
    pub log: Log,
    extra: Vec<String>,
}

impl Server {
    /// Starts a server on a fresh SQLite database.
    pub fn start(extra: &[&str]) -> Server {
        Self::on(Backend::Sqlite, extra)
    }

    /// Starts a server on a fresh database of `backend`.
    pub fn on(backend: Backend, extra: &[&str]) -> Server {
        match backend {
            Backend::Sqlite => Self::start_sqlite(extra),
            Backend::Postgres => Self::start_pg(&PgDb::create(), extra),
        }
    }

    fn start_sqlite(extra: &[&str]) -> Server {
        let dir = std::sync::Arc::new(tempfile::tempdir().expect("tempdir"));
        let db = dir.path().join("test.db").to_string_lossy().into_owned();
        Self::start_on(dir, db, None, extra)
    }

    /// Starts a server on the SQLite file `database` (e.g. a restored backup) in `dir`.
    pub fn on_sqlite_file(
        dir: std::sync::Arc<tempfile::TempDir>,
        database: String,
        extra: &[&str],
    ) -> Server {
        Self::start_on(dir, database, None, extra)
    }

    /// Starts a server on a fresh SQLite database logging everything (RUST_LOG=trace).
    pub fn start_traced(extra: &[&str]) -> Server {
        let dir = std::sync::Arc::new(tempfile::tempdir().expect("tempdir"));
        let db = dir.path().join("test.db").to_string_lossy().into_owned();
        Self::launch(dir, db, None, extra, "trace")
    }

    /// Starts a server on a PostgreSQL database (another may share it).
    pub fn start_pg(db: &std::sync::Arc<PgDb>, extra: &[&str]) -> Server {
        let dir = std::sync::Arc::new(tempfile::tempdir().expect("tempdir"));
        Self::start_on(dir, db.url.clone(), Some(db.clone()), extra)
    }

    fn start_on(
        dir: std::sync::Arc<tempfile::TempDir>,
        database: String,
        pg: Option<std::sync::Arc<PgDb>>,
        extra: &[&str],
    ) -> Server {
        Self::launch(dir, database, pg, extra, "info")
    }

    /// Starts a server on a fresh SQLite database in a process whose
    /// descriptor limit (soft and hard) is `descriptors`.
    pub fn start_with_descriptor_limit(descriptors: u64, extra: &[&str]) -> Server {
        use std::os::unix::process::CommandExt;
        let mut command = std::process::Command::new(env!("CARGO_BIN_EXE_musclefeas"));
        // SAFETY: setrlimit is async-signal-safe and touches no parent state.
        unsafe {
            command.pre_exec(move || {
                let r = libc::rlimit {
                    rlim_cur: descriptors,
                    rlim_max: descriptors,
                };
                if libc::setrlimit(libc::RLIMIT_NOFILE, &r) == 0 {
                    Ok(())
                } else {
                    Err(std::io::Error::last_os_error())
                }
            });
        }
        let dir = std::sync::Arc::new(tempfile::tempdir().expect("tempdir"));
        let db = dir.path().join("test.db").to_string_lossy().into_owned();
        Self::launch_with(command, dir, db, None, extra, "info")
    }

    fn launch(
        dir: std::sync::Arc<tempfile::TempDir>,
        database: String,
        pg: Option<std::sync::Arc<PgDb>>,
        extra: &[&str],
        rust_log: &str,
    ) -> Server {
        let command = std::process::Command::new(env!("CARGO_BIN_EXE_musclefeas"));
        Self::launch_with(command, dir, database, pg, extra, rust_log)
    }

    fn launch_with(
        command: std::process::Command,
        dir: std::sync::Arc<tempfile::TempDir>,
        database: String,
        pg: Option<std::sync::Arc<PgDb>>,
        extra: &[&str],
        rust_log: &str,
    ) -> Server {
        let mut args: Vec<String> = ["serve", "--listen", "127.0.0.1:0", "--database", &database]
            .iter()
            .map(|s| s.to_string())
            .collect();
        args.extend(extra.iter().map(|s| s.to_string()));
        let (child, addr, log) = spawn_ready_with(
            command,
            &args,
            rust_log,
            "musclefeas ready",
            "server".into(),
        );
        Server {
            process: Proc(Some(child)),
            base: format!("http://{addr}"),
            database,
            dir,
            pg,
            log,
            extra: extra.iter().map(|s| s.to_string()).collect(),
        }
    }

    pub fn url(&self, path: &str) -> String {
        format!("{}{path}", self.base)
    }

    /// The server's process id (for /proc readings).
    pub fn pid(&self) -> u32 {
        self.process.0.as_ref().expect("running").id()
    }

    /// kill -9: no chance to clean up.
    pub fn kill(&mut self) {
        self.process.kill();
    }

    /// SIGTERM, then wait for the process to exit.
    pub fn terminate(&mut self) -> std::process::ExitStatus {
        self.process.terminate()
    }

    /// A new process on the same database.
    pub fn restart(self) -> Server {
        let extra: Vec<String> = self.extra.clone();
        self.restart_with(&extra.iter().map(String::as_str).collect::<Vec<_>>())
    }

    /// A new process on the same database, with options `refs` instead.
    pub fn restart_with(mut self, refs: &[&str]) -> Server {
        self.kill();
        Self::start_on(
            self.dir.clone(),
            self.database.clone(),
            self.pg.clone(),
            refs,
        )
    }
}

/// A real `musclefeas worker` process (no HTTP) on a PostgreSQL database.
pub struct Worker {
    pub process: Proc,
    pub pid: u32,
    pub log: Log,
}

impl Worker {
    /// A worker with one job slot and one compute thread (`--workers 1
    /// --threads 1`), and `extra` options: the tests' scale-out unit.
    pub fn single(db: &std::sync::Arc<PgDb>, extra: &[&str]) -> Worker {
        let mut args = vec!["--workers", "1", "--threads", "1"];
        args.extend_from_slice(extra);
        Worker::start(db, &args)
    }

    pub fn start(db: &std::sync::Arc<PgDb>, extra: &[&str]) -> Worker {
        let mut args: Vec<String> = vec!["worker".into(), "--database".into(), db.url.clone()];
        args.extend(extra.iter().map(|s| s.to_string()));
        let (child, _, log) =
            spawn_ready(&args, "info", "musclefeas worker ready", "worker".into());
        Worker {
            pid: child.id(),
            process: Proc(Some(child)),
            log,
        }
    }
}

/// Sends the signal `sig` (`-STOP`, `-CONT`, ...) to a process; panics if `kill` fails.
pub fn signal(pid: u32, sig: &str) {
    let ok = std::process::Command::new("kill")
        .args([sig, &pid.to_string()])
        .status()
        .expect("kill")
        .success();
    assert!(ok, "kill {sig} {pid}");
}

fn unsafe_sigterm(pid: u32) {
    let _ = std::process::Command::new("kill")
        .args(["-TERM", &pid.to_string()])
        .status();
}

pub fn client() -> reqwest::Client {
    reqwest::Client::builder()
        .timeout(std::time::Duration::from_secs(120))
        .build()
        .expect("client")
}

/// GETs `url` and parses the body as JSON.
pub async fn get_json(c: &reqwest::Client, url: String) -> serde_json::Value {
    c.get(url)
        .send()
        .await
        .expect("GET")
        .json()
        .await
        .expect("JSON body")
}

/// GETs `url`, which must answer 200, and returns the body as text.
pub async fn get_text(c: &reqwest::Client, url: String) -> String {
    let r = c.get(&url).send().await.expect("GET");
    assert_eq!(r.status(), 200, "GET {url}");
    r.text().await.expect("text body")
}

/// POSTs a model file's bytes as JSON; returns the response, whatever it is.
pub async fn send_model(c: &reqwest::Client, s: &Server, bytes: Vec<u8>) -> reqwest::Response {
    c.post(s.url("/v1/models"))
        .header("content-type", "application/json")
        .body(bytes)
        .send()
        .await
        .expect("post model")
}

/// POSTs a job request; returns the response, whatever it is.
pub async fn send_job(
    c: &reqwest::Client,
    s: &Server,
    body: &serde_json::Value,
) -> reqwest::Response {
    c.post(s.url("/v1/jobs"))
        .json(body)
        .send()
        .await
        .expect("post job")
}

/// POSTs `bytes` to `route` with `content_type`; returns the stored id.
pub async fn post_input(
    c: &reqwest::Client,
    s: &Server,
    route: &str,
    content_type: &str,
    bytes: Vec<u8>,
) -> String {
    let r = c
        .post(s.url(route))
        .header("content-type", content_type)
        .body(bytes)
        .send()
        .await
        .expect("POST input");
    assert!(r.status().is_success(), "{route}: {}", r.status());
    r.json::<serde_json::Value>().await.unwrap()["id"]
        .as_str()
        .unwrap()
        .to_string()
}

/// Status and body bytes of a GET.
pub async fn get_bytes(c: &reqwest::Client, url: String) -> (u16, Vec<u8>) {
    let r = c.get(url).send().await.expect("GET");
    (r.status().as_u16(), r.bytes().await.expect("body").to_vec())
}

/// Runs `musclefeas <args>`; returns (success, stderr).
pub fn musclefeas(args: &[&str]) -> (bool, String) {
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_musclefeas"))
        .args(args)
        .output()
        .expect("run musclefeas");
    (
        out.status.success(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

/// POSTs a model file's bytes; returns its id.
pub async fn post_model(c: &reqwest::Client, s: &Server, bytes: Vec<u8>) -> String {
    let r = send_model(c, s, bytes).await;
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
    let r = send_job(c, s, body).await;
    let status = r.status();
    let v: serde_json::Value = r.json().await.unwrap();
    assert_eq!(status, 202, "{v}");
    v
}

/// Submits a job (202) and returns its id.
pub async fn submit(c: &reqwest::Client, s: &Server, body: &serde_json::Value) -> String {
    let v = post_job(c, s, body).await;
    v["id"].as_str().expect("job id").to_string()
}

/// Polls a job (every 50 ms, for at most `secs`) until `done` holds for its JSON;
/// returns that JSON, or None at the deadline.
pub async fn poll_job(
    c: &reqwest::Client,
    s: &Server,
    id: &str,
    secs: u64,
    done: impl Fn(&serde_json::Value) -> bool,
) -> Option<serde_json::Value> {
    let deadline = std::time::Instant::now() + std::time::Duration::from_secs(secs);
    while std::time::Instant::now() < deadline {
        let v = get_json(c, s.url(&format!("/v1/jobs/{id}"))).await;
        if done(&v) {
            return Some(v);
        }
        tokio::time::sleep(std::time::Duration::from_millis(50)).await;
    }
    None
}

/// Polls a job until it is finished; returns its final JSON.
pub async fn wait_job(c: &reqwest::Client, s: &Server, id: &str, secs: u64) -> serde_json::Value {
    let finished = |v: &serde_json::Value| {
        ["succeeded", "failed", "cancelled"].contains(&v["status"].as_str().unwrap())
    };
    poll_job(c, s, id, secs, finished)
        .await
        .unwrap_or_else(|| panic!("job {id} not finished after {secs} s"))
}

pub fn demo_model() -> Vec<u8> {
    std::fs::read(PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("examples/demo-leg.json"))
        .expect("demo model")
}

/// `musclefeas token create` on the server's database; returns the secret.
pub fn create_token(s: &Server, name: &str, role: &str) -> String {
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_musclefeas"))
        .args([
            "token",
            "create",
            "--name",
            name,
            "--role",
            role,
            "--database",
            &s.database,
        ])
        .output()
        .expect("run musclefeas token create");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8(out.stdout)
        .expect("UTF-8")
        .trim()
        .to_string()
}

/// A client that sends `Authorization: Bearer <token>` on every request.
pub fn client_with_token(token: &str) -> reqwest::Client {
    client_with_token_timeout(token, std::time::Duration::from_secs(120))
}

/// [`client_with_token`] giving up on a request after `timeout`.
pub fn client_with_token_timeout(token: &str, timeout: std::time::Duration) -> reqwest::Client {
    let mut headers = reqwest::header::HeaderMap::new();
    headers.insert(
        reqwest::header::AUTHORIZATION,
        reqwest::header::HeaderValue::from_str(&format!("Bearer {token}")).expect("header"),
    );
    reqwest::Client::builder()
        .timeout(timeout)
        .default_headers(headers)
        .build()
        .expect("client")
}

/// Asserts a problem+json answer with `status`; returns its body.
pub async fn problem(r: reqwest::Response, status: u16) -> serde_json::Value {
    assert_eq!(r.status().as_u16(), status);
    let ct = r.headers()["content-type"].to_str().unwrap().to_string();
    assert_eq!(ct, "application/problem+json");
    let v: serde_json::Value = r.json().await.unwrap();
    assert_eq!(v["status"], status);
    assert!(
        v["title"].is_string() && v["detail"].is_string() && v["type"].is_string(),
        "{v}"
    );
    v
}

/// The `path`s of a problem's field errors.
pub fn paths(p: &serde_json::Value) -> Vec<String> {
    p["errors"]
        .as_array()
        .map(|a| {
            a.iter()
                .map(|e| e["path"].as_str().unwrap().to_string())
                .collect()
        })
        .unwrap_or_default()
}

/// The field error at `path` of a problem; panics naming `what` when it has none.
pub fn fault_at<'a>(p: &'a serde_json::Value, path: &str, what: &str) -> &'a str {
    p["errors"]
        .as_array()
        .unwrap_or_else(|| panic!("{what}: no field errors: {p}"))
        .iter()
        .find(|e| e["path"] == path)
        .and_then(|e| e["message"].as_str())
        .unwrap_or_else(|| panic!("{what}: no error at {path}: {p}"))
}

/// Submits each `(body, path, says)` and asserts a 422 whose field error at
/// `path` contains `says`.
pub async fn assert_rejected(
    c: &reqwest::Client,
    s: &Server,
    cases: &[(serde_json::Value, &str, &str)],
) {
    for (body, path, says) in cases {
        let p = problem(send_job(c, s, body).await, 422).await;
        let message = fault_at(&p, path, &body.to_string());
        assert!(message.contains(says), "{body}: {message}");
    }
}

/// A JSON number as f64; panics on anything else.
pub fn num(v: &serde_json::Value) -> f64 {
    v.as_f64().unwrap_or_else(|| panic!("not a number: {v}"))
}

/// A result without its `provenance` (timings, hosts), to compare numbers.
pub fn without_provenance(mut r: serde_json::Value) -> serde_json::Value {
    r.as_object_mut().expect("an object").remove("provenance");
    r
}

/// User + system CPU seconds of a running process (Linux /proc; 100 ticks/s).
pub fn cpu_seconds(pid: u32) -> f64 {
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).unwrap_or_default();
    // After the parenthesised command: state, ppid, ..., utime (14th field), stime (15th).
    let fields: Vec<&str> = stat
        .rsplit_once(')')
        .map_or("", |p| p.1)
        .split_whitespace()
        .collect();
    let ticks = |i: usize| {
        fields
            .get(i)
            .and_then(|x| x.parse::<f64>().ok())
            .unwrap_or(0.0)
    };
    (ticks(11) + ticks(12)) / 100.0
}

/// Workers holding a chunk of `job` (`GET /v1/workers`): (worker pid, chunk).
pub async fn chunk_holders(c: &reqwest::Client, s: &Server, job: &str) -> Vec<(u64, u64)> {
    let w = get_json(c, s.url("/v1/workers")).await;
    let mut out = vec![];
    for worker in w["workers"].as_array().unwrap() {
        for cur in worker["current"].as_array().unwrap() {
            if cur["job"] == job && cur["chunk"].is_u64() {
                out.push((
                    worker["pid"].as_u64().unwrap(),
                    cur["chunk"].as_u64().unwrap(),
                ));
            }
        }
    }
    out
}

/// Seconds from `POST /v1/jobs` to `succeeded` as a client learns it with long
/// polls (`?wait=30`: answered when the job ends), with the job id.
pub async fn time_job(c: &reqwest::Client, s: &Server, body: serde_json::Value) -> (String, f64) {
    let t = std::time::Instant::now();
    let job = post_job(c, s, &body).await;
    let id = job["id"].as_str().unwrap().to_string();
    loop {
        let v = get_json(c, s.url(&format!("/v1/jobs/{id}?wait=30"))).await;
        match v["status"].as_str().unwrap() {
            "succeeded" => break,
            "failed" | "cancelled" => panic!("{v}"),
            _ => {}
        }
    }
    (id, t.elapsed().as_secs_f64())
}

/// The median of some timings.
pub fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

/// The velocity engine's parameters of a `fiber_velocity` request's parameter
/// members (`model` and `motion` filled in), read and checked as `POST
/// /v1/jobs` reads them; faults carry the request's JSON paths.
pub fn velocity_params(
    members: serde_json::Value,
) -> Result<musclefeas::velocity::VelocityParams, musclefeas::model::Invalid> {
    use musclefeas::jobs::kinds::{fiber_velocity, request::read_request};
    let mut body = members.as_object().expect("an object").clone();
    body.insert("model".into(), "m".into());
    body.insert("motion".into(), "t".into());
    read_request::<fiber_velocity::Request>(&body).map(|r| fiber_velocity::velocity_params(&r))
}

/// A memory figure of a process from /proc/PID/status (`VmRSS`: resident now;
/// `VmHWM`: the peak resident so far), in bytes.
pub fn memory(pid: u32, field: &str) -> u64 {
    let status = std::fs::read_to_string(format!("/proc/{pid}/status")).unwrap();
    let kb: u64 = status
        .lines()
        .find_map(|l| l.strip_prefix(field)?.strip_prefix(':'))
        .and_then(|v| v.split_whitespace().next()?.parse().ok())
        .unwrap_or_else(|| panic!("no {field} in /proc/{pid}/status"));
    kb * 1024
}

/// Resident memory of a process, in bytes.
pub fn rss(pid: u32) -> u64 {
    memory(pid, "VmRSS")
}

/// A cat-birdy sweep: max force and adf's bounds at alpha 1, `solver` fast or reference.
pub fn sweep(model: &str, dirs: usize, solver: &str) -> serde_json::Value {
    serde_json::json!({"kind": "vectormap", "model": model, "directions": {"fibonacci": dirs},
           "alphas": [1.0], "muscles": ["adf"], "solver": solver})
}

/// The numbers of a [`sweep`]'s result (or of [`undisturbed`]'s), to compare.
pub fn numbers(r: &serde_json::Value) -> serde_json::Value {
    serde_json::json!({"max_force": r["max_force"], "bounds": r["bounds"],
           "activation_at_max": r["activation_at_max"], "status": r["status"]})
}

/// The same sweep by the command line: no database, no chunks, nobody paused.
pub fn undisturbed(dirs: usize, solver: &str) -> serde_json::Value {
    cli_vectormap(
        "cat-birdy.json",
        &[
            "--fibonacci",
            &dirs.to_string(),
            "--alphas",
            "1",
            "--muscles",
            "adf",
            "--solver",
            solver,
        ],
    )
}

/// CSV text as (header, rows of cells; an empty cell is NaN).
pub fn parse_csv(text: &str) -> (Vec<String>, Vec<Vec<f64>>) {
    let mut lines = text.lines();
    let header = lines.next().unwrap().split(',').map(String::from).collect();
    let rows = lines
        .map(|l| {
            l.split(',')
                .map(|c| {
                    if c.is_empty() {
                        f64::NAN
                    } else {
                        c.parse().unwrap()
                    }
                })
                .collect()
        })
        .collect();
    (header, rows)
}
