//! The PostgreSQL server of the tests: the one named by MUSCLEFEAS_TEST_POSTGRES,
//! or else a throw-away cluster this test process starts itself with the
//! system's `initdb` and `postgres` (Debian: /usr/lib/postgresql/*/bin) in a
//! temporary directory, on a free loopback port, with trust authentication.
//!
//! The cluster runs under a small `sh` guard that reads its stdin: the test
//! process holds the other end of that pipe until it exits (however it exits),
//! then the guard stops the server (fast shutdown) and deletes the directory.
//! `initdb` refuses to run as root, so as root both run as the `postgres` user.

use std::io::Read;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::OnceLock;
use std::time::{Duration, Instant};

/// Environment variable naming an existing server's admin database URL.
pub const ENV: &str = "MUSCLEFEAS_TEST_POSTGRES";

/// The admin database URL of the tests' server (a database is created per test).
pub fn admin_url() -> String {
    if let Ok(url) = std::env::var(ENV) {
        return url;
    }
    static CLUSTER: OnceLock<Result<Cluster, String>> = OnceLock::new();
    match CLUSTER.get_or_init(Cluster::start) {
        Ok(c) => c.url.clone(),
        Err(why) => panic!(
            "the PostgreSQL tests need a server and none is available: {why}.\n\
             Either install the PostgreSQL server package (Debian: apt-get install postgresql), \
             so the tests start a throw-away cluster with its initdb and postgres, \
             or set {ENV}=postgres://user@host:port/db to a server (trust or password in the URL) \
             on which that user may create databases."
        ),
    }
}

/// A running throw-away cluster; its guard removes it when this process exits.
struct Cluster {
    url: String,
    /// Held open for the life of the process: closing it stops the cluster.
    _guard: Child,
}

/// The unprivileged user a root process runs `initdb`/`postgres` as.
const UNPRIVILEGED_USER: &str = "postgres";

impl Cluster {
    /// A fresh cluster; a port taken between choosing and binding is retried
    /// with a new cluster on another port.
    fn start() -> Result<Cluster, String> {
        let bin = server_bin_dir()?;
        let user = run_as()?;
        let mut last = String::new();
        for _ in 0..3 {
            match Self::init(&bin, user).and_then(|dir| Self::launch(&bin, user, &dir)) {
                Ok(c) => return Ok(c),
                Err(e) => last = e,
            }
        }
        Err(last)
    }

    /// `initdb` in a new temporary directory (owned by `user`); returns it.
    fn init(bin: &Path, user: Option<(u32, u32)>) -> Result<PathBuf, String> {
        let dir = tempfile::Builder::new()
            .prefix("musclefeas-test-pg-")
            .tempdir()
            .map_err(|e| format!("creating a temporary directory: {e}"))?
            .keep();
        if let Some((uid, gid)) = user {
            std::os::unix::fs::chown(&dir, Some(uid), Some(gid))
                .map_err(|e| format!("handing {} to {UNPRIVILEGED_USER}: {e}", dir.display()))?;
        }
        let initdb = bin.join("initdb");
        let out = command(&initdb, user, &dir)
            .args(["--auth=trust", "--username=postgres", "--encoding=UTF8"])
            .args(["--locale=C", "--no-sync", "--pgdata"])
            .arg(dir.join("data"))
            .output()
            .map_err(|e| format!("running {}: {e}", initdb.display()))?;
        if !out.status.success() {
            let _ = std::fs::remove_dir_all(&dir);
            return Err(format!(
                "{} failed: {}",
                initdb.display(),
                String::from_utf8_lossy(&out.stderr).trim()
            ));
        }
        Ok(dir)
    }

