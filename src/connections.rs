//! The HTTP listener: accepts connections and serves the API on each, with the
//! bounds a shared server needs against sockets that hold a descriptor and
//! send nothing useful.
//!
//! - **Header-read timeout.** A connection has `header_read` to deliver a
//!   request's head, counted from when it connects or its previous response
//!   ends; so one timeout bounds trickled headers and idle keep-alives alike.
//! - **A connection limit below the descriptor limit.** At the limit the
//!   connection quiet the longest with no request in progress is closed to
//!   admit the new one (its client reconnects, as after a keep-alive timeout);
//!   when every connection is busy the new one is closed at once. Either way
//!   accept never fails for want of descriptors, and `/healthz` answers during
//!   a flood of silent sockets.
//! - **Graceful shutdown.** When `shutdown` completes, accepting stops and each
//!   connection finishes the request it is serving, then closes.

use std::collections::HashMap;
use std::future::Future;
use std::io;
use std::pin::Pin;
use std::sync::atomic::{AtomicU64, AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};
use std::task::{Context, Poll};
use std::time::{Duration, Instant};

use axum::Router;
use axum::body::Body;
use hyper::body::Incoming;
use hyper_util::rt::{TokioIo, TokioTimer};
use tokio::io::{AsyncRead, AsyncWrite, ReadBuf};
use tokio::net::{TcpListener, TcpStream};
use tokio_util::sync::CancellationToken;
use tower::ServiceExt;

/// Descriptors kept free of connections for the database pool, SQLite's
/// files, logs and the process's own use.
pub const RESERVED_DESCRIPTORS: u64 = 128;

/// Most connections by default, whatever the descriptor limit.
pub const DEFAULT_MAX_CONNECTIONS: usize = 16_384;

/// The bounds of [`serve`].
#[derive(Debug, Clone, Copy)]
pub struct Limits {
    /// Time a connection has to send a request's head (from connecting, or
    /// from the end of its previous response).
    pub header_read: Duration,
    /// Most open connections.
    pub max_connections: usize,
}

/// Raises the soft descriptor limit to the hard one (as servers commonly do:
/// the soft default of 1,024 is a limit for interactive shells) and returns it.
pub fn raise_descriptor_limit() -> io::Result<u64> {
    let mut r = libc::rlimit {
        rlim_cur: 0,
        rlim_max: 0,
    };
    // SAFETY: getrlimit/setrlimit only read and write the struct passed.
    if unsafe { libc::getrlimit(libc::RLIMIT_NOFILE, &mut r) } != 0 {
        return Err(io::Error::last_os_error());
    }
    if r.rlim_cur < r.rlim_max {
        let raised = libc::rlimit {
            rlim_cur: r.rlim_max,
            rlim_max: r.rlim_max,
        };
        if unsafe { libc::setrlimit(libc::RLIMIT_NOFILE, &raised) } == 0 {
            r.rlim_cur = r.rlim_max;
        }
    }
    Ok(r.rlim_cur)
}

/// The connection limit for a descriptor limit: `requested`, or by default
/// the descriptors left after [`RESERVED_DESCRIPTORS`] (at most
/// [`DEFAULT_MAX_CONNECTIONS`]); an error when `requested` does not fit.
pub fn connection_limit(descriptors: u64, requested: Option<usize>) -> Result<usize, String> {
    let room = descriptors.saturating_sub(RESERVED_DESCRIPTORS);
    match requested {
        None if room == 0 => Err(format!(
            "the descriptor limit ({descriptors}) leaves no room for connections; raise it (ulimit -n)"
        )),
        None => Ok((room as usize).min(DEFAULT_MAX_CONNECTIONS)),
        Some(0) => Err("--max-connections: expected at least 1".into()),
        Some(n) if n as u64 > room => Err(format!(
            "--max-connections: {n} does not fit the descriptor limit {descriptors} \
             ({RESERVED_DESCRIPTORS} are kept for the database and files); \
             raise the limit (ulimit -n) or lower --max-connections"
        )),
        Some(n) => Ok(n),
    }
}

/// One open connection as the accept loop sees it.
struct Conn {
    /// Milliseconds since the listener started, at the last byte read or written.
    last_active: AtomicU64,
    /// Requests whose response head is not yet sent.
    in_flight: AtomicUsize,
    /// Cancelled to close the connection at once (evicted).
    close: CancellationToken,
}

