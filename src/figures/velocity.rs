//! Fibre-velocity figures (the paper's Figure 7) from a `fiber_velocity` result
//! (docs/api.md): the muscles x intervals heatmap with the cells beyond the
//! threshold outlined, and per-muscle traces with the Monte Carlo 5-95 % band
//! and dashed threshold lines.

use serde_json::Value;

use super::colour::{Scale, finite_max, tick_label};
use super::svg::{Anchor, Rect, Svg};
use crate::model::fields::Invalid;
use crate::velocity::DEFAULT_THRESHOLD;

/// The Monte Carlo summary of one muscle (5th and 95th percentiles).
#[derive(Debug, Clone, PartialEq)]
pub struct Band {
    pub p05: Vec<f64>,
    pub p95: Vec<f64>,
}

/// One muscle's series.
#[derive(Debug, Clone, PartialEq)]
pub struct Series {
    pub muscle: String,
    pub nominal: Vec<f64>,
    pub band: Option<Band>,
}

impl Series {
    /// The interval k and value v of the largest |nominal velocity| (the first
    /// of equals; NaN intervals skipped), None when no interval is finite.
    pub fn peak(&self) -> Option<(usize, f64)> {
        self.nominal
            .iter()
            .enumerate()
            .filter(|(_, v)| v.is_finite())
            .fold(None, |best: Option<(usize, f64)>, (k, &v)| match best {
                Some((_, b)) if b.abs() >= v.abs() => best,
                _ => Some((k, v)),
            })
    }
}

/// Colour of the peak marker (Okabe-Ito vermillion, apart from the blues).
pub const PEAK_COLOUR: &str = "#d55e00";

/// The parts of a `fiber_velocity` result the figures draw.
#[derive(Debug, Clone, PartialEq)]
pub struct Velocities {
    pub time_s: Vec<f64>,
    pub threshold: f64,
    pub series: Vec<Series>,
}

fn floats(v: &Value) -> Vec<f64> {
    v.as_array()
        .map(|a| a.iter().map(|x| x.as_f64().unwrap_or(f64::NAN)).collect())
        .unwrap_or_default()
}

