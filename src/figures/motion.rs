//! Figures of a `motion_feasibility` result: each muscle's feasible
//! activation range over time as a band with the static optimum as a line
//! (one small panel per muscle), the task's capacity over time with the
//! line at 1 (frames below it are infeasible), and the frames x muscles map
//! of the muscles each frame needs (lower bound above the muscle's floor).

use serde_json::Value;

use super::colour::{finite_max, tick_label};
use super::svg::{Anchor, Rect, Svg};
use crate::model::fields::Invalid;

/// The parts of a `motion_feasibility` result the figures draw.
#[derive(Debug, Clone, PartialEq)]
pub struct Redundancy {
    pub time_s: Vec<f64>,
    /// Per frame; NaN where unbounded.
    pub capacity: Vec<f64>,
    /// The optimum's p (sum a^p).
    pub exponent: f64,
    pub muscles: Vec<MuscleSeries>,
}

/// One muscle's range and optimum per frame, NaN where null.
#[derive(Debug, Clone, PartialEq)]
pub struct MuscleSeries {
    pub name: String,
    /// Its lower activation limit.
    pub floor: f64,
    pub lower: Vec<f64>,
    pub upper: Vec<f64>,
    pub optimum: Vec<f64>,
    /// The uniform samples' 5th, 50th and 95th percentiles per frame (empty
    /// without samples).
    pub p05: Vec<f64>,
    pub p50: Vec<f64>,
    pub p95: Vec<f64>,
}

/// Numbers, NaN for null.
fn floats(v: &Value) -> Vec<f64> {
    (v.as_array().into_iter().flatten())
        .map(|x| x.as_f64().unwrap_or(f64::NAN))
        .collect()
}

impl Redundancy {
    /// Reads a result; `muscles` narrows to those (an unknown one is a 422 on
    /// `?muscles`).
    pub fn from_json(result: &Value, muscles: Option<&[String]>) -> Result<Redundancy, Invalid> {
        let all: Vec<String> = (result["muscles"].as_array().into_iter().flatten())
            .filter_map(|m| m.as_str().map(String::from))
            .collect();
        let picked = match muscles {
            None => all.clone(),
            Some(want) => {
                if let Some(bad) = want.iter().find(|m| !all.contains(m)) {
                    return Err(Invalid::one(
                        "?muscles",
                        format!("no muscle {bad:?} in this result; it has {}", all.join(",")),
                    ));
                }
                want.to_vec()
            }
        };
        let muscles = picked
            .into_iter()
            .map(|m| {
                let s = all.iter().position(|x| *x == m).expect("picked from all");
                MuscleSeries {
                    name: m,
                    floor: result["activation_floor"][s].as_f64().unwrap_or(0.0),
                    lower: floats(&result["lower"][s]),
                    upper: floats(&result["upper"][s]),
                    optimum: floats(&result["optimum"][s]),
                    p05: floats(&result["samples"]["p05"][s]),
                    p50: floats(&result["samples"]["p50"][s]),
                    p95: floats(&result["samples"]["p95"][s]),
                }
            })
            .collect();
        Ok(Redundancy {
            time_s: floats(&result["time_s"]),
            capacity: floats(&result["capacity"]),
            exponent: result["exponent"].as_f64().unwrap_or(2.0),
            muscles,
        })
    }

    /// x of frame k in `plot`: by time, from the first frame to the last.
    fn x(&self, plot: Rect, k: usize) -> f64 {
        let (t0, t1) = (self.time_s[0], self.time_s[self.time_s.len() - 1]);
        let span = (t1 - t0).max(f64::MIN_POSITIVE);
        plot.x + plot.w * (self.time_s[k] - t0) / span
    }

    fn time_label(&self) -> String {
        match (self.time_s.first(), self.time_s.last()) {
            (Some(a), Some(b)) => format!("x: time {}–{} s", tick_label(*a), tick_label(*b)),
            _ => "x: time".into(),
        }
    }
}

/// The runs of consecutive frames where every value of `ys` is finite.
pub(super) fn runs<'a>(
    n: usize,
    ys: &'a [&'a [f64]],
) -> impl Iterator<Item = std::ops::Range<usize>> + 'a {
    let ok = move |k: usize| ys.iter().all(|y| y.get(k).is_some_and(|v| v.is_finite()));
    let mut k = 0;
    std::iter::from_fn(move || {
        while k < n && !ok(k) {
            k += 1;
        }
        (k < n).then(|| {
            let start = k;
            while k < n && ok(k) {
                k += 1;
            }
            start..k
        })
    })
}

