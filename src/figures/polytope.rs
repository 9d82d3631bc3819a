//! The feasible force set (the paper's Figure 2): the 3-D polytope drawn in an
//! oblique orthographic view with shaded facets, beside its planar slice (the
//! sagittal polygon) when the result has one, with each muscle's line of
//! action in the slice plane: the segment from lo_j f_j to hi_j f_j, f_j its
//! endpoint force at full activation and [lo_j, hi_j] its activation limits,
//! projected on the slice axes (u, v).

use serde_json::Value;

use super::colour::{nice_ticks, tick_label};
use super::svg::{Anchor, Rect, Svg};

/// The parts of a `polytope` result the figure draws.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct PolytopeData {
    pub vertices: Vec<[f64; 3]>,
    /// Vertex indices of each facet (triangles or larger polygons).
    pub facets: Vec<Vec<usize>>,
    pub volume: Option<f64>,
    /// The slice polygon in its own plane coordinates (N), in order.
    pub slice: Vec<[f64; 2]>,
    /// The slice plane's axes (u, v), when the result names them.
    pub axes: Option<([f64; 3], [f64; 3])>,
    /// The muscles' lines of action, drawn in the slice (none without axes).
    pub lines: Vec<LineOfAction>,
}

/// One muscle's endpoint forces over its activation range: lo f to hi f.
#[derive(Debug, Clone, PartialEq)]
pub struct LineOfAction {
    pub muscle: String,
    /// Its endpoint force at full activation (N).
    pub f: [f64; 3],
    pub lo: f64,
    pub hi: f64,
}

/// Stroke of the lines of action (the dashboard's colour).
pub const ACTION_STROKE: &str = "#b2182b";
/// Muscles named at their line's end, the longest reaches first.
const LABELLED: usize = 6;

fn point<const N: usize>(v: &Value) -> Option<[f64; N]> {
    let a = v.as_array()?;
    if a.len() != N {
        return None;
    }
    let mut out = [0.0; N];
    for (o, x) in out.iter_mut().zip(a) {
        *o = x.as_f64().filter(|x| x.is_finite())?;
    }
    Some(out)
}

fn points<const N: usize>(v: &Value) -> Vec<[f64; N]> {
    v.as_array()
        .map(|a| a.iter().filter_map(point::<N>).collect())
        .unwrap_or_default()
}

impl PolytopeData {
    /// Reads a result. The slice may be a list of [u, v] points, or an object
    /// with `planar` ([u, v] points) or `vertices` plus the plane axes `u`, `v`.
    /// Facets naming missing vertices are dropped.
    pub fn from_json(r: &Value) -> PolytopeData {
        let vertices = points::<3>(&r["vertices"]);
        let facets = r["facets"]
            .as_array()
            .map(|a| {
                a.iter()
                    .filter_map(|f| {
                        let idx: Vec<usize> = f
                            .as_array()?
                            .iter()
                            .map(|i| i.as_u64().map(|i| i as usize))
                            .collect::<Option<_>>()?;
                        (idx.len() >= 3 && idx.iter().all(|&i| i < vertices.len())).then_some(idx)
                    })
                    .collect()
            })
            .unwrap_or_default();
        let s = &r["slice"];
        let axes = point::<3>(&s["u"]).zip(point::<3>(&s["v"]));
        let slice = if s.is_array() {
            points::<2>(s)
        } else if s["planar"].is_array() {
            points::<2>(&s["planar"])
        } else if let (Some(u), Some(v)) = (point::<3>(&s["u"]), point::<3>(&s["v"])) {
            let dot = |a: &[f64; 3], b: &[f64; 3]| a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
            points::<3>(&s["vertices"])
                .iter()
                .map(|p| [dot(p, &u), dot(p, &v)])
                .collect()
        } else {
            vec![]
        };
        PolytopeData {
            vertices,
            facets,
            volume: r["volume"].as_f64(),
            slice,
            axes,
            lines: vec![],
        }
    }
}

/// View direction: azimuth 35 degrees, elevation 25 degrees; returns the screen
/// coordinates (right, up) and the depth (towards the viewer) of a point.
fn view(p: &[f64; 3]) -> (f64, f64, f64) {
    let (az, el) = (35f64.to_radians(), 25f64.to_radians());
    let x = p[0] * az.cos() + p[1] * az.sin();
    let y = -p[0] * az.sin() + p[1] * az.cos();
    let up = p[2] * el.cos() - x * el.sin();
    let depth = x * el.cos() + p[2] * el.sin();
    (y, up, depth)
}

/// A square area centred in `r`.
fn square(r: Rect) -> Rect {
    let s = r.w.min(r.h);
    Rect::new(r.x + (r.w - s) / 2.0, r.y + (r.h - s) / 2.0, s, s)
}

