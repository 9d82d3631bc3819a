//! Results over real HTTP on both backends: provenance on every result kind, the
//! NPZ table with its column names in the body (read back by Python's zipfile, an
//! independent ZIP reader), and the statuses of a vectormap under activation floors.

use crate::common;

use common::*;
use serde_json::{Value, json};

async fn succeeded(c: &reqwest::Client, s: &Server, body: Value) -> (String, Value) {
    let job = post_job(c, s, &body).await;
    let id = job["id"].as_str().unwrap().to_string();
    let done = wait_job(c, s, &id, 120).await;
    assert_eq!(done["status"], "succeeded", "{done}");
    let r = get_json(c, s.url(&format!("/v1/jobs/{id}/result"))).await;
    (id, r)
}

/// Every kind's result carries provenance naming its job, kind, canonical
/// parameters, versions and timings, and the solver for the kinds that solve LPs.
async fn every_result_kind_has_provenance(backend: Backend) {
    let s = Server::on(backend, &[]);
    let c = client();
    let cat = post_model(&c, &s, model_bytes("cat-birdy.json")).await;
    let nikey = post_model(&c, &s, model_bytes("cat-nikey.json")).await;
    let arm = post_model(&c, &s, model_bytes("human-arm-17.json")).await;
    let r = c
        .post(s.url("/v1/motions"))
        .header("content-type", "application/json")
        .body(model_bytes("disc-throw.json"))
        .send()
        .await
        .unwrap();
    assert!(r.status().is_success());
    let motion = r.json::<Value>().await.unwrap()["id"]
        .as_str()
        .unwrap()
        .to_string();
    let dirs = json!({"fibonacci": 8});
    let jobs = [
        (
            json!({"kind": "vectormap", "model": cat, "directions": dirs, "alphas": [1]}),
            true,
        ),
        (
            json!({"kind": "vectormap_stats", "models": [cat, nikey], "directions": dirs}),
            true,
        ),
        (json!({"kind": "polytope", "model": cat}), true),
        (
            json!({"kind": "force_monte_carlo", "model": cat, "directions": dirs, "iterations": 5,
                   "moment_arm_spread": 0.1, "seed": 1}),
            true,
        ),
        (
            json!({"kind": "optimum", "model": cat, "direction": [-1, 0, 0], "alpha": 0.9}),
            true,
        ),
        (
            json!({"kind": "fiber_velocity", "model": arm, "motion": motion,
                   "monte_carlo": {"iterations": 50, "moment_arm_spread": 0.1, "seed": 1}}),
            false,
        ),
    ];
    for (body, solves_lps) in jobs {
        let kind = body["kind"].as_str().unwrap().to_string();
        let (id, r) = succeeded(&c, &s, body).await;
        let p = &r["provenance"];
        assert_eq!(p["job"], json!(id), "{kind}: {p}");
        assert_eq!(p["kind"], json!(kind), "{kind}: {p}");
        assert_eq!(p["params"]["kind"], json!(kind), "{kind}: {p}");
        assert!(
            p["service_version"].is_string() && p["engine_revision"].is_u64(),
            "{kind}: {p}"
        );
        assert!(
            p["timings"]["compute_s"].as_f64().unwrap() >= 0.0,
            "{kind}: {p}"
        );
        assert_eq!(p["solver"]["name"].is_string(), solves_lps, "{kind}: {p}");
    }
}

/// 101 alphas on all 31 muscles: 6,268 columns, whose names once filled a 100 kB
/// header. Now the headers stay small; `format=npz` holds `data.npy` (the NPY
/// table, byte for byte) and `columns.npy` (the CSV header's names), as Python's
/// zipfile (CRC-checked) and a plain NPY header parse read them.
async fn npz_carries_column_names_in_the_body(backend: Backend) {
    let s = Server::on(backend, &[]);
    let c = client();
    let cat = post_model(&c, &s, model_bytes("cat-birdy.json")).await;
    let alphas: Vec<f64> = (0..=100).map(|i| 0.5 + 0.005 * i as f64).collect();
    let (id, _) = succeeded(
        &c,
        &s,
        json!({"kind": "vectormap", "model": cat, "directions": {"fibonacci": 6}, "alphas": alphas}),
    )
    .await;
    let get = |format: &str| {
        c.get(s.url(&format!("/v1/jobs/{id}/result?format={format}")))
            .send()
    };
    let csv = get("csv").await.unwrap().text().await.unwrap();
    let names: Vec<&str> = csv.lines().next().unwrap().split(',').collect();
    assert_eq!(names.len(), 6 + 2 * 101 * 31);
    let npy = get("npy").await.unwrap().bytes().await.unwrap();
    let r = get("npz").await.unwrap();
    assert_eq!(r.headers()["content-type"], "application/zip");
    let header_bytes: usize = r
        .headers()
        .iter()
        .map(|(k, v)| k.as_str().len() + v.len())
        .sum();
    assert!(header_bytes < 1024, "{header_bytes} bytes of headers");
    let npz = r.bytes().await.unwrap();

    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("result.npz");
    std::fs::write(&path, &npz).unwrap();
    let script = r#"
import ast, json, sys, zipfile
z = zipfile.ZipFile(sys.argv[1])
out = {"names": z.namelist(), "bad": z.testzip()}
def npy(b):
    n = int.from_bytes(b[8:10], "little")
    return ast.literal_eval(b[10:10 + n].decode("latin1")), b[10 + n:]
head, body = npy(z.read("columns.npy"))
width = int(head["descr"][2:])
out["descr"], out["shape"] = head["descr"], list(head["shape"])
out["columns"] = [body[i:i + 4 * width].decode("utf-32-le").rstrip("\0") for i in range(0, len(body), 4 * width)]
out["data_hex_len"] = len(z.read("data.npy"))
sys.stdout.write(json.dumps(out))
"#;
    let out = std::process::Command::new("python3")
        .arg("-c")
        .arg(script)
        .arg(&path)
        .output()
        .expect("python3 (the test reads the NPZ with Python's zipfile)");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["names"], json!(["data.npy", "columns.npy"]));
    assert_eq!(v["bad"], Value::Null, "a CRC mismatch in {}", v["bad"]);
    assert_eq!(v["shape"], json!([names.len()]));
    assert_eq!(v["columns"], json!(names));
    assert_eq!(v["data_hex_len"], json!(npy.len()));
    // data.npy is the NPY answer itself: its bytes sit in the archive after the
    // 30-byte local header and the 8-byte member name.
    assert_eq!(&npz[38..38 + npy.len()], &npy[..]);
}