/// One panel per muscle: the band [lower, upper] (light) over time and the
/// optimum (dark line), activation 0 to 1; gaps where a frame is infeasible.
/// With samples, their 5-95 % band (mid tone) inside the range and their
/// median (dashed orange).
pub fn ranges(svg: &mut Svg, area: Rect, d: &Redundancy) {
    let fs = svg.font_size();
    let n = d.muscles.len().max(1);
    let cols = ((n as f64 * area.w / area.h.max(1.0) / 2.0).sqrt().ceil() as usize).clamp(1, n);
    let rows = n.div_ceil(cols);
    let grid = area.inset(fs * 2.5, 0.0, fs * 0.5, fs * 2.0);
    let frames = d.time_s.len();
    for (i, m) in d.muscles.iter().enumerate() {
        let (lower, upper, optimum) = (&m.lower, &m.upper, &m.optimum);
        let cell = grid.cell(rows, cols, i / cols, i % cols);
        let tfs = fs.min(cell.h / 6.0).max(6.0);
        let plot = cell.inset(fs * 0.4, tfs * 1.4, fs * 0.4, fs * 0.4);
        let px = |k: usize, y: f64| (d.x(plot, k), plot.y + plot.h * (1.0 - y.clamp(0.0, 1.0)));
        svg.rect(plot, "#fafafa", Some(("#999999", 0.6)));
        band(svg, frames, (lower, upper), "#9ecae1", &px);
        band(svg, frames, (&m.p05, &m.p95), "#6baed6", &px);
        for r in runs(frames, &[&m.p50]) {
            let line: Vec<_> = r.map(|k| px(k, m.p50[k])).collect();
            svg.line(&line, "#d55e00", 1.2, Some("4 2"));
        }
        for r in runs(frames, &[optimum]) {
            let line: Vec<_> = r.map(|k| px(k, optimum[k])).collect();
            svg.line(&line, "#08519c", 1.4, None);
        }
        svg.text(
            plot.x + fs * 0.3,
            cell.y + tfs * 1.05,
            tfs,
            Anchor::Start,
            &m.name,
        );
        if i % cols == 0 {
            for y in [0.0, 1.0] {
                let (_, py) = px(0, y);
                let label = tick_label(y);
                svg.text(
                    plot.x - fs * 0.2,
                    py + fs * 0.3,
                    fs * 0.75,
                    Anchor::End,
                    &label,
                );
            }
        }
    }
    let sampled = d
        .muscles
        .iter()
        .any(|m| m.p50.iter().any(|v| v.is_finite()));
    let legend = format!(
        "feasible activation range (band), {}static optimum min Σa^{} (line); y: activation 0–1; {}",
        if sampled {
            "uniform samples' 5–95 % (darker band) and median (dashed), "
        } else {
            ""
        },
        tick_label(d.exponent),
        d.time_label()
    );
    let (x, y) = (area.x + area.w / 2.0, area.y + area.h - fs * 0.5);
    svg.text(x, y, fs * 0.85, Anchor::Middle, &legend);
}

/// The band between `lo` and `hi` over the runs of frames where both are
/// finite (a line where a run is one frame).
fn band(
    svg: &mut Svg,
    frames: usize,
    (lo, hi): (&[f64], &[f64]),
    fill: &str,
    px: &dyn Fn(usize, f64) -> (f64, f64),
) {
    for r in runs(frames, &[lo, hi]) {
        let mut poly: Vec<_> = r.clone().map(|k| px(k, hi[k])).collect();
        poly.extend(r.rev().map(|k| px(k, lo[k])));
        if poly.len() == 2 {
            svg.line(&poly, fill, 2.0, None);
        } else {
            svg.path(&poly, true, fill, None, None);
        }
    }
}

