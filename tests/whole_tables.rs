//! The table forms of the kinds whose results are stored whole (polytope,
//! optimum, force Monte Carlo), over real HTTP: the CSV, the NPY and the NPZ
//! hold exactly the JSON result's numbers (CSV cells print shortest
//! round-trip decimals, so equality is exact), NPZ's `data.npy` is the NPY
//! answer and its `columns.npy` the CSV header; narrowing a table that has no
//! such selection is a 422 naming the query field.

use crate::common;

use common::*;
use serde_json::{Value, json};

/// An NPY file's header dict (as text) and its little-endian payload.
fn npy_parts(b: &[u8]) -> (String, &[u8]) {
    assert_eq!(&b[..8], b"\x93NUMPY\x01\x00", "NPY magic");
    let n = u16::from_le_bytes([b[8], b[9]]) as usize;
    (
        String::from_utf8(b[10..10 + n].to_vec()).unwrap(),
        &b[10 + n..],
    )
}

/// The stored members of a ZIP archive, read from their local headers: (name, bytes).
fn zip_members(z: &[u8]) -> Vec<(String, Vec<u8>)> {
    let mut out = vec![];
    let mut at = 0;
    while z[at..].starts_with(b"PK\x03\x04") {
        let u16_at = |k: usize| u16::from_le_bytes([z[at + k], z[at + k + 1]]) as usize;
        let size = u32::from_le_bytes(z[at + 18..at + 22].try_into().unwrap()) as usize;
        let (name_len, extra) = (u16_at(26), u16_at(28));
        let name = String::from_utf8(z[at + 30..at + 30 + name_len].to_vec()).unwrap();
        let data = at + 30 + name_len + extra;
        out.push((name, z[data..data + size].to_vec()));
        at = data + size;
    }
    out
}

/// Checks the three table forms of job `id` against `want` (column name, values).
async fn tables_equal(c: &reqwest::Client, s: &Server, id: &str, want: &[(String, Vec<f64>)]) {
    let get = |q: &str| {
        let url = s.url(&format!("/v1/jobs/{id}/result?{q}"));
        let (c, q) = (c.clone(), q.to_string());
        async move {
            let r = c.get(url).send().await.unwrap();
            assert_eq!(r.status(), 200, "{q}");
            r.bytes().await.unwrap().to_vec()
        }
    };
    let rows = want[0].1.len();
    let same = |a: f64, b: f64| a == b || (a.is_nan() && b.is_nan());
    let csv = String::from_utf8(get("format=csv").await).unwrap();
    let (header, cells) = parse_csv(&csv);
    let names: Vec<&str> = want.iter().map(|(n, _)| n.as_str()).collect();
    assert_eq!(header, names);
    assert_eq!(cells.len(), rows);
    for (r, row) in cells.iter().enumerate() {
        for (k, (name, col)) in want.iter().enumerate() {
            assert!(
                same(row[k], col[r]),
                "CSV {name} row {r}: {} vs {}",
                row[k],
                col[r]
            );
        }
    }
    let npy = get("format=npy").await;
    let (head, data) = npy_parts(&npy);
    assert!(head.contains("'descr': '<f8'"), "{head}");
    assert!(
        head.contains(&format!("'shape': ({rows}, {}),", want.len())),
        "{head}"
    );
    assert_eq!(data.len(), rows * want.len() * 8);
    for r in 0..rows {
        for (k, (name, col)) in want.iter().enumerate() {
            let at = 8 * (r * want.len() + k);
            let v = f64::from_le_bytes(data[at..at + 8].try_into().unwrap());
            assert!(same(v, col[r]), "NPY {name} row {r}: {v} vs {}", col[r]);
        }
    }
    let npz = zip_members(&get("format=npz").await);
    assert_eq!(npz.len(), 2);
    assert_eq!((npz[0].0.as_str(), &npz[0].1), ("data.npy", &npy));
    assert_eq!(npz[1].0, "columns.npy");
    let (head, body) = npy_parts(&npz[1].1);
    let width: usize = head
        .split("'<U")
        .nth(1)
        .and_then(|t| t.split('\'').next())
        .unwrap()
        .parse()
        .unwrap();
    let columns: Vec<String> = body
        .chunks(4 * width)
        .map(|ch| {
            ch.chunks(4)
                .map(|c| u32::from_le_bytes(c.try_into().unwrap()))
                .filter(|&u| u != 0)
                .map(|u| char::from_u32(u).unwrap())
                .collect()
        })
        .collect();
    assert_eq!(columns, header);
}