impl Conn {
    fn touch(&self, epoch: Instant) {
        self.last_active
            .store(epoch.elapsed().as_millis() as u64, Ordering::Relaxed);
    }
}

/// The open connections, by id.
struct Registry {
    epoch: Instant,
    open: Mutex<HashMap<u64, Arc<Conn>>>,
    /// Notified when a connection closes, and when the last one does.
    removed: tokio::sync::Notify,
    empty: tokio::sync::Notify,
}

/// Longest wait for an evicted connection to close before a new one is served.
const CLOSE_WAIT: Duration = Duration::from_secs(1);

impl Registry {
    fn len(&self) -> usize {
        self.open.lock().expect("registry lock").len()
    }

    /// Closes the idle connection quiet the longest; false when all are busy.
    fn evict_idlest(&self) -> bool {
        let open = self.open.lock().expect("registry lock");
        let idlest = open
            .values()
            .filter(|c| c.in_flight.load(Ordering::Relaxed) == 0 && !c.close.is_cancelled())
            .min_by_key(|c| c.last_active.load(Ordering::Relaxed));
        match idlest {
            Some(c) => {
                c.close.cancel();
                true
            }
            None => false,
        }
    }

    /// Below `max` open connections by closing idle ones, waiting (at most
    /// [`CLOSE_WAIT`]) until they are gone, so descriptors never exceed `max`
    /// plus the one just accepted; false when every connection is busy.
    async fn make_room(&self, max: usize) -> bool {
        let deadline = tokio::time::Instant::now() + CLOSE_WAIT;
        loop {
            let removed = self.removed.notified();
            if self.len() < max {
                return true;
            }
            if !self.closing() && !self.evict_idlest() {
                return false;
            }
            if tokio::time::timeout_at(deadline, removed).await.is_err() {
                return false;
            }
        }
    }

    /// Whether an evicted connection has yet to close.
    fn closing(&self) -> bool {
        let open = self.open.lock().expect("registry lock");
        open.values().any(|c| c.close.is_cancelled())
    }

    fn remove(&self, id: u64) {
        let mut open = self.open.lock().expect("registry lock");
        open.remove(&id);
        self.removed.notify_waiters();
        if open.is_empty() {
            self.empty.notify_waiters();
        }
    }
}

/// Serves `app` on `listener` within `limits` until `shutdown` completes and
/// the open connections have finished their requests.
pub async fn serve(
    listener: TcpListener,
    app: Router,
    limits: Limits,
    shutdown: impl Future<Output = ()>,
) {
    let registry = Arc::new(Registry {
        epoch: Instant::now(),
        open: Mutex::new(HashMap::new()),
        removed: tokio::sync::Notify::new(),
        empty: tokio::sync::Notify::new(),
    });
    let draining = CancellationToken::new();
    let mut next_id = 0u64;
    tokio::pin!(shutdown);
    loop {
        let stream = tokio::select! {
            _ = &mut shutdown => break,
            accepted = listener.accept() => match accepted {
                Ok((stream, _)) => stream,
                Err(e) => {
                    // Out of descriptors or memory despite the limit (another
                    // part of the process holds them): wait, do not spin.
                    tracing::warn!(error = %e, "accepting a connection failed");
                    tokio::time::sleep(Duration::from_millis(50)).await;
                    continue;
                }
            },
        };
        if registry.len() >= limits.max_connections
            && !registry.make_room(limits.max_connections).await
        {
            tracing::warn!(
                max_connections = limits.max_connections,
                "every connection is serving a request: a new one was closed"
            );
            continue;
        }
        let _ = stream.set_nodelay(true);
        let conn = Arc::new(Conn {
            last_active: AtomicU64::new(0),
            in_flight: AtomicUsize::new(0),
            close: CancellationToken::new(),
        });
        conn.touch(registry.epoch);
        let id = next_id;
        next_id += 1;
        registry
            .open
            .lock()
            .expect("registry lock")
            .insert(id, conn.clone());
        let (registry, app, draining) = (registry.clone(), app.clone(), draining.clone());
        tokio::spawn(async move {
            serve_connection(stream, app, limits, &conn, registry.epoch, draining).await;
            registry.remove(id);
        });
    }
    drop(listener);
    draining.cancel();
    let empty = registry.empty.notified();
    if registry.len() > 0 {
        empty.await;
    }
}