/// Floors that make zero force impossible (cat-nikey's vl, vm, vi and rf fixed at
/// full activation): the result reports `min_force` beside `max_force`, a
/// direction is `infeasible` only with neither, an alpha is `infeasible` exactly
/// when alpha max_force < min_force (its bounds null), and nothing is `failed`.
async fn floor_statuses_over_http(backend: Backend) {
    let s = Server::on(backend, &[]);
    let c = client();
    let nikey = post_model(&c, &s, model_bytes("cat-nikey.json")).await;
    let floors = json!({"vl": [1, 1], "vm": [1, 1], "vi": [1, 1], "rf": [1, 1]});
    let (_, r) = succeeded(
        &c,
        &s,
        json!({"kind": "vectormap", "model": nikey, "directions": {"fibonacci": 2000},
               "alphas": [0.5, 0.75, 1.0], "muscles": ["sol"], "activation_limits": floors}),
    )
    .await;
    let status = r["status"].as_array().unwrap();
    let (mut ok, mut infeasible_alphas) = (0, 0);
    for (k, st) in status.iter().enumerate() {
        let (c_max, c_min) = (r["max_force"][k].as_f64(), r["min_force"][k].as_f64());
        match st.as_str().unwrap() {
            "infeasible" => assert!(c_max.is_none() && c_min.is_none(), "dir {k}"),
            "ok" => {
                ok += 1;
                let (c_max, c_min) = (c_max.unwrap(), c_min.unwrap());
                assert!(c_min > 0.0 && c_min <= c_max, "dir {k}: {c_min} {c_max}");
                for (ai, alpha) in [0.5, 0.75, 1.0].into_iter().enumerate() {
                    let st = r["alpha_status"][ai][k].as_str().unwrap();
                    let lower = &r["bounds"]["sol"]["lower"][ai][k];
                    if alpha * c_max < c_min {
                        assert_eq!(st, "infeasible", "dir {k} alpha {alpha}");
                        assert!(lower.is_null());
                        infeasible_alphas += 1;
                    } else {
                        assert_eq!(st, "ok", "dir {k} alpha {alpha}");
                        assert!(lower.is_f64());
                    }
                }
            }
            other => panic!("dir {k}: {other}"),
        }
    }
    assert!(
        ok > 0 && infeasible_alphas > 0,
        "{ok} ok, {infeasible_alphas} infeasible alphas"
    );
}

on_both_backends!(
    every_result_kind_has_provenance,
    npz_carries_column_names_in_the_body,
    floor_statuses_over_http,
);

/// `phase` follows the job: queued, solving, then merging (split sweeps) and
/// storing, in that order, and `done` exactly when it has finished; a sweep
/// split into chunks (more LPs than `--chunk-lps`) merges before it stores.
#[tokio::test]
async fn phase_goes_from_queued_through_storing_to_done() {
    // Chunks of 2,048 directions of one muscle at one alpha (3 LPs each).
    let s = Server::start(&["--chunk-lps", "6144"]);
    let c = client();
    let cat = post_model(&c, &s, model_bytes("cat-birdy.json")).await;
    let job = post_job(
        &c,
        &s,
        &json!({"kind": "vectormap", "model": cat, "directions": {"fibonacci": 30_000},
                "alphas": [1], "muscles": ["sol"]}),
    )
    .await;
    let order = ["queued", "solving", "merging", "storing", "done"];
    let mut seen = vec![order.iter().position(|p| *p == job["phase"]).unwrap()];
    let id = job["id"].as_str().unwrap();
    let t = std::time::Instant::now();
    loop {
        let v = get_json(&c, s.url(&format!("/v1/jobs/{id}"))).await;
        let phase = v["phase"].as_str().unwrap();
        let k = order
            .iter()
            .position(|p| *p == phase)
            .unwrap_or_else(|| panic!("{v}"));
        assert!(k >= *seen.last().unwrap(), "{phase} after {:?}", seen);
        assert_eq!(phase == "done", v["status"] == "succeeded", "{v}");
        seen.push(k);
        if phase == "done" {
            break;
        }
        assert!(t.elapsed().as_secs() < 300, "the job never finished");
        tokio::time::sleep(std::time::Duration::from_millis(1)).await;
    }
}