    /// Starts `postgres` of the cluster in `dir` on a free port under the guard
    /// and waits until it accepts connections. The guard removes `dir` when the
    /// server stops, whether at start (then this fails) or when this process exits.
    fn launch(bin: &Path, user: Option<(u32, u32)>, dir: &Path) -> Result<Cluster, String> {
        let port = free_port()?;
        let log = dir.join("server.log");
        // $1 postgres, $2 cluster dir, $3 port. The subshell waits for the end of
        // stdin (this process exiting; fd 3, as background jobs get /dev/null as
        // stdin) and then asks for a fast shutdown.
        let script = r#"
trap '' INT TERM HUP
exec 3<&0
"$1" -D "$2/data" -p "$3" -k "$2" -c listen_addresses=127.0.0.1 \
     -c fsync=off -c synchronous_commit=off -c full_page_writes=off \
     -c max_connections=300 -c shared_buffers=32MB >"$2/server.log" 2>&1 3<&- &
pid=$!
( cat <&3 >/dev/null; kill -INT "$pid" 2>/dev/null ) &
wait "$pid"
status=$?
rm -rf "$2"
exit "$status"
"#;
        let postgres = bin.join("postgres");
        let mut guard = command(Path::new("sh"), user, dir)
            .arg("-c")
            .arg(script)
            .arg("musclefeas-test-pg-guard")
            .arg(&postgres)
            .arg(dir)
            .arg(port.to_string())
            .stdin(Stdio::piped())
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .map_err(|e| format!("starting the cluster's guard (sh): {e}"))?;
        let deadline = Instant::now() + Duration::from_secs(30);
        let mut text = String::new();
        while Instant::now() < deadline {
            // Read before checking for an exit: the guard deletes the log then.
            text.clear();
            let _ = std::fs::File::open(&log).and_then(|mut f| f.read_to_string(&mut text));
            if accepts(port) {
                let url = format!("postgres://postgres@127.0.0.1:{port}/postgres");
                return Ok(Cluster { url, _guard: guard });
            }
            if let Ok(Some(_)) = guard.try_wait() {
                return Err(format!(
                    "{} exited at start: {}",
                    postgres.display(),
                    text.trim()
                ));
            }
            std::thread::sleep(Duration::from_millis(50));
        }
        drop(guard.stdin.take());
        let _ = guard.wait();
        Err(format!(
            "{} did not accept connections on port {port} within 30 s: {}",
            postgres.display(),
            text.trim()
        ))
    }
}

/// A throw-away cluster of one test's own, run by `pg_ctl` so the test can stop,
/// start and restart it (the shared one of [`admin_url`] must stay up). A guard
/// like the shared cluster's stops it (immediate) and deletes its directory
/// when this process exits, however it exits; `Drop` does the same sooner.
pub struct OwnCluster {
    /// Its admin database URL.
    pub url: String,
    bin: PathBuf,
    user: Option<(u32, u32)>,
    dir: PathBuf,
    port: u16,
    guard: Option<Child>,
}

impl OwnCluster {
    /// `initdb` and `pg_ctl start` on a free loopback port.
    pub fn start() -> OwnCluster {
        let bin = server_bin_dir().expect("PostgreSQL's initdb and postgres");
        let user = run_as().expect("a user to run PostgreSQL as");
        let dir = Cluster::init(&bin, user).expect("initdb");
        let port = free_port().expect("a free port");
        // $1 pg_ctl, $2 cluster dir: waits for the end of stdin (this process
        // exiting), then stops the server at once and deletes the directory.
        let script = r#"
trap '' INT TERM HUP
cat >/dev/null
"$1" -D "$2/data" -m immediate stop >/dev/null 2>&1
rm -rf "$2"
"#;
        let guard = command(Path::new("sh"), user, &dir)
            .arg("-c")
            .arg(script)
            .arg("musclefeas-test-pg-guard")
            .arg(bin.join("pg_ctl"))
            .arg(&dir)
            .stdin(Stdio::piped())
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .expect("the cluster's guard (sh)");
        let c = OwnCluster {
            url: format!("postgres://postgres@127.0.0.1:{port}/postgres"),
            bin,
            user,
            dir,
            port,
            guard: Some(guard),
        };
        c.start_server();
        c
    }

    /// `pg_ctl ARGS -D <data>`, waiting for it (`-w`); panics on failure.
    fn pg_ctl(&self, args: &[&str]) {
        let out = command(&self.bin.join("pg_ctl"), self.user, &self.dir)
            .args(args)
            .arg("-w")
            .arg("-D")
            .arg(self.dir.join("data"))
            .output()
            .expect("running pg_ctl");
        assert!(
            out.status.success(),
            "pg_ctl {args:?}: {}{}",
            String::from_utf8_lossy(&out.stdout),
            String::from_utf8_lossy(&out.stderr)
        );
    }

    /// The server's log file (pg_ctl's `-l`: the server must not inherit
    /// pg_ctl's output pipes, which `output()` reads to their end).
    fn log(&self) -> String {
        self.dir.join("server.log").to_string_lossy().into_owned()
    }

    /// The server's options, as for the shared cluster.
    fn options(&self) -> String {
        format!(
            "-p {} -k {} -c listen_addresses=127.0.0.1 -c fsync=off -c synchronous_commit=off \
             -c full_page_writes=off -c max_connections=100 -c shared_buffers=32MB",
            self.port,
            self.dir.display()
        )
    }

    /// Starts the (stopped) server and waits until it accepts connections.
    pub fn start_server(&self) {
        let (o, l) = (self.options(), self.log());
        self.pg_ctl(&["start", "-o", &o, "-l", &l]);
        assert!(
            accepts(self.port),
            "the cluster does not accept connections"
        );
    }

    /// `pg_ctl -m fast stop`: sessions are ended (57P01), the server exits.
    pub fn stop_server(&self) {
        self.pg_ctl(&["stop", "-m", "fast"]);
    }

