//! Figure endpoints over real HTTP: every figure of the kinds this branch runs
//! comes back as a PNG or SVG of the requested size; bad requests get problem+json.

use crate::common;

use common::*;
use serde_json::{Value, json};

/// Width and height from a PNG's IHDR chunk (after checking the signature).
fn png_size(b: &[u8]) -> (u32, u32) {
    assert_eq!(&b[..8], b"\x89PNG\r\n\x1a\n", "PNG signature");
    assert_eq!(&b[12..16], b"IHDR");
    let be = |r: std::ops::Range<usize>| u32::from_be_bytes(b[r].try_into().unwrap());
    (be(16..20), be(20..24))
}

/// Checks the SVG is well-formed enough (balanced tags, one root) and returns
/// its width and height attributes.
fn svg_size(s: &str) -> (u32, u32) {
    let start = s.find("<svg").expect("svg root");
    let root = &s[start..s[start..].find('>').unwrap() + start];
    let attr = |name: &str| -> u32 {
        let k = root.find(&format!(" {name}=\"")).unwrap() + name.len() + 3;
        root[k..k + root[k..].find('"').unwrap()].parse().unwrap()
    };
    let (mut depth, mut rest) = (0i64, &s[start..]);
    while let Some(i) = rest.find('<') {
        let end = rest[i..].find('>').expect("tag closes") + i;
        let tag = &rest[i..=end];
        if tag.starts_with("</") {
            depth -= 1;
        } else if !tag.ends_with("/>") {
            depth += 1;
        }
        assert!(depth >= 0, "unbalanced at {tag}");
        rest = &rest[end + 1..];
    }
    assert_eq!(depth, 0, "unbalanced tags");
    (attr("width"), attr("height"))
}

/// The points of every `<path>` of `svg` whose attributes contain `attr`.
fn path_points(svg: &str, attr: &str) -> Vec<Vec<(f64, f64)>> {
    paths_with(svg, attr)
        .into_iter()
        .map(|(pts, _)| pts)
        .collect()
}

/// The centres of every `<circle>` of `svg`.
fn circles(svg: &str) -> Vec<(f64, f64)> {
    let attr = |c: &str, name: &str| -> f64 {
        let k = c
            .find(&format!(" {name}=\""))
            .unwrap_or_else(|| c.find(&format!("{name}=\"")).unwrap());
        let rest = &c[k..];
        let start = rest.find('"').unwrap() + 1;
        rest[start..start + rest[start..].find('"').unwrap()]
            .parse()
            .unwrap()
    };
    svg.split("<circle ")
        .skip(1)
        .map(|c| (attr(c, "cx"), attr(c, "cy")))
        .collect()
}

/// A number as the figures label it: at most four decimals, no trailing zeros.
fn round4(v: f64) -> String {
    let s = format!("{v:.4}");
    let s = s.trim_end_matches('0').trim_end_matches('.');
    if s == "-0" { "0".into() } else { s.into() }
}

async fn problem(r: reqwest::Response, status: u16) -> Value {
    assert_eq!(r.status().as_u16(), status);
    assert_eq!(r.headers()["content-type"], "application/problem+json");
    r.json().await.unwrap()
}

fn first_path(p: &Value) -> &str {
    p["errors"][0]["path"].as_str().unwrap_or("")
}