fn numbers(v: &Value) -> Vec<f64> {
    v.as_array()
        .unwrap_or_else(|| panic!("not an array: {v}"))
        .iter()
        .map(|x| x.as_f64().unwrap_or(f64::NAN))
        .collect()
}

fn rows_column(v: &Value, c: usize) -> Vec<f64> {
    v.as_array()
        .unwrap()
        .iter()
        .map(|r| r[c].as_f64().unwrap())
        .collect()
}

/// A 422 naming `field` for the query `q` on job `id`'s table.
async fn refused(c: &reqwest::Client, s: &Server, id: &str, q: &str, field: &str) {
    let r = c
        .get(s.url(&format!("/v1/jobs/{id}/result?format=csv&{q}")))
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 422, "{q}");
    let p: Value = r.json().await.unwrap();
    assert!(p.to_string().contains(field), "{q}: {p}");
}

#[tokio::test]
async fn polytope_optimum_and_force_monte_carlo_have_tables_of_their_json_numbers() {
    let s = Server::start(&[]);
    let c = client();
    let cat = post_model(&c, &s, model_bytes("cat-birdy.json")).await;
    let run = |body: Value| {
        let (c, s) = (c.clone(), &s);
        async move {
            let job = post_job(&c, s, &body).await;
            let id = job["id"].as_str().unwrap().to_string();
            let done = wait_job(&c, s, &id, 180).await;
            assert_eq!(done["status"], "succeeded", "{done}");
            let r = get_json(&c, s.url(&format!("/v1/jobs/{id}/result"))).await;
            (id, r)
        }
    };

    // Polytope: one row per vertex, fx, fy, fz in N.
    let (id, r) = run(json!({"kind": "polytope", "model": cat})).await;
    let v = &r["vertices"];
    let want: Vec<(String, Vec<f64>)> = ["fx", "fy", "fz"]
        .iter()
        .enumerate()
        .map(|(k, n)| (n.to_string(), rows_column(v, k)))
        .collect();
    assert!(want[0].1.len() >= 4, "{} vertices", want[0].1.len());
    tables_equal(&c, &s, &id, &want).await;
    refused(&c, &s, &id, "muscles=sol", "?muscles").await;

    // Optimum: one column per muscle; rows lower, activation, upper, position.
    let (id, r) =
        run(json!({"kind": "optimum", "model": cat, "direction": [-1, 0, 0], "alpha": 0.9})).await;
    let muscles: Vec<String> = serde_json::from_value(r["muscles"].clone()).unwrap();
    let rows: Vec<Vec<f64>> = ["lower", "activation", "upper", "position"]
        .iter()
        .map(|k| numbers(&r[*k]))
        .collect();
    let want: Vec<(String, Vec<f64>)> = (muscles.iter().enumerate())
        .map(|(j, m)| (m.clone(), rows.iter().map(|row| row[j]).collect()))
        .collect();
    tables_equal(&c, &s, &id, &want).await;
    // ?muscles= selects columns, in the order asked.
    let picked = format!("{},{}", muscles[3], muscles[0]);
    let narrowed = get_text(
        &c,
        s.url(&format!("/v1/jobs/{id}/result?format=csv&muscles={picked}")),
    )
    .await;
    let (header, cells) = parse_csv(&narrowed);
    assert_eq!(header, [muscles[3].clone(), muscles[0].clone()]);
    assert_eq!(cells[1], [rows[1][3], rows[1][0]]);
    refused(&c, &s, &id, "muscles=nope", "?muscles").await;
    refused(&c, &s, &id, "alphas=1", "?alphas").await;

    // Force Monte Carlo: one row per direction.
    let (id, r) = run(json!({"kind": "force_monte_carlo", "model": cat,
        "directions": {"fibonacci": 40}, "iterations": 12, "moment_arm_spread": 0.25}))
    .await;
    let mut want: Vec<(String, Vec<f64>)> = ["x", "y", "z"]
        .iter()
        .enumerate()
        .map(|(k, n)| (n.to_string(), rows_column(&r["directions"], k)))
        .collect();
    for k in [
        "lat_deg", "lon_deg", "nominal", "mean", "sd", "p05", "p95", "min", "max", "failures",
    ] {
        want.push((k.to_string(), numbers(&r[k])));
    }
    assert_eq!(want[0].1.len(), 40);
    tables_equal(&c, &s, &id, &want).await;
    refused(&c, &s, &id, "alphas=1", "?alphas").await;
}
