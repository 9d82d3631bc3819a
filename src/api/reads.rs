//! Reading stored results for responses (a job and its result are found by
//! `lookup::find_succeeded`): a limit on reads in flight (the server's, and a
//! quarter of them per user who is not an administrator, so one user's
//! downloads cannot take every slot), a deadline on each chunk the socket
//! takes (`SEND_DEADLINE`: a client that stops reading loses its slot), one copy of
//! a stored result shared by its concurrent readers (and the recently read ones
//! kept, up to `KEPT_BYTES`, so a dashboard's narrowed reads skip the
//! database), and bodies streamed to the socket as they are rendered.
//!
//! Memory per read in flight: at most `result::table::BLOCK_VALUES` decoded values
//! (8 MiB) plus `CHUNK_BYTES` x (`CHUNKS_IN_FLIGHT` + 1) of rendered bytes
//! (1.25 MiB) and one JSON fragment being memoised
//! (`result::json::MEMO_FRAGMENT_BYTES`, 4 MiB), whatever the result's size; a
//! compressed stored result is held once however many read it at a time, with
//! at most `codec::MEMO_BYTES` (16 MiB) of its memoised fragments, counted in
//! `KEPT_BYTES`.

use std::collections::{HashMap, VecDeque};
use std::io::{self, Write};
use std::pin::Pin;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex, Weak};
use std::task::{Context, Poll};
use std::time::Duration;

use axum::body::{Body, Bytes, HttpBody};
use http_body::Frame;
use tokio::sync::{OwnedSemaphorePermit, Semaphore, mpsc};

use super::error::ApiError;
use crate::access::{Principal, Role};
use crate::result::codec::StoredResult;
use crate::result::error::RenderError;

/// Rendered bytes sent to the socket at a time.
pub(crate) const CHUNK_BYTES: usize = 256 * 1024;
/// Chunks rendered ahead of the socket.
pub(crate) const CHUNKS_IN_FLIGHT: usize = 4;
/// Seconds a client is asked to wait when every read slot is taken.
const RETRY_AFTER_S: u64 = 1;
/// Longest wait for the socket to take one chunk ([`CHUNK_BYTES`]): a read
/// slower than 256 KiB in 30 s (8.7 kB/s) is ended and its slot freed.
pub(crate) const SEND_DEADLINE: Duration = Duration::from_secs(30);
/// Compressed bytes of recently read results kept open after their reads end.
pub(crate) const KEPT_BYTES: usize = 64 << 20;

/// Result reads in flight and the stored results they share.
pub struct Reads {
    slots: Arc<Semaphore>,
    max: usize,
    /// Slots of each user who is not an administrator, by user.
    users: Mutex<HashMap<String, Arc<Semaphore>>>,
    per_user: usize,
    open: Mutex<Open>,
    /// Held while a result is fetched, so concurrent first reads fetch it once.
    fetching: tokio::sync::Mutex<()>,
}

#[derive(Default)]
struct Open {
    /// Every result a reader holds, by job id.
    shared: HashMap<String, Weak<StoredResult>>,
    /// The most recently opened results, newest last, at most [`KEPT_BYTES`].
    kept: VecDeque<Arc<StoredResult>>,
}

impl Reads {
    /// At most `max` result and figure reads at a time, and a quarter of them
    /// (at least one) per user who is not an administrator.
    pub fn new(max: usize) -> Self {
        Reads {
            slots: Arc::new(Semaphore::new(max)),
            max,
            users: Mutex::new(HashMap::new()),
            per_user: (max / 4).max(1),
            open: Mutex::new(Open::default()),
            fetching: tokio::sync::Mutex::new(()),
        }
    }

    /// A read slot for `caller`, or 429 with Retry-After when the caller's
    /// (not for administrators) or all `max` are taken.
    pub fn slot(&self, caller: &Principal) -> Result<Slot, ApiError> {
        let user = if caller.role == Role::Admin {
            None
        } else {
            let mine = {
                let mut users = self.users.lock().expect("reads lock");
                users.retain(|_, s| s.available_permits() < self.per_user);
                users
                    .entry(caller.user.clone())
                    .or_insert_with(|| Arc::new(Semaphore::new(self.per_user)))
                    .clone()
            };
            Some(mine.try_acquire_owned().map_err(|_| {
                ApiError::TooManyRequests(
                    format!(
                        "user {:?} has {} result reads in flight, the most one user is served at once; try again when one ends",
                        caller.user, self.per_user
                    ),
                    RETRY_AFTER_S,
                    vec![],
                )
            })?)
        };
        let all = self.slots.clone().try_acquire_owned().map_err(|_| {
            ApiError::TooManyRequests(
                format!(
                    "{} result reads are in flight, the most this server serves at once; try again shortly",
                    self.max
                ),
                RETRY_AFTER_S,
                vec![],
            )
        })?;
        Ok(Slot {
            _all: all,
            _user: user,
        })
    }

    /// The result of job `id`: the copy readers hold open already, or the bytes
    /// `fetch` reads, opened (one fetch at a time, so concurrent first reads of
    /// a result share one copy).
    pub async fn get(
        &self,
        id: &str,
        fetch: impl Future<Output = Result<Vec<u8>, ApiError>>,
    ) -> Result<Arc<StoredResult>, ApiError> {
        if let Some(r) = self.shared(id) {
            return Ok(r);
        }
        let _turn = self.fetching.lock().await;
        if let Some(r) = self.shared(id) {
            return Ok(r);
        }
        self.open(id, fetch.await?)
    }