    /// `pg_ctl -m fast restart`, returning once it accepts connections again.
    pub fn restart_server(&self) {
        let (o, l) = (self.options(), self.log());
        self.pg_ctl(&["restart", "-m", "fast", "-o", &o, "-l", &l]);
        let deadline = Instant::now() + Duration::from_secs(30);
        while !accepts(self.port) && Instant::now() < deadline {
            std::thread::sleep(Duration::from_millis(10));
        }
    }
}

impl Drop for OwnCluster {
    fn drop(&mut self) {
        if let Some(mut guard) = self.guard.take() {
            drop(guard.stdin.take());
            let _ = guard.wait();
        }
    }
}

/// `program` run in `dir`, as `user` when given.
fn command(program: &Path, user: Option<(u32, u32)>, dir: &Path) -> Command {
    use std::os::unix::process::CommandExt;
    let mut c = Command::new(program);
    c.current_dir(dir).env("LC_ALL", "C");
    if let Some((uid, gid)) = user {
        c.uid(uid).gid(gid);
    }
    c
}

/// Where `initdb` and `postgres` are: next to an `initdb` on PATH, else the
/// newest /usr/lib/postgresql/<version>/bin (Debian keeps them off PATH).
fn server_bin_dir() -> Result<PathBuf, String> {
    let has_both = |d: &Path| d.join("initdb").is_file() && d.join("postgres").is_file();
    let on_path = std::env::var_os("PATH")
        .map(|p| std::env::split_paths(&p).collect::<Vec<_>>())
        .unwrap_or_default();
    let found = on_path.iter().find_map(|d| {
        let initdb = d.join("initdb");
        let real = std::fs::canonicalize(&initdb).ok()?;
        let bin = real.parent()?.to_path_buf();
        has_both(&bin).then_some(bin)
    });
    if let Some(bin) = found {
        return Ok(bin);
    }
    let mut versions: Vec<(u32, PathBuf)> = std::fs::read_dir("/usr/lib/postgresql")
        .into_iter()
        .flatten()
        .flatten()
        .filter_map(|e| {
            let v = e.file_name().to_str()?.parse::<u32>().ok()?;
            let bin = e.path().join("bin");
            has_both(&bin).then_some((v, bin))
        })
        .collect();
    versions.sort();
    versions.pop().map(|(_, bin)| bin).ok_or_else(|| {
        "no initdb and postgres found (looked on PATH and in /usr/lib/postgresql/*/bin)".into()
    })
}

/// None when this process is unprivileged; as root, the uid and gid of
/// [`UNPRIVILEGED_USER`] (initdb refuses root).
fn run_as() -> Result<Option<(u32, u32)>, String> {
    // SAFETY: geteuid has no preconditions.
    if unsafe { libc::geteuid() } != 0 {
        return Ok(None);
    }
    let name = std::ffi::CString::new(UNPRIVILEGED_USER).expect("no NUL");
    // SAFETY: getpwnam takes a NUL-terminated name and returns null or a pointer
    // to a static record, read at once (the tests start one cluster per process).
    let pw = unsafe { libc::getpwnam(name.as_ptr()) };
    if pw.is_null() {
        return Err(format!(
            "running as root, initdb needs an unprivileged user and there is no `{UNPRIVILEGED_USER}` user"
        ));
    }
    // SAFETY: pw is non-null and points to a valid passwd record.
    let (uid, gid) = unsafe { ((*pw).pw_uid, (*pw).pw_gid) };
    Ok(Some((uid, gid)))
}

fn free_port() -> Result<u16, String> {
    std::net::TcpListener::bind("127.0.0.1:0")
        .and_then(|l| l.local_addr())
        .map(|a| a.port())
        .map_err(|e| format!("finding a free loopback port: {e}"))
}

/// Whether something accepts TCP connections on the loopback port and answers
/// as PostgreSQL does once it is ready (a startup packet gets a reply).
fn accepts(port: u16) -> bool {
    use std::io::Write;
    let Ok(mut s) = std::net::TcpStream::connect(("127.0.0.1", port)) else {
        return false;
    };
    let _ = s.set_read_timeout(Some(Duration::from_secs(2)));
    // StartupMessage, protocol 3.0, user=postgres database=postgres.
    let mut body = 196_608u32.to_be_bytes().to_vec();
    for kv in ["user", "postgres", "database", "postgres"] {
        body.extend_from_slice(kv.as_bytes());
        body.push(0);
    }
    body.push(0);
    let mut msg = ((body.len() + 4) as u32).to_be_bytes().to_vec();
    msg.extend_from_slice(&body);
    let mut reply = [0u8; 1];
    // 'R' (authentication OK under trust); 'E' while starting up.
    s.write_all(&msg).is_ok() && s.read_exact(&mut reply).is_ok() && reply[0] == b'R'
}
