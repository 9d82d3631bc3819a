//! The fibre-velocity result as a table (CSV and NPY, one row per interval),
//! over real HTTP on both backends, with the README's example files: the demo
//! leg and its synthetic kick posted as an OpenSim `.mot`. Every cell is checked
//! against the JSON result, and the nominal columns against a hand computation
//! from the raw files.

use crate::common;

use common::*;
use serde_json::{Value, json};

fn example(name: &str) -> Vec<u8> {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("examples")
        .join(name);
    std::fs::read(&path).unwrap_or_else(|e| panic!("reading {}: {e}", path.display()))
}

/// vbar_jk = -sum_i r_ij (theta_i,k+1 - theta_i,k) (pi / 180) / (dt_k l_o,j), from
/// the model JSON and the `.mot` text read here line by line (time, then the dofs).
fn hand_nominal(model: &Value, mot: &str) -> Vec<Vec<f64>> {
    let lines: Vec<&str> = mot.lines().collect();
    let end = lines.iter().position(|l| l.trim() == "endheader").unwrap();
    let labels: Vec<&str> = lines[end + 1].split('\t').collect();
    let rows: Vec<Vec<f64>> = lines[end + 2..]
        .iter()
        .filter(|l| !l.trim().is_empty())
        .map(|l| l.split('\t').map(|x| x.parse().unwrap()).collect())
        .collect();
    let dofs: Vec<&str> = model["dofs"]
        .as_array()
        .unwrap()
        .iter()
        .map(|d| d.as_str().unwrap())
        .collect();
    let muscles = model["muscles"].as_array().unwrap();
    let r = &model["moment_arms"];
    muscles
        .iter()
        .enumerate()
        .map(|(j, m)| {
            let lo = m["optimal_fiber_length"].as_f64().unwrap();
            (0..rows.len() - 1)
                .map(|k| {
                    let dt = rows[k + 1][0] - rows[k][0];
                    let dl: f64 = (dofs.iter().enumerate())
                        .map(|(i, d)| {
                            let c = labels.iter().position(|l| l == d).unwrap();
                            let dtheta = (rows[k + 1][c] - rows[k][c]).to_radians();
                            -r[i][j].as_f64().unwrap() * dtheta
                        })
                        .sum();
                    dl / dt / lo
                })
                .collect()
        })
        .collect()
}

fn floats(v: &Value) -> Vec<f64> {
    v.as_array()
        .unwrap_or_else(|| panic!("not an array: {v}"))
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect()
}