/// The capacity over time (line and dots; unbounded frames left out) with
/// the dashed line at 1: below it the muscles cannot produce the task. The
/// y label, the time axis and the legend are sized to stay inside the figure.
pub fn capacity(svg: &mut Svg, area: Rect, d: &Redundancy) {
    let fs = svg.font_size();
    let plot = area.inset(fs * 4.5, fs, fs, fs * 4.6);
    let ymax = finite_max(d.capacity.iter().copied())
        .unwrap_or(1.0)
        .max(1.0)
        * 1.1;
    let px = |k: usize, y: f64| {
        (
            d.x(plot, k),
            plot.y + plot.h * (1.0 - y.clamp(0.0, ymax) / ymax),
        )
    };
    svg.rect(plot, "#fafafa", Some(("#999999", 0.6)));
    let one = [(plot.x, px(0, 1.0).1), (plot.x + plot.w, px(0, 1.0).1)];
    svg.line(&one, "#d55e00", 1.0, Some("5 3"));
    for r in runs(d.time_s.len(), &[&d.capacity]) {
        let line: Vec<_> = r.clone().map(|k| px(k, d.capacity[k])).collect();
        svg.line(&line, "#08519c", 1.4, None);
        for k in r {
            let fill = if d.capacity[k] >= 1.0 {
                "#08519c"
            } else {
                "#d55e00"
            };
            svg.circle(px(k, d.capacity[k]), (fs * 0.25).max(1.5), fill, None);
        }
    }
    for y in [0.0, 1.0, ymax / 1.1] {
        let (_, py) = px(0, y);
        svg.text(
            plot.x - fs * 0.3,
            py + fs * 0.3,
            fs * 0.8,
            Anchor::End,
            &tick_label(y),
        );
    }
    let ylabel = "capacity (× task)";
    let yfs = fitted(fs * 0.9, plot.h, ylabel);
    let (yx, yy) = (area.x + yfs * 1.1, plot.y + plot.h / 2.0);
    svg.text_styled(yx, yy, yfs, Anchor::Middle, "#222222", -90.0, ylabel);
    if let (Some(&t0), Some(&t1)) = (d.time_s.first(), d.time_s.last()) {
        svg.x_axis(plot, (t0, t1), 6, "time (s)");
    }
    let legend = "dots below the dashed 1: frames where the muscles cannot produce the task";
    let lfs = fitted(fs * 0.8, area.w - fs, legend);
    let (x, y) = (area.x + area.w / 2.0, area.y + area.h - lfs * 0.4);
    svg.text(x, y, lfs, Anchor::Middle, legend);
}

/// The font size, at most `size`, at which `text` spans at most `length`
/// pixels (DejaVu Sans averages about 0.56 em per character).
fn fitted(size: f64, length: f64, text: &str) -> f64 {
    size.min(length / (0.56 * text.chars().count() as f64))
}

/// A muscle is needed at a frame when its lower bound exceeds its floor by
/// more than this: no pattern that produces the task leaves it at its minimum.
pub const NEEDED_MARGIN: f64 = 1e-6;

/// Fill of a needed cell, of one that is not, and of a frame without ranges.
pub const NEEDED_FILL: &str = "#08519c";
const SPARE_FILL: &str = "#f4f4f4";
const NO_RANGE_FILL: &str = "#bbbbbb";

/// Whether `m` is needed at frame k: Some(lower_k > floor + [`NEEDED_MARGIN`]),
/// None where the frame has no range.
pub fn needed_at(m: &MuscleSeries, k: usize) -> Option<bool> {
    let l = m.lower[k];
    l.is_finite().then_some(l > m.floor + NEEDED_MARGIN)
}

