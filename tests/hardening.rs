
/// Opens a connection with a 4 kB receive buffer, asks for `path` with `token`
/// and never reads: the server's buffers fill and the read stalls.
async fn stalled_read(s: &Server, path: &str, token: &str) -> tokio::net::TcpStream {
    use tokio::io::AsyncWriteExt;
    let addr: std::net::SocketAddr = s.base.trim_start_matches("http://").parse().unwrap();
    let socket = tokio::net::TcpSocket::new_v4().unwrap();
    socket.set_recv_buffer_size(4096).unwrap();
    let mut stream = socket.connect(addr).await.unwrap();
    let request = format!(
        "GET {path} HTTP/1.1\r\nHost: {addr}\r\nAuthorization: Bearer {token}\r\n\r\n"
    );
    stream.write_all(request.as_bytes()).await.unwrap();
    stream
}

/// `--max-result-reads 4`: one user (not an administrator) gets a quarter of
/// the slots. ann's stalled download holds her one slot (her next read: 429)
/// but not carl's; after the send deadline (30 s without the socket taking a
/// chunk) her slot is free again.
#[tokio::test]
async fn a_stalled_download_holds_only_its_users_slot_and_only_until_the_deadline() {
    let s = Server::start(&["--max-result-reads", "4"]);
    let ann_secret = create_token(&s, "ann", "submit");
    let ann = client_with_token(&ann_secret);
    let carl = client_with_token(&create_token(&s, "carl", "submit"));
    // 20,000 directions, 8 muscles at 6 alphas: a JSON result of tens of MB.
    let mut ids = vec![];
    for c in [&ann, &carl] {
        let model = post_model(c, &s, demo_model()).await;
        let job = post_job(
            c,
            &s,
            &json!({"kind": "vectormap", "model": model, "directions": {"fibonacci": 20000}}),
        )
        .await;
        let id = job["id"].as_str().unwrap().to_string();
        assert_eq!(wait_job(c, &s, &id, 300).await["status"], "succeeded");
        ids.push(id);
    }
    let path = format!("/v1/jobs/{}/result", ids[0]);
    let _stalled = stalled_read(&s, &path, &ann_secret).await;
    tokio::time::sleep(std::time::Duration::from_secs(2)).await;
    let t = std::time::Instant::now();
    let r = ann.get(s.url(&path)).send().await.unwrap();
    let p = problem(r, 429).await;
    assert!(p["detail"].as_str().unwrap().contains("\"ann\""), "{p}");
    let r = carl
        .get(s.url(&format!("/v1/jobs/{}/result?muscles=flexor", ids[1])))
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 200);
    r.bytes().await.unwrap();
    // The stalled read ends at its deadline and frees ann's slot.
    let freed = loop {
        let r = ann.get(s.url(&format!("{path}?muscles=flexor"))).send().await.unwrap();
        if r.status() == 200 {
            break t.elapsed().as_secs_f64();
        }
        assert_eq!(r.status(), 429);
        assert!(t.elapsed().as_secs() < 60, "ann's slot is still held");
        tokio::time::sleep(std::time::Duration::from_secs(1)).await;
    };
    println!("stalled read's slot freed after {freed:.1} s");
}