async fn fiber_velocity_has_a_table_form(backend: Backend) {
    let s = Server::on(backend, &["--threads", "1"]);
    let c = client();
    let model_id = post_model(&c, &s, example("demo-leg.json")).await;
    let r = c
        .post(s.url("/v1/motions"))
        .header("content-type", "text/plain")
        .body(example("demo-kick.mot"))
        .send()
        .await
        .unwrap();
    let status = r.status();
    let motion: Value = r.json().await.unwrap();
    assert_eq!(status, 201, "{motion}");
    let job = post_job(
        &c,
        &s,
        &json!({"kind": "fiber_velocity", "model": model_id, "motion": motion["id"],
                "threshold": 5,
                "monte_carlo": {"iterations": 2000, "moment_arm_spread": 0.25, "seed": 1}}),
    )
    .await;
    let id = job["id"].as_str().unwrap();
    let done = wait_job(&c, &s, id, 120).await;
    assert_eq!(done["status"], "succeeded", "{done}");
    // Progress counts the Monte Carlo iterations, once each.
    assert_eq!(
        done["progress"],
        json!({"done": 2000, "total": 2000}),
        "{done}"
    );
    let full = get_json(&c, s.url(&format!("/v1/jobs/{id}/result"))).await;
    let muscles: Vec<String> = full["muscles"]
        .as_array()
        .unwrap()
        .iter()
        .map(|m| m.as_str().unwrap().to_string())
        .collect();
    let time = floats(&full["time_s"]);
    assert_eq!(time.len(), 50, "51 postures, 50 intervals");

    let get_text = |query: &str| {
        let url = s.url(&format!("/v1/jobs/{id}/result?{query}"));
        let c = c.clone();
        async move {
            let r = c.get(url).send().await.unwrap();
            assert_eq!(r.status(), 200);
            let ct = r.headers()["content-type"].to_str().unwrap().to_string();
            (ct, r.bytes().await.unwrap().to_vec())
        }
    };
    let (ct, body) = get_text("format=csv").await;
    assert!(ct.starts_with("text/csv"), "{ct}");
    let (header, rows) = parse_csv(std::str::from_utf8(&body).unwrap());
    let stats = [
        "min",
        "max",
        "mean",
        "p05",
        "p95",
        "percentile_error_bound",
        "analytic_min",
        "analytic_max",
    ];
    let mut expected = vec!["interval".to_string(), "time_s".to_string()];
    expected.extend(muscles.iter().map(|m| format!("nominal_{m}")));
    for m in &muscles {
        expected.extend(stats.iter().map(|st| format!("mc_{st}_{m}")));
    }
    assert_eq!(header, expected);
    assert_eq!(rows.len(), time.len());

    // Every cell is the JSON result's value (both print shortest round-trip decimals).
    let column = |name: &str| -> Vec<f64> {
        let c = header.iter().position(|h| h == name).unwrap();
        rows.iter().map(|r| r[c]).collect()
    };
    assert_eq!(
        column("interval"),
        (0..50).map(f64::from).collect::<Vec<_>>()
    );
    assert_eq!(column("time_s"), time);
    for m in &muscles {
        assert_eq!(column(&format!("nominal_{m}")), floats(&full["nominal"][m]));
        for st in stats {
            assert_eq!(
                column(&format!("mc_{st}_{m}")),
                floats(&full["monte_carlo"][m][st]),
                "{m} {st}"
            );
        }
    }

    // The nominal columns against the hand computation from the raw files
    // (relative 1e-12: the same sums in another order).
    let model: Value = serde_json::from_slice(&example("demo-leg.json")).unwrap();
    let mot = String::from_utf8(example("demo-kick.mot")).unwrap();
    let hand = hand_nominal(&model, &mot);
    for (j, m) in muscles.iter().enumerate() {
        for (k, (got, want)) in column(&format!("nominal_{m}"))
            .iter()
            .zip(&hand[j])
            .enumerate()
        {
            assert!(
                (got - want).abs() <= 1e-12 * want.abs().max(1.0),
                "{m} interval {k}: {got} vs {want}"
            );
        }
    }
    // The kick is fast enough for the flexor to pass the paper's 5 lengths/s.
    let peak = hand[0].iter().fold(0.0f64, |a, v| a.max(v.abs()));
    assert!(peak > 5.0, "{peak}");

    // Narrowed by muscle: the same columns, only those muscles'.
    let (_, body) = get_text("format=csv&muscles=knee_extensor,flexor").await;
    let (narrow_header, narrow_rows) = parse_csv(std::str::from_utf8(&body).unwrap());
    let selected = |h: &str| {
        h == "interval"
            || h == "time_s"
            || (h.ends_with("_flexor") && !h.ends_with("_knee_flexor"))
            || h.ends_with("_knee_extensor")
    };
    let expected: Vec<&String> = header.iter().filter(|h| selected(h)).collect();
    assert_eq!(narrow_header.iter().collect::<Vec<_>>(), expected);
    for (name, cell) in narrow_header.iter().zip(&narrow_rows[7]) {
        let col = header.iter().position(|h| h == name).unwrap();
        assert_eq!(*cell, rows[7][col], "{name}");
    }

    // NPY: the same table as float64, rows x columns in C order.
    let (_, npy) = get_text("format=npy").await;
    assert_eq!(&npy[..6], b"\x93NUMPY");
    let hlen = u16::from_le_bytes([npy[8], npy[9]]) as usize;
    let dict = std::str::from_utf8(&npy[10..10 + hlen]).unwrap();
    assert!(
        dict.contains(&format!("'shape': (50, {})", header.len())),
        "{dict}"
    );
    let cell = |k: usize, c: usize| {
        let at = 10 + hlen + (k * header.len() + c) * 8;
        f64::from_le_bytes(npy[at..at + 8].try_into().unwrap())
    };
    let col = header.iter().position(|h| h == "mc_p95_flexor").unwrap();
    assert_eq!(cell(31, col), rows[31][col]);

    // Fibre velocities have no alphas.
    let r = c
        .get(s.url(&format!("/v1/jobs/{id}/result?format=csv&alphas=0.5")))
        .send()
        .await
        .unwrap();
    assert_eq!(paths(&problem(r, 422).await), ["?alphas"]);
}

on_both_backends!(fiber_velocity_has_a_table_form);