/// One row per muscle, one column per frame: dark where the muscle is
/// needed, light where some pattern leaves it at its floor, grey where the
/// frame is not feasible (no ranges).
pub fn needed(svg: &mut Svg, area: Rect, d: &Redundancy) {
    let fs = svg.font_size();
    let longest = (d.muscles.iter().map(|m| m.name.chars().count()))
        .max()
        .unwrap_or(4);
    let left = (longest as f64 * fs * 0.62 + fs).min(area.w * 0.3);
    let plot = area.inset(left, fs * 0.3, fs, fs * 3.2);
    let (rows, cols) = (d.muscles.len().max(1), d.time_s.len().max(1));
    let mut cells = Vec::new();
    for (r, m) in d.muscles.iter().enumerate() {
        let row = plot.cell(rows, 1, r, 0);
        let label = fs.min(row.h);
        let y = row.y + row.h / 2.0 + label * 0.35;
        svg.text(plot.x - fs * 0.4, y, label, Anchor::End, &m.name);
        for k in 0..d.time_s.len() {
            let fill = match needed_at(m, k) {
                Some(true) => NEEDED_FILL,
                Some(false) => SPARE_FILL,
                None => NO_RANGE_FILL,
            };
            cells.push((plot.cell(rows, cols, r, k), fill.to_string()));
        }
    }
    svg.cells(&cells);
    svg.rect(plot, "none", Some(("#333333", 0.8)));
    let legend = format!(
        "dark: needed (lower bound above the muscle's floor: every pattern producing the task uses it); \
         light: not needed; grey: infeasible frame; {}",
        d.time_label()
    );
    let (x, y) = (area.x + area.w / 2.0, area.y + area.h - fs * 0.8);
    svg.text(x, y, fs * 0.85, Anchor::Middle, &legend);
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    fn sample() -> Value {
        json!({"time_s": [0.0, 0.1, 0.2], "capacity": [2.0, null, 0.5], "muscles": ["a", "b"],
               "lower": [[0.1, 0.0, null], [0.0, 0.0, null]],
               "upper": [[0.9, 1.0, null], [0.5, 1.0, null]],
               "optimum": [[0.3, 0.0, null], [0.2, 0.0, null]],
               "activation_floor": [0.1, 0.0], "exponent": 3.0})
    }

    /// Muscle a sits on its floor 0.1 at frame 0 (not needed) and b above
    /// its floor 0 nowhere; frame 2 has no ranges: no needed cell, four
    /// spare, two grey. Raising b's lower bound at frame 0 makes one needed.
    #[test]
    fn needed_marks_lower_bounds_above_the_floor() {
        let count = |v: &Value| {
            let d = Redundancy::from_json(v, None).unwrap();
            let mut svg = Svg::new(600, 300);
            let area = svg.full();
            needed(&mut svg, area, &d);
            let out = svg.finish();
            [NEEDED_FILL, SPARE_FILL, NO_RANGE_FILL]
                .map(|f| out.matches(&format!("fill=\"{f}\"")).count())
        };
        assert_eq!(count(&sample()), [0, 4, 2]);
        let mut v = sample();
        v["lower"][1][0] = json!(0.25);
        assert_eq!(count(&v), [1, 3, 2]);
        let d = Redundancy::from_json(&v, None).unwrap();
        assert_eq!(d.exponent, 3.0);
        assert_eq!(needed_at(&d.muscles[1], 0), Some(true));
        assert_eq!(needed_at(&d.muscles[1], 2), None);
    }

    #[test]
    fn reads_nulls_as_gaps_and_refuses_unknown_muscles() {
        let d = Redundancy::from_json(&sample(), None).unwrap();
        assert_eq!(d.muscles.len(), 2);
        assert!(d.capacity[1].is_nan() && d.muscles[0].lower[2].is_nan());
        let runs: Vec<_> = runs(3, &[&d.muscles[0].lower]).collect();
        assert_eq!(runs, vec![0..2]);
        let one = Redundancy::from_json(&sample(), Some(&["b".to_string()])).unwrap();
        assert_eq!(one.muscles[0].name, "b");
        let e = Redundancy::from_json(&sample(), Some(&["z".to_string()])).unwrap_err();
        assert_eq!(e.0[0].path, "?muscles");
    }

    /// Every label of the capacity figure, its y label and time axis among
    /// them, lies inside the figure (measured as laid out with the embedded
    /// font) at its default size, small, wide and tall ones.
    #[test]
    fn capacity_labels_lie_inside_the_figure() {
        let d = Redundancy::from_json(&sample(), None).unwrap();
        let heading = crate::figures::svg::Heading {
            title: "Capacity for the task along the motion".into(),
            caption: "demo · job j_0123456789 · 3 frames".into(),
        };
        for (w, h) in [(1000, 450), (360, 200), (2400, 300), (300, 600)] {
            let out = crate::figures::redundancy_figure(&heading, &d, capacity, (w, h));
            let boxes = crate::figures::svg::text_boxes(&out);
            for want in ["capacity (× task)", "time (s)"] {
                assert!(boxes.iter().any(|b| b.0 == want), "{w}x{h}: no {want:?}");
            }
            for (t, [x0, y0, x1, y1]) in boxes {
                assert!(
                    x0 >= 0.0 && y0 >= 0.0 && x1 <= w as f32 && y1 <= h as f32,
                    "{w}x{h}: {t:?} spans ({x0:.1}, {y0:.1})-({x1:.1}, {y1:.1})"
                );
            }
        }
    }

    #[test]
    fn draws_bands_and_the_capacity_line() {
        let d = Redundancy::from_json(&sample(), None).unwrap();
        for draw in [ranges, capacity] {
            let mut svg = Svg::new(800, 500);
            let area = svg.full();
            draw(&mut svg, area, &d);
            let out = svg.finish();
            assert!(out.contains("<path") || out.contains("<polyline"), "{out}");
        }
    }
}