impl Velocities {
    /// Reads a result; `muscles` narrows to those (unknown ones are a 422 on `?muscles`).
    pub fn from_json(result: &Value, muscles: Option<&[String]>) -> Result<Velocities, Invalid> {
        let all: Vec<String> = result["muscles"]
            .as_array()
            .map(|a| {
                a.iter()
                    .filter_map(|m| m.as_str().map(String::from))
                    .collect()
            })
            .unwrap_or_default();
        let picked: Vec<String> = match muscles {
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
        let time_s = floats(&result["time_s"]);
        let threshold = result["threshold"]
            .as_f64()
            .filter(|t| t.is_finite() && *t > 0.0)
            .unwrap_or(DEFAULT_THRESHOLD);
        let series = picked
            .into_iter()
            .map(|m| {
                let mc = &result["monte_carlo"][&m];
                let band = (mc.is_object()).then(|| Band {
                    p05: floats(&mc["p05"]),
                    p95: floats(&mc["p95"]),
                });
                Series {
                    nominal: floats(&result["nominal"][&m]),
                    band,
                    muscle: m,
                }
            })
            .collect();
        Ok(Velocities {
            time_s,
            threshold,
            series,
        })
    }

    /// Number of intervals drawn (the longest series or the time axis).
    fn intervals(&self) -> usize {
        self.series
            .iter()
            .map(|s| s.nominal.len())
            .chain([self.time_s.len()])
            .max()
            .unwrap_or(0)
    }

    /// Time of interval `k` in s, as the dashboard's plots give it (its index
    /// when the result has no time axis).
    fn time_at(&self, k: usize) -> f64 {
        self.time_s.get(k).copied().unwrap_or(k as f64)
    }
}

const UNIT: &str = "fibre lengths/s";

/// The heatmap of the paper's Figure 7 (top): one row per muscle, one column per
/// interval, red lengthening (v > 0) / blue shortening as in every diverging
/// scale of the service and dashboard, cells beyond +-threshold outlined.
pub fn heatmap(svg: &mut Svg, area: Rect, v: &Velocities) {
    let fs = svg.font_size();
    let longest = v
        .series
        .iter()
        .map(|s| s.muscle.chars().count())
        .max()
        .unwrap_or(4);
    let left = (longest as f64 * fs * 0.62 + fs).min(area.w * 0.3);
    let plot = area.inset(left, fs * 0.3, fs * 6.0, fs * 3.2);
    let bound = finite_max(
        v.series
            .iter()
            .flat_map(|s| s.nominal.iter().map(|x| x.abs())),
    )
    .unwrap_or(0.0)
    .max(v.threshold);
    let scale = Scale::symmetric(bound, format!("normalised fibre velocity ({UNIT})"));
    let (rows, cols) = (v.series.len().max(1), v.intervals().max(1));
    let mut cells = Vec::new();
    let mut beyond = Vec::new();
    for (r, s) in v.series.iter().enumerate() {
        let ty = plot.cell(rows, 1, r, 0);
        svg.text(
            plot.x - fs * 0.4,
            ty.y + ty.h / 2.0 + fs * 0.35,
            fs.min(ty.h),
            Anchor::End,
            &s.muscle,
        );
        for (c, x) in s.nominal.iter().enumerate() {
            let cell = plot.cell(rows, cols, r, c);
            cells.push((
                Rect::new(cell.x, cell.y, cell.w + 0.4, cell.h + 0.4),
                scale.colour(*x).hex(),
            ));
            if x.abs() > v.threshold {
                beyond.push(cell);
            }
        }
    }
    svg.cells(&cells);
    for cell in beyond {
        svg.rect(
            cell.inset(0.6, 0.6, 0.6, 0.6),
            "none",
            Some(("#000000", 1.2)),
        );
    }
    svg.rect(plot, "none", Some(("#333333", 0.8)));
    time_axis(svg, plot, v);
    let bar = Rect::new(plot.x + plot.w + fs * 0.5, plot.y, fs * 5.5, plot.h);
    svg.colour_bar(bar, &scale);
}

/// A time axis (s) under `plot`, whose columns are the intervals: the ticks
/// run from the centre of the first column to the centre of the last.
fn time_axis(svg: &mut Svg, plot: Rect, v: &Velocities) {
    let n = v.intervals().max(1) as f64;
    let (t0, t1) = (v.time_at(0), v.time_at(v.intervals().saturating_sub(1)));
    let centres = Rect::new(
        plot.x + plot.w * 0.5 / n,
        plot.y,
        plot.w * (n - 1.0) / n,
        plot.h,
    );
    let label = if v.time_s.is_empty() {
        "interval"
    } else {
        "time (s)"
    };
    svg.x_axis(centres, (t0, t1), 6, label);
}

/// The traces of the paper's Figure 7 (bottom): one small panel per muscle with
/// the nominal velocity, the Monte Carlo 5-95 % band and dashed +-threshold lines.
pub fn traces(svg: &mut Svg, area: Rect, v: &Velocities) {
    let fs = svg.font_size();
    let n = v.series.len().max(1);
    let cols = ((n as f64 * area.w / area.h.max(1.0) / 2.0).sqrt().ceil() as usize).clamp(1, n);
    let rows = n.div_ceil(cols);
    let ymax = finite_max(v.series.iter().flat_map(|s| {
        let band = s.band.iter().flat_map(|b| b.p05.iter().chain(&b.p95));
        s.nominal.iter().chain(band).map(|x| x.abs())
    }))
    .unwrap_or(0.0)
    .max(v.threshold)
        * 1.1;
    let steps = v.intervals().max(2) - 1;
    let grid = area.inset(fs * 3.5, 0.0, fs * 0.5, fs * 2.0);
    for (i, s) in v.series.iter().enumerate() {
        let cell = grid.cell(rows, cols, i / cols, i % cols);
        let tfs = fs.min(cell.h / 6.0).max(6.0);
        let plot = cell.inset(fs * 0.4, tfs * 1.4, fs * 0.4, fs * 0.4);
        let px = |k: usize, y: f64| {
            (
                plot.x + plot.w * k as f64 / steps as f64,
                plot.y + plot.h * (1.0 - (y.clamp(-ymax, ymax) + ymax) / (2.0 * ymax)),
            )
        };
        svg.rect(plot, "#fafafa", Some(("#999999", 0.6)));
        if let Some(b) = &s.band {
            let mut poly: Vec<_> = b
                .p95
                .iter()
                .enumerate()
                .filter(|(_, y)| y.is_finite())
                .map(|(k, y)| px(k, *y))
                .collect();
            poly.extend(
                b.p05
                    .iter()
                    .enumerate()
                    .rev()
                    .filter(|(_, y)| y.is_finite())
                    .map(|(k, y)| px(k, *y)),
            );
            svg.path(&poly, true, "#9ecae1", None, None);
        }
        for t in [v.threshold, -v.threshold] {
            let (a, b) = (px(0, t), px(steps, t));
            svg.line(&[a, b], "#444444", 0.8, Some("4 3"));
        }
        let (a, b) = (px(0, 0.0), px(steps, 0.0));
        svg.line(&[a, b], "#cccccc", 0.6, None);
        let line: Vec<_> = s
            .nominal
            .iter()
            .enumerate()
            .filter(|(_, y)| y.is_finite())
            .map(|(k, y)| px(k, *y))
            .collect();
        svg.line(&line, "#08519c", 1.4, None);
        // The peak |v|: a dotted vertical at its interval, a dot at its value.
        if let Some((k, peak)) = s.peak() {
            let (x, y) = px(k, peak);
            svg.line(
                &[(x, plot.y), (x, plot.y + plot.h)],
                PEAK_COLOUR,
                0.8,
                Some("2 2"),
            );
            svg.circle((x, y), (fs * 0.3).max(2.0), PEAK_COLOUR, None);
            svg.text_styled(
                plot.x + plot.w - fs * 0.3,
                cell.y + tfs * 1.05,
                tfs * 0.85,
                Anchor::End,
                PEAK_COLOUR,
                0.0,
                &format!("peak {peak:.2} at {} s", tick_label(v.time_at(k))),
            );
        }
        svg.text(
            plot.x + fs * 0.3,
            cell.y + tfs * 1.05,
            tfs,
            Anchor::Start,
            &s.muscle,
        );
        if i % cols == 0 {
            for y in [ymax.floor(), 0.0, -ymax.floor()] {
                let (_, py) = px(0, y);
                svg.text(
                    plot.x - fs * 0.2,
                    py + fs * 0.3,
                    fs * 0.75,
                    Anchor::End,
                    &tick_label(y),
                );
            }
        }
    }
    let legend = format!(
        "nominal (line), Monte Carlo 5–95 % (band), ±{} {UNIT} (dashed), largest |v| (dot); x: {}",
        tick_label(v.threshold),
        if v.time_s.is_empty() {
            "interval".to_string()
        } else {
            format!(
                "{}–{} s",
                tick_label(v.time_at(0)),
                tick_label(v.time_at(steps))
            )
        }
    );
    svg.text(
        area.x + area.w / 2.0,
        area.y + area.h - fs * 0.5,
        fs * 0.85,
        Anchor::Middle,
        &legend,
    );
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    pub fn sample() -> Value {
        json!({
            "muscles": ["delt", "bic"],
            "time_s": [0.005, 0.015, 0.025],
            "nominal": {"delt": [1.0, -6.0, 2.0], "bic": [7.5, 0.0, null]},
            "monte_carlo": {"delt": {"min": [0,0,0], "max": [1,1,1], "mean": [1,-6,2], "p05": [0.5, -7.0, 1.0], "p95": [1.5, -5.0, 3.0]}},
            "exceeding": [{"muscle": "delt", "peak": -6.0, "interval": 1}],
            "threshold": 5.0
        })
    }

    #[test]
    fn reads_results_and_narrows_by_muscle() {
        let v = Velocities::from_json(&sample(), None).unwrap();
        assert_eq!(v.series.len(), 2);
        assert_eq!(v.series[0].band.as_ref().unwrap().p95[2], 3.0);
        assert!(v.series[1].band.is_none());
        assert!(v.series[1].nominal[2].is_nan());
        let one = Velocities::from_json(&sample(), Some(&["bic".into()])).unwrap();
        assert_eq!(one.series[0].muscle, "bic");
        let e = Velocities::from_json(&sample(), Some(&["sol".into()])).unwrap_err();
        assert_eq!(e.0[0].path, "?muscles");
        // Garbage in: an empty figure, not a panic.
        let empty = Velocities::from_json(&json!({"muscles": 3}), None).unwrap();
        assert!(empty.series.is_empty());
    }

    #[test]
    fn heatmap_outlines_exactly_the_cells_beyond_threshold() {
        let v = Velocities::from_json(&sample(), None).unwrap();
        let mut svg = Svg::new(600, 300);
        let area = svg.full();
        heatmap(&mut svg, area, &v);
        let doc = svg.finish();
        assert_eq!(
            doc.matches(r##"fill="none" stroke="#000000""##).count(),
            2,
            "-6 and 7.5"
        );
        assert!(doc.contains(">delt</text>") && doc.contains(">time (s)</text>"));
        let mut svg = Svg::new(600, 300);
        traces(&mut svg, area, &v);
        let doc = svg.finish();
        assert_eq!(
            doc.matches("stroke-dasharray=\"4 3\"").count(),
            4,
            "two lines per panel"
        );
        assert_eq!(doc.matches(r##"fill="#9ecae1""##).count(), 1, "one band");
        // One peak marker per panel: delt's -6 at 15 ms, bic's 7.5 at 5 ms (in s).
        assert_eq!(v.series[0].peak(), Some((1, -6.0)));
        assert_eq!(v.series[1].peak(), Some((0, 7.5)));
        assert_eq!(doc.matches("<circle ").count(), 2);
        assert!(
            doc.contains(">peak -6.00 at 0.015 s</text>")
                && doc.contains(">peak 7.50 at 0.005 s</text>")
        );
        let mut svg = Svg::new(200, 100);
        traces(
            &mut svg,
            area,
            &Velocities::from_json(&json!({}), None).unwrap(),
        );
    }
}