#[tokio::test]
async fn figures_render_at_the_requested_size_and_reject_bad_queries() {
    let s = Server::start(&[]);
    let c = client();
    let model = post_model(&c, &s, demo_model()).await;
    let job = post_job(
        &c,
        &s,
        &json!({"kind": "vectormap", "model": model,
        "directions": {"fibonacci": 150}, "alphas": [0.5, 0.9, 1.0]}),
    )
    .await;
    let id = job["id"].as_str().unwrap().to_string();
    assert_eq!(wait_job(&c, &s, &id, 120).await["status"], "succeeded");
    let birdy = post_model(&c, &s, model_bytes("cat-birdy.json")).await;
    let nikey = post_model(&c, &s, model_bytes("cat-nikey.json")).await;
    let stats = post_job(
        &c,
        &s,
        &json!({"kind": "vectormap_stats", "models": [birdy, nikey],
        "directions": {"fibonacci": 40}, "alphas": [0.9]}),
    )
    .await;
    let stats = stats["id"].as_str().unwrap().to_string();
    assert_eq!(wait_job(&c, &s, &stats, 120).await["status"], "succeeded");
    let motion: Value = c
        .post(s.url("/v1/motions"))
        .header("content-type", "application/json")
        .body(
            std::fs::read(concat!(
                env!("CARGO_MANIFEST_DIR"),
                "/examples/demo-motion.json"
            ))
            .unwrap(),
        )
        .send()
        .await
        .unwrap()
        .json()
        .await
        .unwrap();
    let mut finished = vec![];
    for body in [
        json!({"kind": "fiber_velocity", "model": model, "motion": motion["id"],
               "monte_carlo": {"iterations": 500, "seed": 3}}),
        json!({"kind": "polytope", "model": model, "slice_normal": [0, 0, 1]}),
    ] {
        let j = submit(&c, &s, &body).await;
        assert_eq!(wait_job(&c, &s, &j, 120).await["status"], "succeeded");
        finished.push(j);
    }
    let (velocity, polytope) = (&finished[0], &finished[1]);
    // Every figure carries a caption: the inputs' names as the server lists
    // them, the job's short id, N as submitted and the key parameters.
    let name = |id: String| {
        let c = c.clone();
        let url = s.url(&id);
        async move {
            get_json(&c, url).await["name"]
                .as_str()
                .unwrap()
                .to_string()
        }
    };
    let demo = name(format!("/v1/models/{model}")).await;
    let (birdy_name, nikey_name) = (
        name(format!("/v1/models/{birdy}")).await,
        name(format!("/v1/models/{nikey}")).await,
    );
    let motion_name = name(format!("/v1/motions/{}", motion["id"].as_str().unwrap())).await;
    let vertices = get_json(&c, s.url(&format!("/v1/jobs/{polytope}/result"))).await["vertices"]
        .as_array()
        .unwrap()
        .len();
    let short = |j: &str| j[..12].to_string();
    let caption = |job: &String| -> String {
        if job == &id {
            format!(
                "{demo} · job {} · N = 150 directions · α 0.5, 0.9, 1 · solver fast",
                short(job)
            )
        } else if job == &stats {
            format!(
                "{birdy_name} + {nikey_name} · job {} · N = 40 directions · α 0.9 · solver fast",
                short(job)
            )
        } else if job == velocity {
            format!(
                "{demo} · motion {motion_name} · job {} · N = 500 Monte Carlo iterations (",
                short(job)
            )
        } else {
            format!(
                "{demo} · job {} · slice ⊥ (0, 0, 1) · tolerance 1e-9 · N = {vertices} vertices",
                short(job)
            )
        }
    };

    let get = |path: String| {
        let c = c.clone();
        let url = s.url(&path);
        async move { c.get(url).send().await.unwrap() }
    };
    let cases = [
        (&id, "max_force", ""),
        (&id, "width_at_max", "&projection=equirectangular"),
        (&id, "activation_at_max", "&muscle=extensor"),
        (&id, "bounds", "&muscle=flexor&alpha=0.9"),
        (&id, "bounds", "&muscle=flexor"),
        (&stats, "mean_max_force", ""),
        (&stats, "sd_max_force", ""),
        (&stats, "bounds", "&muscle=sol&alpha=0.9"),
        (velocity, "velocity_heatmap", ""),
        (velocity, "velocity_traces", "&muscles=flexor,plantarflexor"),
        (polytope, "polytope", ""),
    ];
    for (job, name, q) in cases {
        for (w, h) in [(320, 180), (640, 500)] {
            let r = get(format!(
                "/v1/jobs/{job}/figures/{name}.png?width={w}&height={h}{q}"
            ))
            .await;
            assert_eq!(r.status(), 200, "{name}{q}: {}", r.text().await.unwrap());
            assert_eq!(r.headers()["content-type"], "image/png");
            assert_eq!(png_size(&r.bytes().await.unwrap()), (w, h), "{name}{q}");
            let r = get(format!(
                "/v1/jobs/{job}/figures/{name}.svg?width={w}&height={h}{q}"
            ))
            .await;
            assert_eq!(r.status(), 200, "{name}{q}");
            assert_eq!(r.headers()["content-type"], "image/svg+xml");
            let text = r.text().await.unwrap();
            assert_eq!(svg_size(&text), (w, h), "{name}{q}");
            let want = caption(job);
            assert!(text.contains(&want), "{name}{q}: no caption {want:?}");
        }
    }
    // The traces' peak markers: in each muscle's panel the dot sits at the
    // served nominal series' largest |v|, within 0.05 px of where the panel's
    // own axis puts it. The axis is read from the panel: its dashed lines are
    // +threshold and -threshold (y) and run from the first interval to the last (x).
    let served = get_json(&c, s.url(&format!("/v1/jobs/{velocity}/result"))).await;
    let svg = get(format!(
        "/v1/jobs/{velocity}/figures/velocity_traces.svg?width=900&height=500&muscles=flexor,plantarflexor"
    ))
    .await
    .text()
    .await
    .unwrap();
    let threshold = served["threshold"].as_f64().unwrap();
    let panels: Vec<&str> = svg.split(r##"fill="#fafafa""##).skip(1).collect();
    assert_eq!(panels.len(), 2);
    for (panel, muscle) in panels.iter().zip(["flexor", "plantarflexor"]) {
        let nominal: Vec<f64> = served["nominal"][muscle]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_f64().unwrap_or(f64::NAN))
            .collect();
        let (k, peak) = nominal
            .iter()
            .copied()
            .enumerate()
            .filter(|(_, v)| v.is_finite())
            .fold(
                (0, 0.0f64),
                |b, (k, v)| if v.abs() > b.1.abs() { (k, v) } else { b },
            );
        let dashed = path_points(panel, r#"stroke-dasharray="4 3""#);
        assert_eq!(dashed.len(), 2, "{muscle}: the two threshold lines");
        let (top, bottom) = (dashed[0][0], dashed[1][0]);
        let (x_first, x_last) = (top.0, dashed[0][1].0);
        let x = x_first + (x_last - x_first) * k as f64 / (nominal.len() - 1) as f64;
        let y = top.1 + (threshold - peak) / (2.0 * threshold) * (bottom.1 - top.1);
        let dots = circles(panel);
        assert_eq!(dots.len(), 1, "{muscle}: one peak marker");
        let (cx, cy) = dots[0];
        assert!(
            (cx - x).abs() < 0.05 && (cy - y).abs() < 0.05,
            "{muscle}: marker at ({cx}, {cy}), peak {peak} at interval {k} maps to ({x}, {y})"
        );
        let t = served["time_s"][k].as_f64().unwrap();
        let label = format!(">peak {peak:.2} at {} s</text>", round4(t));
        assert!(panel.contains(&label), "{muscle}: no {label:?}");
    }

    // Only a width: the default aspect ratio is kept.
    let r = get(format!("/v1/jobs/{id}/figures/max_force.png?width=500")).await;
    assert_eq!(png_size(&r.bytes().await.unwrap()).0, 500);

    for (path, status, field) in [
        (
            format!("/v1/jobs/{id}/figures/bounds.png?muscle=nope"),
            422,
            "?muscle",
        ),
        (format!("/v1/jobs/{id}/figures/bounds.png"), 422, "?muscle"),
        (
            format!("/v1/jobs/{id}/figures/bounds.svg?muscle=flexor&alpha=0.7"),
            422,
            "?alpha",
        ),
        (
            format!("/v1/jobs/{id}/figures/bounds.svg?muscle=flexor&alpha=x"),
            422,
            "?alpha",
        ),
        (
            format!("/v1/jobs/{id}/figures/activation_at_max.png?muscle=sol"),
            422,
            "?muscle",
        ),
        (
            format!("/v1/jobs/{id}/figures/max_force.png?width=99"),
            422,
            "?width",
        ),
        (
            format!("/v1/jobs/{id}/figures/max_force.png?height=4001"),
            422,
            "?height",
        ),
        (
            format!("/v1/jobs/{id}/figures/max_force.png?projection=globe"),
            422,
            "?projection",
        ),
        (
            format!("/v1/jobs/{id}/figures/velocity_heatmap.png"),
            422,
            "figure",
        ),
        (
            format!("/v1/jobs/{stats}/figures/max_force.svg"),
            422,
            "figure",
        ),
        (
            format!("/v1/jobs/{stats}/figures/bounds.svg?muscle=flexor"),
            422,
            "?muscle",
        ),
        (format!("/v1/jobs/{id}/figures/nonsense.png"), 404, ""),
        (format!("/v1/jobs/{id}/figures/max_force.gif"), 404, ""),
        (format!("/v1/jobs/{id}/figures/max_force"), 404, ""),
        ("/v1/jobs/j_nope/figures/max_force.png".to_string(), 404, ""),
    ] {
        let p = problem(get(path.clone()).await, status).await;
        assert_eq!(first_path(&p), field, "{path}: {p}");
    }
}

/// A job that is still running answers 409 for its figures.
#[tokio::test]
async fn figures_of_an_unfinished_job_are_409() {
    let s = Server::start(&["--workers", "1", "--threads", "1"]);
    let c = client();
    let model = post_model(&c, &s, model_bytes("cat-birdy.json")).await;
    let job = post_job(
        &c,
        &s,
        &json!({"kind": "vectormap", "model": model,
        "directions": {"fibonacci": 20000}, "alphas": [0.5, 0.6, 0.7, 0.8, 0.9, 1.0]}),
    )
    .await;
    let id = job["id"].as_str().unwrap();
    let r = c
        .get(s.url(&format!("/v1/jobs/{id}/figures/max_force.png")))
        .send()
        .await
        .unwrap();
    let p = problem(r, 409).await;
    assert!(
        p["detail"].as_str().unwrap().contains("queued")
            || p["detail"].as_str().unwrap().contains("running"),
        "{p}"
    );
    c.delete(s.url(&format!("/v1/jobs/{id}")))
        .send()
        .await
        .unwrap();
}

/// The dashboard and its assets: right content types, ETag revalidation, 404s as problems.
#[tokio::test]
async fn dashboard_assets_are_served_with_types_and_etags() {
    let s = Server::start(&[]);
    let c = client();
    for (path, ct) in [
        ("/", "text/html"),
        ("/assets/app.js", "text/javascript"),
        ("/assets/style.css", "text/css"),
    ] {
        let r = c.get(s.url(path)).send().await.unwrap();
        assert_eq!(r.status(), 200, "{path}");
        assert!(
            r.headers()["content-type"]
                .to_str()
                .unwrap()
                .starts_with(ct),
            "{path}"
        );
        assert_eq!(r.headers()["cache-control"], "no-cache");
        let tag = r.headers()["etag"].to_str().unwrap().to_string();
        let again = c
            .get(s.url(path))
            .header("if-none-match", &tag)
            .send()
            .await
            .unwrap();
        assert_eq!(again.status(), 304, "{path}");
    }
    problem(c.get(s.url("/assets/nope.js")).send().await.unwrap(), 404).await;
    problem(c.get(s.url("/v1/nope")).send().await.unwrap(), 404).await;
}

/// `bound_curves` of an exact job: PNG and SVG of the requested size for each
/// direction; problem+json for an unknown or missing muscle, a bad direction
/// index, and a job computed without exact curves.
#[tokio::test]
async fn exact_bound_curves_figure_renders_and_rejects_bad_queries() {
    let s = Server::start(&[]);
    let c = client();
    let model = post_model(&c, &s, demo_model()).await;
    let mut ids = vec![];
    for body in [
        json!({"kind": "vectormap", "model": model, "alphas": "exact", "alpha_min": 0.3,
               "directions": {"points": [[-1, 0.2, 0.1], [0, 0, 1]]}}),
        json!({"kind": "vectormap", "model": model, "alphas": [1.0],
               "directions": {"fibonacci": 20}}),
    ] {
        let id = submit(&c, &s, &body).await;
        assert_eq!(wait_job(&c, &s, &id, 120).await["status"], "succeeded");
        ids.push(id);
    }
    let (exact, listed) = (&ids[0], &ids[1]);
    let get = |path: String| {
        let c = c.clone();
        let url = s.url(&path);
        async move { c.get(url).send().await.unwrap() }
    };
    for (q, (w, h)) in [
        ("muscle=flexor", (400, 250)),
        ("muscle=extensor&direction=1", (900, 520)),
    ] {
        let base = format!("/v1/jobs/{exact}/figures/bound_curves");
        let r = get(format!("{base}.png?{q}&width={w}&height={h}")).await;
        assert_eq!(r.status(), 200, "{q}: {}", r.text().await.unwrap());
        assert_eq!(r.headers()["content-type"], "image/png");
        assert_eq!(png_size(&r.bytes().await.unwrap()), (w, h), "{q}");
        let r = get(format!("{base}.svg?{q}&width={w}&height={h}")).await;
        assert_eq!(r.status(), 200, "{q}");
        assert_eq!(r.headers()["content-type"], "image/svg+xml");
        let text = r.text().await.unwrap();
        assert_eq!(svg_size(&text), (w, h), "{q}");
        assert!(text.contains("Exact activation bounds of "), "{q}");
        let demo = get_json(&c, s.url(&format!("/v1/models/{model}"))).await["name"]
            .as_str()
            .unwrap()
            .to_string();
        let want = format!(
            "{demo} · job {} · N = 2 directions · exact curves from α = 0.3 · solver fast",
            &exact[..12]
        );
        assert!(text.contains(&want), "{q}: no caption {want:?}");
    }
    // Without a size: the default.
    let r = get(format!(
        "/v1/jobs/{exact}/figures/bound_curves.png?muscle=flexor"
    ))
    .await;
    assert_eq!(png_size(&r.bytes().await.unwrap()), (900, 520));
    for (path, field) in [
        (
            format!("/v1/jobs/{exact}/figures/bound_curves.png?muscle=nope"),
            "?muscle",
        ),
        (
            format!("/v1/jobs/{exact}/figures/bound_curves.svg"),
            "?muscle",
        ),
        (
            format!("/v1/jobs/{exact}/figures/bound_curves.svg?muscle=flexor&direction=2"),
            "?direction",
        ),
        (
            format!("/v1/jobs/{exact}/figures/bound_curves.svg?muscle=flexor&direction=-1"),
            "?direction",
        ),
        (
            format!("/v1/jobs/{listed}/figures/bound_curves.png?muscle=flexor"),
            "figure",
        ),
    ] {
        let p = problem(get(path.clone()).await, 422).await;
        assert_eq!(first_path(&p), field, "{path}: {p}");
    }
}

/// The points of every `<path>` of `svg` whose attributes contain `marker`
/// (e.g. its fill or stroke), in document order, with whether it is dashed.
fn paths_with(svg: &str, marker: &str) -> Vec<(Vec<(f64, f64)>, bool)> {
    svg.split("<path ")
        .skip(1)
        .map(|t| &t[..t.find("/>").unwrap()])
        .filter(|t| t.contains(marker))
        .map(|t| {
            let d = &t[t.find("d=\"").unwrap() + 3..];
            let d = &d[..d.find('"').unwrap()];
            let nums: Vec<f64> = d
                .split(['M', 'L', 'Z', ' '])
                .filter(|s| !s.is_empty())
                .map(|s| s.parse().unwrap())
                .collect();
            let pts = nums.chunks(2).map(|p| (p[0], p[1])).collect();
            (pts, t.contains("stroke-dasharray"))
        })
        .collect()
}

/// The polytope figure's slice draws every muscle's line of action as the
/// dashboard does: from lo_j f_j to hi_j f_j within the job's activation limits
/// (0 to 1 for the others), f_j = (J_v^T)^+ R_j F_j solved here by QR of J_v^T
/// from the model file, projected on the served slice axes (u, v), at the scale
/// and centre that map the served slice vertices onto the drawn polygon. Each
/// drawn end is within 0.05 px of its computed place (coordinates are written
/// to 0.01 px and the scale is read back from them), pulled in to the plot's
/// half-width, and the line dashed, where it reaches beyond.
#[tokio::test]
async fn polytope_figure_draws_the_lines_of_action_within_the_limits() {
    let s = Server::start(&["--workers", "1"]);
    let c = client();
    let model = post_model(&c, &s, model_bytes(CATS[0])).await;
    let limits = json!({"sol": [0.2, 0.6], "vl": [0, 0.4], "mg": [0.1, 1]});
    let body = json!({"kind": "polytope", "model": model, "slice_normal": [0, 1, 0],
                      "activation_limits": limits});
    let id = submit(&c, &s, &body).await;
    assert_eq!(wait_job(&c, &s, &id, 120).await["status"], "succeeded");
    let result = get_json(&c, s.url(&format!("/v1/jobs/{id}/result"))).await;
    let r = c
        .get(s.url(&format!(
            "/v1/jobs/{id}/figures/polytope.svg?width=1000&height=520"
        )))
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 200);
    let svg = r.text().await.unwrap();

    let slice = &result["slice"];
    let vec3 = |v: &Value| -> [f64; 3] { [0, 1, 2].map(|k| v[k].as_f64().unwrap()) };
    let (u, v) = (vec3(&slice["u"]), vec3(&slice["v"]));
    let planar: Vec<[f64; 2]> = slice["planar"]
        .as_array()
        .unwrap()
        .iter()
        .map(|p| [p[0].as_f64().unwrap(), p[1].as_f64().unwrap()])
        .collect();
    let polygon = paths_with(&svg, r##"fill="#9ecae1""##);
    assert_eq!(polygon.len(), 1, "one slice polygon");
    let drawn = &polygon[0].0;
    assert_eq!(drawn.len(), planar.len());
    // Scale and centre from the two served vertices furthest apart in u.
    let (ia, ib) = (0..planar.len())
        .flat_map(|a| (0..planar.len()).map(move |b| (a, b)))
        .max_by(|x, y| {
            let w = |(a, b): &(usize, usize)| (planar[*a][0] - planar[*b][0]).abs();
            w(x).total_cmp(&w(y))
        })
        .unwrap();
    let k = (drawn[ia].0 - drawn[ib].0) / (planar[ia][0] - planar[ib][0]);
    let (cx, cy) = (
        drawn[ia].0 - k * planar[ia][0],
        drawn[ia].1 + k * planar[ia][1],
    );
    for (p, d) in planar.iter().zip(drawn) {
        assert!(
            (cx + k * p[0] - d.0).abs() < 0.05 && (cy - k * p[1] - d.1).abs() < 0.05,
            "slice vertex {p:?} drawn at {d:?}, not at scale {k} about ({cx}, {cy})"
        );
    }
    // The plot square's half-width bounds the drawn lines.
    let plot = &svg[svg.find(r##"fill="#fafafa""##).unwrap() - 120..];
    let plot = &plot[plot.find("<rect ").unwrap()..];
    let attr = |name: &str| -> f64 {
        let i = plot.find(&format!(" {name}=\"")).unwrap() + name.len() + 3;
        plot[i..i + plot[i..].find('"').unwrap()].parse().unwrap()
    };
    let r_max = attr("width") / 2.0;

    // f_j = R^-1 Q^T (R_j F_j) with J_v^T = Q R, from the model file itself.
    let m: Value = serde_json::from_slice(&model_bytes(CATS[0])).unwrap();
    let rows = |v: &Value| -> Vec<Vec<f64>> {
        v.as_array()
            .unwrap()
            .iter()
            .map(|r| {
                r.as_array()
                    .unwrap()
                    .iter()
                    .map(|x| x.as_f64().unwrap())
                    .collect()
            })
            .collect()
    };
    let (jac, arms) = (rows(&m["endpoint_jacobian"]), rows(&m["moment_arms"]));
    let dofs = arms.len();
    let jv_t = nalgebra::DMatrix::from_fn(dofs, 3, |i, k| jac[k][i]);
    let qr = jv_t.qr();
    let (q, rr) = (qr.q(), qr.r());
    let lines = paths_with(&svg, r##"stroke="#b2182b""##);
    let muscles = m["muscles"].as_array().unwrap();
    assert_eq!(lines.len(), muscles.len(), "one line of action per muscle");
    let mut worst = 0.0f64;
    for (j, (mu, (line, dashed))) in muscles.iter().zip(&lines).enumerate() {
        let name = mu["name"].as_str().unwrap();
        let strength =
            mu["max_isometric_force"].as_f64().unwrap() * mu["force_scale"].as_f64().unwrap_or(1.0);
        let tau = nalgebra::DVector::from_fn(dofs, |i, _| arms[i][j] * strength);
        let f = rr.solve_upper_triangular(&(q.transpose() * tau)).unwrap();
        let (fu, fv) = (
            f[0] * u[0] + f[1] * u[1] + f[2] * u[2],
            f[0] * v[0] + f[1] * v[1] + f[2] * v[2],
        );
        let len = fu.hypot(fv) * k;
        let (lo, hi) = limits
            .get(name)
            .map(|l| (l[0].as_f64().unwrap(), l[1].as_f64().unwrap()))
            .unwrap_or((0.0, 1.0));
        assert_eq!(*dashed, hi * len > r_max, "{name}: dashed iff clipped");
        assert_eq!(line.len(), 2, "{name}");
        for (t, (x, y)) in [(lo, line[0]), (hi, line[1])] {
            let r = (t * len).min(r_max);
            let (ex, ey) = (cx + r * fu * k / len, cy - r * fv * k / len);
            let off = (x - ex).hypot(y - ey);
            worst = worst.max(off);
            assert!(
                off < 0.05,
                "{name}: line of action end {t} f drawn at ({x}, {y}), expected ({ex}, {ey})"
            );
        }
    }
    eprintln!("{} lines of action, ends within {worst:.3} px", lines.len());
}