/// Draws the polytope (left) and the slice polygon (right, when present).
pub fn draw(svg: &mut Svg, area: Rect, p: &PolytopeData) {
    let fs = svg.font_size();
    let panels = if p.slice.len() >= 3 { 2 } else { 1 };
    let left = area.cell(1, panels, 0, 0);
    let title = match p.volume {
        Some(v) => format!("feasible force set (volume {} N³)", tick_label(v)),
        None => "feasible force set".into(),
    };
    svg.text(
        left.x + left.w / 2.0,
        left.y + fs * 1.1,
        fs,
        Anchor::Middle,
        &title,
    );
    let box3 = square(left.inset(fs, fs * 2.0, fs, fs));
    let proj: Vec<(f64, f64, f64)> = p.vertices.iter().map(view).collect();
    let extent = proj
        .iter()
        .map(|(x, y, _)| x.abs().max(y.abs()))
        .fold(0.0, f64::max)
        .max(1e-9);
    let k = box3.w / 2.0 / extent * 0.9;
    let (cx, cy) = (box3.x + box3.w / 2.0, box3.y + box3.h / 2.0);
    let px = |(x, y, _): (f64, f64, f64)| (cx + x * k, cy - y * k);
    let mut order: Vec<(f64, &Vec<usize>)> = p
        .facets
        .iter()
        .map(|f| {
            (
                f.iter().map(|&i| proj[i].2).sum::<f64>() / f.len() as f64,
                f,
            )
        })
        .collect();
    order.sort_by(|a, b| a.0.total_cmp(&b.0));
    for (_, f) in order {
        // Lambert shading by the facet normal against a light over the viewer's shoulder.
        let (a, b, c) = (p.vertices[f[0]], p.vertices[f[1]], p.vertices[f[2]]);
        let e1 = [b[0] - a[0], b[1] - a[1], b[2] - a[2]];
        let e2 = [c[0] - a[0], c[1] - a[1], c[2] - a[2]];
        let nrm = [
            e1[1] * e2[2] - e1[2] * e2[1],
            e1[2] * e2[0] - e1[0] * e2[2],
            e1[0] * e2[1] - e1[1] * e2[0],
        ];
        let len = nrm.iter().map(|x| x * x).sum::<f64>().sqrt().max(1e-12);
        let light = view(&[nrm[0] / len, nrm[1] / len, nrm[2] / len]);
        let shade = (0.35 + 0.65 * (0.5 * light.2 + 0.5 * light.1).abs()).min(1.0);
        let g = (120.0 + 120.0 * shade) as u8;
        let fill = format!("#{:02x}{:02x}{:02x}", g / 3, g / 2 + 40, g);
        let pts: Vec<_> = f.iter().map(|&i| px(proj[i])).collect();
        svg.path(&pts, true, &fill, Some(("#1b3a5c", 0.5)), None);
    }
    // Axis triad at the origin.
    for (label, axis) in [
        ("x", [1.0, 0.0, 0.0]),
        ("y", [0.0, 1.0, 0.0]),
        ("z", [0.0, 0.0, 1.0]),
    ] {
        let o = px(view(&[0.0; 3]));
        let e = px(view(&axis.map(|a| a * extent * 0.35)));
        svg.line(&[o, e], "#c0392b", 1.4, None);
        svg.text(e.0, e.1, fs * 0.9, Anchor::Middle, label);
    }
    if panels == 2 {
        draw_slice(svg, area.cell(1, 2, 0, 1), p);
    }
}

/// The planar slice with axes in newtons and the lines of action.
fn draw_slice(svg: &mut Svg, cell: Rect, p: &PolytopeData) {
    let slice = &p.slice;
    let fs = svg.font_size();
    svg.text(
        cell.x + cell.w / 2.0,
        cell.y + fs * 1.1,
        fs,
        Anchor::Middle,
        "planar slice (N)",
    );
    let plot = square(cell.inset(fs * 3.5, fs * 2.0, fs, fs * 2.0));
    let extent = slice
        .iter()
        .map(|q| q[0].abs().max(q[1].abs()))
        .fold(0.0, f64::max)
        .max(1e-9)
        * 1.1;
    let (cx, cy, k) = (
        plot.x + plot.w / 2.0,
        plot.y + plot.h / 2.0,
        plot.w / 2.0 / extent,
    );
    svg.rect(plot, "#fafafa", Some(("#999999", 0.6)));
    for t in nice_ticks(-extent, extent, 4) {
        let (x, y) = (cx + t * k, cy - t * k);
        svg.line(&[(x, plot.y), (x, plot.y + plot.h)], "#e0e0e0", 0.6, None);
        svg.line(&[(plot.x, y), (plot.x + plot.w, y)], "#e0e0e0", 0.6, None);
        svg.text(
            x,
            plot.y + plot.h + fs * 1.1,
            fs * 0.8,
            Anchor::Middle,
            &tick_label(t),
        );
        svg.text(
            plot.x - fs * 0.3,
            y + fs * 0.3,
            fs * 0.8,
            Anchor::End,
            &tick_label(t),
        );
    }
    let pts: Vec<_> = slice
        .iter()
        .map(|q| (cx + q[0] * k, cy - q[1] * k))
        .collect();
    svg.path(&pts, true, "#9ecae1", Some(("#08519c", 1.5)), None);
    if let Some(axes) = p.axes {
        action_lines(svg, &p.lines, axes, (cx, cy), k, plot.w / 2.0);
    }
    svg.line(
        &[(cx - fs * 0.5, cy), (cx + fs * 0.5, cy)],
        "#c0392b",
        1.2,
        None,
    );
    svg.line(
        &[(cx, cy - fs * 0.5), (cx, cy + fs * 0.5)],
        "#c0392b",
        1.2,
        None,
    );
}