    fn shared(&self, id: &str) -> Option<Arc<StoredResult>> {
        let mut open = self.open.lock().expect("reads lock");
        open.shared.retain(|_, w| w.strong_count() > 0);
        open.shared.get(id).and_then(Weak::upgrade)
    }

    /// Opens stored bytes of job `id`, shared with later concurrent readers.
    fn open(&self, id: &str, bytes: Vec<u8>) -> Result<Arc<StoredResult>, ApiError> {
        let r = Arc::new(StoredResult::open(bytes).map_err(|e| ApiError::Internal(e.to_string()))?);
        let mut open = self.open.lock().expect("reads lock");
        open.shared.insert(id.to_string(), Arc::downgrade(&r));
        open.kept.push_back(r.clone());
        let mut kept: usize = open.kept.iter().map(|k| k.stored_bytes()).sum();
        while kept > KEPT_BYTES {
            let Some(old) = open.kept.pop_front() else {
                break;
            };
            kept -= old.stored_bytes();
        }
        Ok(r)
    }
}

/// A read's slots: the server's and, for a user who is not an administrator,
/// the user's; both are freed when it is dropped.
pub struct Slot {
    _all: OwnedSemaphorePermit,
    _user: Option<OwnedSemaphorePermit>,
}

/// Bytes written to it are sent as chunks of [`CHUNK_BYTES`] to a response body.
struct ChunkWriter {
    buf: Vec<u8>,
    tx: mpsc::Sender<Result<Bytes, RenderError>>,
    runtime: tokio::runtime::Handle,
    /// Set when the socket took no chunk within [`SEND_DEADLINE`].
    stalled: Arc<AtomicBool>,
}

impl ChunkWriter {
    fn send(&mut self) -> io::Result<()> {
        if self.buf.is_empty() {
            return Ok(());
        }
        let chunk = std::mem::replace(&mut self.buf, Vec::with_capacity(CHUNK_BYTES));
        let sent = self.runtime.block_on(tokio::time::timeout(
            SEND_DEADLINE,
            self.tx.send(Ok(Bytes::from(chunk))),
        ));
        match sent {
            Ok(Ok(())) => Ok(()),
            Ok(Err(_)) => Err(io::Error::new(
                io::ErrorKind::BrokenPipe,
                "the client went away",
            )),
            Err(_) => {
                self.stalled.store(true, Ordering::Relaxed);
                Err(io::Error::new(
                    io::ErrorKind::TimedOut,
                    "the client read no chunk within the send deadline",
                ))
            }
        }
    }
}

impl Write for ChunkWriter {
    fn write(&mut self, data: &[u8]) -> io::Result<usize> {
        self.buf.extend_from_slice(data);
        if self.buf.len() >= CHUNK_BYTES {
            self.send()?;
        }
        Ok(data.len())
    }

    fn flush(&mut self) -> io::Result<()> {
        self.send()
    }
}

/// A response body rendered by `render` on a blocking thread while the socket
/// takes it, at most `CHUNKS_IN_FLIGHT` chunks ahead. An error before the
/// first chunk is returned as the error response (invalid narrowing is found
/// before anything is written); one after it aborts the body. `slot` is held
/// until the body is rendered, the client goes away or it stalls (no chunk
/// taken within `SEND_DEADLINE`: the body then ends in an error, so the
/// response is cut, never seen as complete).
pub async fn stream<F>(slot: Slot, render: F) -> Result<Body, ApiError>
where
    F: FnOnce(&mut dyn Write) -> Result<(), RenderError> + Send + 'static,
{
    let (tx, mut rx) = mpsc::channel(CHUNKS_IN_FLIGHT);
    let stalled = Arc::new(AtomicBool::new(false));
    let runtime = tokio::runtime::Handle::current();
    let flag = stalled.clone();
    tokio::task::spawn_blocking(move || {
        let _slot = slot;
        let mut w = ChunkWriter {
            buf: Vec::with_capacity(CHUNK_BYTES),
            tx: tx.clone(),
            runtime,
            stalled: flag,
        };
        let outcome = render(&mut w).and_then(|()| Ok(w.flush()?));
        if let Err(e) = outcome {
            // Never waits: a stalled client's channel is full, and its body
            // ends in an error through `stalled` instead.
            let _ = tx.try_send(Err(e));
        }
    });
    let first = match rx.recv().await {
        None => Bytes::new(),
        Some(Ok(bytes)) => bytes,
        Some(Err(e)) => return Err(e.into()),
    };
    Ok(Body::new(Chunks {
        first: Some(first),
        rx,
        stalled,
    }))
}

/// The body of [`stream`]: the first chunk, then the rest as rendered.
struct Chunks {
    first: Option<Bytes>,
    rx: mpsc::Receiver<Result<Bytes, RenderError>>,
    stalled: Arc<AtomicBool>,
}

impl HttpBody for Chunks {
    type Data = Bytes;
    type Error = io::Error;

    fn poll_frame(
        mut self: Pin<&mut Self>,
        cx: &mut Context<'_>,
    ) -> Poll<Option<Result<Frame<Bytes>, io::Error>>> {
        if self.stalled.load(Ordering::Relaxed) {
            return Poll::Ready(Some(Err(io::Error::new(
                io::ErrorKind::TimedOut,
                "the client read too slowly",
            ))));
        }
        if let Some(first) = self.first.take() {
            return Poll::Ready(Some(Ok(Frame::data(first))));
        }
        self.rx.poll_recv(cx).map(|item| {
            item.map(|r| {
                r.map(Frame::data)
                    .map_err(|e| io::Error::other(e.to_string()))
            })
        })
    }
}
