//! The server's sphere-map figures carry what the dashboard shows: the map
//! centred on the peak of c(d) (or `?centre`), one maximising activation
//! hatched where it is not unique with the hatched share in its legend, and
//! the muscles it is about. Checked against the served JSON result.

use crate::common;

use common::*;
use serde_json::{Value, json};

/// An SVG `<rect>`: x, y, width, height, fill.
type Cell = (f64, f64, f64, f64, String);

fn attr<'a>(tag: &'a str, name: &str) -> Option<&'a str> {
    let k = tag.find(&format!(" {name}=\""))? + name.len() + 3;
    Some(&tag[k..k + tag[k..].find('"')?])
}

/// The rects of each raster group (`<g shape-rendering="crispEdges">`), in order:
/// the colour cells first, then the hatched runs when there are any.
fn raster_groups(svg: &str) -> Vec<Vec<Cell>> {
    svg.split(r#"<g shape-rendering="crispEdges">"#)
        .skip(1)
        .map(|g| {
            g[..g.find("</g>").unwrap()]
                .split("<rect")
                .skip(1)
                .map(|r| {
                    let f = |n: &str| attr(r, n).unwrap().parse::<f64>().unwrap();
                    let fill = attr(r, "fill").unwrap().to_string();
                    (f("x"), f("y"), f("width"), f("height"), fill)
                })
                .collect()
        })
        .collect()
}

/// The fill of the cell of `cells` holding pixel (x, y) (cells overlap by 0.4 px, and rounding leaves gaps of less than 0.1).
fn fill_at(cells: &[Cell], x: f64, y: f64) -> Option<&str> {
    cells
        .iter()
        .find(|c| x >= c.0 && x < c.0 + c.2 - 0.3 && y >= c.1 && y < c.1 + c.3 - 0.3)
        .map(|c| c.4.as_str())
}

/// The map's rectangle: the bounding box of its outline (the only path stroked #333333).
fn map_rect(svg: &str) -> (f64, f64, f64, f64) {
    let tag = svg
        .split("<path ")
        .find(|p| p.contains(r##"stroke="#333333""##))
        .expect("outline");
    let d = attr(&format!(" {tag}"), "d")
        .unwrap()
        .replace(['M', 'Z'], "");
    let pts: Vec<(f64, f64)> = d
        .split('L')
        .map(|p| {
            let mut xy = p.split_whitespace().map(|v| v.parse::<f64>().unwrap());
            (xy.next().unwrap(), xy.next().unwrap())
        })
        .collect();
    let (x0, x1) = pts
        .iter()
        .fold((f64::MAX, f64::MIN), |(a, b), p| (a.min(p.0), b.max(p.0)));
    let (y0, y1) = pts
        .iter()
        .fold((f64::MAX, f64::MIN), |(a, b), p| (a.min(p.1), b.max(p.1)));
    (x0, y0, x1 - x0, y1 - y0)
}

/// Pixel of a direction on an equirectangular map `m` centred on longitude `centre`.
fn pixel(m: (f64, f64, f64, f64), d: &[f64], centre: f64) -> (f64, f64) {
    let lat = d[2].asin().to_degrees();
    let rel = (d[1].atan2(d[0]).to_degrees() - centre + 180.0).rem_euclid(360.0) - 180.0;
    (
        m.0 + (rel / 180.0 + 1.0) / 2.0 * m.2,
        m.1 + (1.0 - lat / 90.0) / 2.0 * m.3,
    )
}

fn column(v: &Value) -> Vec<f64> {
    v.as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap_or(f64::NAN))
        .collect()
}

#[tokio::test]
async fn map_figures_are_centred_hatched_and_name_their_muscles() {
    let s = Server::start(&[]);
    let c = client();
    let model = post_model(&c, &s, model_bytes("cat-birdy.json")).await;
    let id = submit(
        &c,
        &s,
        &json!({"kind": "vectormap", "model": model, "directions": {"fibonacci": 200},
                "alphas": [0.9, 1.0], "muscles": ["sol", "ta"]}),
    )
    .await;
    assert_eq!(wait_job(&c, &s, &id, 180).await["status"], "succeeded");
    let r = get_json(&c, s.url(&format!("/v1/jobs/{id}/result"))).await;
    let dirs: Vec<Vec<f64>> = r["directions"]
        .as_array()
        .unwrap()
        .iter()
        .map(column)
        .collect();
    let n = dirs.len();
    let force = column(&r["max_force"]);
    // The dashboard's default centre: the whole degree of the peak's longitude.
    let peak = (0..n)
        .filter(|&i| force[i].is_finite())
        .fold(0, |b, i| if force[i] > force[b] { i } else { b });
    let centre = dirs[peak][1].atan2(dirs[peak][0]).to_degrees().round();
    assert!(
        centre.abs() > 5.0,
        "peak at {centre}: too close to 0 to tell"
    );
    let svg = |q: String| {
        let c = c.clone();
        let url = s.url(&format!("/v1/jobs/{id}/figures/{q}"));
        async move {
            let r = c.get(url).send().await.unwrap();
            assert_eq!(r.status(), 200);
            r.text().await.unwrap()
        }
    };

    // Each direction's own cell keeps its colour wherever the map is centred:
    // the default (peak), ?centre=peak and an explicit ?centre=0 draw the same
    // field, shifted, and the default differs from 0 somewhere.
    let eq = "projection=equirectangular&width=1200&height=700";
    let mut fills = vec![];
    for (q, at) in [
        (String::new(), centre),
        ("&centre=peak".to_string(), centre),
        ("&centre=0".to_string(), 0.0),
        (format!("&centre={centre}"), centre),
    ] {
        let text = svg(format!("max_force.svg?{eq}{q}")).await;
        let m = map_rect(&text);
        let cells = &raster_groups(&text)[0];
        let f: Vec<String> = dirs
            .iter()
            .map(|d| {
                let (x, y) = pixel(m, d, at);
                fill_at(cells, x, y).unwrap_or("none").to_string()
            })
            .collect();
        assert!(
            f.iter().all(|x| x != "none"),
            "{q}: a direction off the map"
        );
        fills.push((q, f, cells.clone(), m));
    }
    for (q, f, _, _) in &fills[1..] {
        assert_eq!(
            f, &fills[0].1,
            "{q}: a direction's colour moved off its cell"
        );
    }
    let (m, peak_cells, zero_cells) = (fills[0].3, &fills[0].2, &fills[2].2);
    let moved = (0..50)
        .filter(|k| {
            let (x, y) = (m.0 + m.2 * (*k as f64 + 0.5) / 50.0, m.1 + m.3 / 2.0);
            fill_at(peak_cells, x, y) != fill_at(zero_cells, x, y)
        })
        .count();
    assert!(
        moved > 5,
        "the peak-centred equator equals the 0-centred one"
    );

    // Hatching: for each muscle, directions whose alpha = 1 range exceeds the
    // tolerance (from the JSON bounds) are hatched and no others, and the
    // legend states their share.
    let alphas = column(&r["alphas"]);
    let k1 = alphas.iter().position(|a| (a - 1.0).abs() < 1e-9).unwrap();
    let mut hatched_somewhere = false;
    for muscle in ["sol", "ta"] {
        let b = &r["bounds"][muscle];
        let (lo, hi) = (column(&b["lower"][k1]), column(&b["upper"][k1]));
        for tol in [0.05, 0.2, 1.0] {
            let flags: Vec<bool> = (0..n).map(|i| hi[i] - lo[i] > tol).collect();
            let k = flags.iter().filter(|&&f| f).count();
            let text = svg(format!(
                "activation_at_max.svg?{eq}&muscle={muscle}&hatch_tol={tol}"
            ))
            .await;
            assert!(
                text.contains(&format!(
                    ">One maximising activation of {muscle} at maximal force<"
                )),
                "{muscle}: title"
            );
            let pct = format!("{:.0}", 100.0 * k as f64 / n as f64);
            let legend = format!(
                "hatched where its α = 1 range exceeds {tol}: not unique ({pct} %, {k} of {n} directions)</text>"
            );
            assert!(
                text.contains(&legend),
                "{muscle} {tol}: no legend {legend:?}"
            );
            let groups = raster_groups(&text);
            assert_eq!(groups.len(), if k > 0 { 2 } else { 1 }, "{muscle} {tol}");
            let m = map_rect(&text);
            for (i, d) in dirs.iter().enumerate() {
                let (x, y) = pixel(m, d, centre);
                let hatched = groups.get(1).is_some_and(|g| fill_at(g, x, y).is_some());
                assert_eq!(hatched, flags[i], "{muscle} {tol}: direction {i}");
            }
            hatched_somewhere |= k > 0 && k < n;
        }
    }
    assert!(
        hatched_somewhere,
        "no map with some directions unique and some not"
    );

    // The widest range names the muscles it is taken over.
    let text = svg("width_at_max.svg".into()).await;
    assert!(text.contains(">Widest α = 1 activation range at maximal force over sol, ta<"));

    for (q, field) in [
        ("max_force.svg?centre=181", "?centre"),
        ("max_force.svg?centre=east", "?centre"),
        ("bounds.svg?muscle=sol&centre=nan", "?centre"),
        (
            "activation_at_max.svg?muscle=sol&hatch_tol=1.5",
            "?hatch_tol",
        ),
        (
            "activation_at_max.svg?muscle=sol&hatch_tol=-0.1",
            "?hatch_tol",
        ),
    ] {
        let r = c
            .get(s.url(&format!("/v1/jobs/{id}/figures/{q}")))
            .send()
            .await
            .unwrap();
        let p = problem(r, 422).await;
        assert_eq!(p["errors"][0]["path"], field, "{q}: {p}");
    }
}