/// Each line of action projected on the slice axes (u, v), (f.u, f.v), drawn
/// from lo (f.u, f.v) to hi (f.u, f.v) at the polygon's scale `k` about the
/// origin's pixel `c`, in the muscles' order; an end beyond radius `r_max`
/// (px) is pulled in to it along the line, which is then dashed. The
/// [`LABELLED`] longest reaches are named at their ends.
fn action_lines(
    svg: &mut Svg,
    lines: &[LineOfAction],
    (u, v): ([f64; 3], [f64; 3]),
    (cx, cy): (f64, f64),
    k: f64,
    r_max: f64,
) {
    let dot = |a: &[f64; 3], b: &[f64; 3]| a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
    let fs = svg.font_size();
    let mut ends = vec![];
    for l in lines {
        let (fu, fv) = (dot(&l.f, &u), dot(&l.f, &v));
        let len = fu.hypot(fv) * k;
        let (ux, uy) = if len > 0.0 {
            (fu * k / len, fv * k / len)
        } else {
            (0.0, 0.0)
        };
        let (r1, r2) = ((l.lo * len).min(r_max), (l.hi * len).min(r_max));
        let at = |r: f64| (cx + r * ux, cy - r * uy);
        let dash = (l.hi * len > r_max).then_some("4 2");
        svg.line(&[at(r1), at(r2)], ACTION_STROKE, 1.2, dash);
        ends.push((l.hi * len, at(r2), &l.muscle));
    }
    ends.sort_by(|a, b| b.0.total_cmp(&a.0));
    for (reach, (x, y), name) in ends.into_iter().take(LABELLED) {
        if reach > 0.0 {
            let anchor = if x >= cx { Anchor::Start } else { Anchor::End };
            svg.text_styled(x, y, fs * 0.75, anchor, "#67000d", 0.0, name);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    fn cube() -> Value {
        json!({
            "vertices": [[-1,-1,-1],[1,-1,-1],[1,1,-1],[-1,1,-1],[-1,-1,1],[1,-1,1],[1,1,1],[-1,1,1]],
            "facets": [[0,2,1],[0,3,2],[4,5,6],[4,6,7],[0,1,5],[0,5,4],[2,3,7],[2,7,6],[1,2,6],[1,6,5],[0,4,7],[0,7,3],[0,1,99]],
            "volume": 8.0,
            "slice": {"normal": [0,1,0], "u": [1,0,0], "v": [0,0,1], "vertices": [[-1,0,-1],[1,0,-1],[1,0,1],[-1,0,1]]}
        })
    }

    #[test]
    fn reads_every_slice_shape_and_drops_bad_facets() {
        let p = PolytopeData::from_json(&cube());
        assert_eq!((p.vertices.len(), p.facets.len()), (8, 12));
        assert_eq!(
            p.slice,
            vec![[-1.0, -1.0], [1.0, -1.0], [1.0, 1.0], [-1.0, 1.0]]
        );
        let planar = PolytopeData::from_json(&json!({"slice": {"planar": [[0,1],[1,0],[0,0]]}}));
        assert_eq!(planar.slice.len(), 3);
        let list = PolytopeData::from_json(&json!({"slice": [[0,1],[1,0],[0,"x"]]}));
        assert_eq!(list.slice.len(), 2);
        assert_eq!(
            PolytopeData::from_json(&json!(null)),
            PolytopeData::default()
        );
    }

    #[test]
    fn draws_facets_and_the_slice() {
        let p = PolytopeData::from_json(&cube());
        let mut svg = Svg::new(800, 400);
        let area = svg.full();
        draw(&mut svg, area, &p);
        let doc = svg.finish();
        assert_eq!(doc.matches(r##"stroke="#1b3a5c""##).count(), 12);
        assert!(doc.contains("volume 8 N³") && doc.contains("planar slice"));
        let mut svg = Svg::new(300, 300);
        draw(&mut svg, area, &PolytopeData::default());
    }
}
