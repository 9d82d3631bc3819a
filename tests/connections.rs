//! The listener's bounds (src/connections.rs) against a real server: sockets
//! that never finish their headers, idle keep-alives, and a flood of them
//! beyond the process's descriptor limit while `/healthz` must answer.

use crate::common;

use std::time::{Duration, Instant};

use common::*;
use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio::net::TcpStream;

fn addr(s: &Server) -> String {
    s.base.trim_start_matches("http://").to_string()
}

/// Seconds until the server closes `socket` (reads until EOF or reset); None
/// when it is still open after `limit`.
async fn closed_after(mut socket: TcpStream, start: Instant, limit: Duration) -> Option<f64> {
    let mut buf = [0u8; 4096];
    let deadline = start + limit;
    loop {
        match tokio::time::timeout_at(deadline.into(), socket.read(&mut buf)).await {
            Err(_) => return None,
            Ok(Ok(0)) | Ok(Err(_)) => return Some(start.elapsed().as_secs_f64()),
            Ok(Ok(_)) => continue,
        }
    }
}

const HEAD_START: &[u8] = b"GET /healthz HTTP/1.1\r\nHost: localhost\r\n";

#[tokio::test]
async fn unfinished_headers_silent_sockets_and_idle_keep_alives_are_closed_in_time() {
    let s = Server::start(&["--header-read-timeout-s", "1"]);
    let start = Instant::now();
    let silent = TcpStream::connect(addr(&s)).await.unwrap();
    let mut partial = TcpStream::connect(addr(&s)).await.unwrap();
    partial.write_all(HEAD_START).await.unwrap();
    let mut trickled = TcpStream::connect(addr(&s)).await.unwrap();
    let mut idle = TcpStream::connect(addr(&s)).await.unwrap();
    idle.write_all(b"GET /healthz HTTP/1.1\r\nHost: localhost\r\n\r\n")
        .await
        .unwrap();
    let mut head = [0u8; 12];
    idle.read_exact(&mut head).await.unwrap();
    assert_eq!(&head, b"HTTP/1.1 200", "a complete request is answered");

    // One header line every 300 ms: each byte arrives well within any
    // per-read timeout, but the head is never complete.
    let trickle = tokio::spawn(async move {
        for i in 0..20 {
            if trickled
                .write_all(format!("X-Slow-{i}: y\r\n").as_bytes())
                .await
                .is_err()
            {
                return Some(start.elapsed().as_secs_f64());
            }
            tokio::time::sleep(Duration::from_millis(300)).await;
        }
        None
    });
    let limit = Duration::from_secs(5);
    let (silent, partial, idle) = tokio::join!(
        closed_after(silent, start, limit),
        closed_after(partial, start, limit),
        closed_after(idle, start, limit),
    );
    for (what, t) in [
        ("silent", silent),
        ("partial head", partial),
        ("idle keep-alive", idle),
    ] {
        let t = t.unwrap_or_else(|| panic!("a {what} connection was still open after 5 s"));
        assert!(
            (0.9..3.0).contains(&t),
            "a {what} connection closed after {t:.2} s (timeout 1 s)"
        );
    }
    let trickled = trickle.await.unwrap();
    let t = trickled.expect("a trickled head was still accepted after 6 s");
    assert!(t < 3.5, "a trickled head was closed only after {t:.2} s");
}

#[tokio::test]
async fn healthz_answers_during_a_flood_beyond_the_descriptor_limit() {
    // 256 descriptors: the server keeps 128 of them free, so it admits 128
    // connections; 600 sockets that never finish their headers arrive first.
    let s = Server::start_with_descriptor_limit(256, &[]);
    let log = s.log.lock().unwrap().clone();
    assert!(
        log.contains("max_connections=128"),
        "the limit follows the descriptor limit: {log}"
    );
    let mut flood = Vec::new();
    for _ in 0..600 {
        let mut socket = TcpStream::connect(addr(&s)).await.unwrap();
        let _ = socket.write_all(HEAD_START).await;
        flood.push(socket);
    }
    let c = client();
    let mut worst = 0f64;
    for _ in 0..20 {
        let t = Instant::now();
        let r = tokio::time::timeout(Duration::from_secs(5), c.get(s.url("/healthz")).send())
            .await
            .expect("/healthz answered within 5 s")
            .expect("/healthz reached");
        assert_eq!(r.status(), 200);
        worst = worst.max(t.elapsed().as_secs_f64());
        // More of the flood, between the probes.
        for _ in 0..20 {
            if let Ok(mut socket) = TcpStream::connect(addr(&s)).await {
                let _ = socket.write_all(HEAD_START).await;
                flood.push(socket);
            }
        }
    }
    eprintln!(
        "/healthz during a flood of {} silent sockets: worst {worst:.3} s",
        flood.len()
    );
    let open = std::fs::read_dir(format!("/proc/{}/fd", s.pid()))
        .unwrap()
        .count();
    assert!(open <= 256, "{open} descriptors open");
    let log = s.log.lock().unwrap().clone();
    assert!(
        !log.contains("Too many open files"),
        "accept ran out of descriptors: {log}"
    );
    // The server still does real work after the flood.
    post_model(&c, &s, demo_model()).await;
}

#[test]
fn a_connection_limit_beyond_the_descriptor_limit_is_refused_at_start() {
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_musclefeas"))
        .args([
            "serve",
            "--listen",
            "127.0.0.1:0",
            "--max-connections",
            "100000000",
        ])
        .args(["--database", "/nonexistent/never-opened.db"])
        .output()
        .unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("--max-connections") && err.contains("descriptor limit"),
        "{err}"
    );
}