/// Serves HTTP/1.1 on one connection until it closes, times out, is evicted,
/// or (when draining) has finished its request.
async fn serve_connection(
    stream: TcpStream,
    app: Router,
    limits: Limits,
    conn: &Arc<Conn>,
    epoch: Instant,
    draining: CancellationToken,
) {
    let tracked = Tracked {
        inner: stream,
        conn: conn.clone(),
        epoch,
    };
    let in_flight = conn.clone();
    let service = hyper::service::service_fn(move |req: hyper::Request<Incoming>| {
        let busy = Busy::new(&in_flight);
        let response = app.clone().oneshot(req.map(Body::new));
        async move {
            let r = response.await;
            drop(busy);
            r
        }
    });
    let mut builder = hyper::server::conn::http1::Builder::new();
    builder
        .timer(TokioTimer::new())
        .header_read_timeout(limits.header_read);
    let connection = builder.serve_connection(TokioIo::new(tracked), service);
    tokio::pin!(connection);
    tokio::select! {
        _ = connection.as_mut() => {}
        _ = conn.close.cancelled() => {}
        _ = draining.cancelled() => {
            connection.as_mut().graceful_shutdown();
            tokio::select! {
                _ = connection.as_mut() => {}
                _ = conn.close.cancelled() => {}
            }
        }
    }
}

/// Counts a request in flight on its connection for as long as it lives.
struct Busy(Arc<Conn>);

impl Busy {
    fn new(conn: &Arc<Conn>) -> Busy {
        conn.in_flight.fetch_add(1, Ordering::Relaxed);
        Busy(conn.clone())
    }
}

impl Drop for Busy {
    fn drop(&mut self) {
        self.0.in_flight.fetch_sub(1, Ordering::Relaxed);
    }
}

/// A socket that records when it last moved a byte.
struct Tracked {
    inner: TcpStream,
    conn: Arc<Conn>,
    epoch: Instant,
}

impl AsyncRead for Tracked {
    fn poll_read(
        mut self: Pin<&mut Self>,
        cx: &mut Context<'_>,
        buf: &mut ReadBuf<'_>,
    ) -> Poll<io::Result<()>> {
        let before = buf.filled().len();
        let r = Pin::new(&mut self.inner).poll_read(cx, buf);
        if matches!(r, Poll::Ready(Ok(()))) && buf.filled().len() > before {
            self.conn.touch(self.epoch);
        }
        r
    }
}

impl AsyncWrite for Tracked {
    fn poll_write(
        mut self: Pin<&mut Self>,
        cx: &mut Context<'_>,
        buf: &[u8],
    ) -> Poll<io::Result<usize>> {
        let r = Pin::new(&mut self.inner).poll_write(cx, buf);
        if matches!(r, Poll::Ready(Ok(n)) if n > 0) {
            self.conn.touch(self.epoch);
        }
        r
    }

    fn poll_write_vectored(
        mut self: Pin<&mut Self>,
        cx: &mut Context<'_>,
        bufs: &[io::IoSlice<'_>],
    ) -> Poll<io::Result<usize>> {
        let r = Pin::new(&mut self.inner).poll_write_vectored(cx, bufs);
        if matches!(r, Poll::Ready(Ok(n)) if n > 0) {
            self.conn.touch(self.epoch);
        }
        r
    }

    fn is_write_vectored(&self) -> bool {
        self.inner.is_write_vectored()
    }

    fn poll_flush(mut self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<io::Result<()>> {
        Pin::new(&mut self.inner).poll_flush(cx)
    }

    fn poll_shutdown(mut self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<io::Result<()>> {
        Pin::new(&mut self.inner).poll_shutdown(cx)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_default_limit_leaves_the_reserve_free() {
        assert_eq!(connection_limit(1024, None), Ok(896));
        assert_eq!(connection_limit(1 << 20, None), Ok(DEFAULT_MAX_CONNECTIONS));
        assert!(connection_limit(100, None).is_err());
        assert_eq!(connection_limit(1024, Some(500)), Ok(500));
        assert!(
            connection_limit(1024, Some(1000))
                .unwrap_err()
                .contains("--max-connections")
        );
        assert!(connection_limit(1024, Some(0)).is_err());
    }
}
