//! Figures of an `activation_samples` task: every muscle's sampled marginal as a
//! histogram strip inside its feasible [lower, upper] bar (one chart), the
//! correlation heatmap, and the cost histograms with the min-sum-of-squares
//! optimum marked.

use serde_json::Value;

use super::colour::Scale;
use super::svg::{Anchor, Rect, Svg};

/// A histogram: bin edges (one more than counts) and counts.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Histogram {
    pub edges: Vec<f64>,
    pub counts: Vec<f64>,
}

/// The parts of a task result the figures draw.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct SampleData {
    pub muscles: Vec<String>,
    pub lower: Vec<f64>,
    pub upper: Vec<f64>,
    pub median: Vec<f64>,
    pub optimum: Vec<f64>,
    pub histograms: Vec<Histogram>,
    /// n x n, NaN for a fixed muscle.
    pub correlation: Vec<Vec<f64>>,
    /// (name, histogram, the optimum's value) per cost.
    pub costs: Vec<(String, Histogram, f64)>,
}

fn floats(v: &Value) -> Vec<f64> {
    v.as_array()
        .map(|a| a.iter().map(|x| x.as_f64().unwrap_or(f64::NAN)).collect())
        .unwrap_or_default()
}

fn histogram(edges: &Value, counts: &Value) -> Histogram {
    Histogram {
        edges: floats(edges),
        counts: floats(counts),
    }
}

impl SampleData {
    /// Reads one sampled task object of a result.
    pub fn from_json(t: &Value) -> SampleData {
        let n = t["muscles"].as_array().map_or(0, Vec::len);
        SampleData {
            muscles: t["muscles"]
                .as_array()
                .map(|a| {
                    a.iter()
                        .filter_map(|m| m.as_str().map(String::from))
                        .collect()
                })
                .unwrap_or_default(),
            lower: floats(&t["lower"]),
            upper: floats(&t["upper"]),
            median: floats(&t["quantiles"]["p50"]),
            optimum: floats(&t["optimum"]["activation"]),
            histograms: (0..n)
                .map(|j| histogram(&t["histogram"]["edges"][j], &t["histogram"]["counts"][j]))
                .collect(),
            correlation: t["correlation"]
                .as_array()
                .map(|rows| rows.iter().map(floats).collect())
                .unwrap_or_default(),
            costs: [
                ("sum", "Σ a"),
                ("sum_sq", "Σ a²"),
                ("sum_cube", "Σ a³"),
                ("max", "max a"),
            ]
            .iter()
            .map(|(key, label)| {
                let c = &t["costs"][*key];
                (
                    label.to_string(),
                    histogram(&c["histogram"]["edges"], &c["histogram"]["counts"]),
                    c["at_optimum"].as_f64().unwrap_or(f64::NAN),
                )
            })
            .collect(),
        }
    }
}

/// One row per muscle on a common 0..1 activation axis: the grey feasible bar
/// [lower, upper], the histogram strip of the samples inside it (bar heights
/// relative to the muscle's fullest bin), the median (black tick) and the
/// min-sum-of-squares optimum (red diamond).
pub fn marginals(svg: &mut Svg, area: Rect, d: &SampleData) {
    let fs = svg.font_size();
    let plot = area.inset(fs * 7.0, fs * 0.5, fs * 1.5, fs * 3.4);
    let n = d.muscles.len().max(1);
    let row_h = plot.h / n as f64;
    let x = |v: f64| plot.x + v.clamp(0.0, 1.0) * plot.w;
    for (j, name) in d.muscles.iter().enumerate() {
        let y0 = plot.y + j as f64 * row_h;
        let (lo, hi) = (d.lower[j], d.upper[j]);
        svg.text(
            plot.x - fs * 0.4,
            y0 + row_h * 0.7,
            (row_h * 0.8).min(fs * 0.85),
            Anchor::End,
            name,
        );
        svg.rect(
            Rect::new(
                x(lo),
                y0 + row_h * 0.1,
                (x(hi) - x(lo)).max(1.0),
                row_h * 0.8,
            ),
            "#e4e4e4",
            None,
        );
        let h = &d.histograms[j];
        let peak = h.counts.iter().copied().fold(0.0, f64::max);
        if peak > 0.0 {
            let cells: Vec<(Rect, String)> = h
                .counts
                .iter()
                .enumerate()
                .filter(|(_, c)| **c > 0.0)
                .map(|(b, c)| {
                    let (e0, e1) = (h.edges[b], h.edges[b + 1]);
                    let bh = row_h * 0.8 * c / peak;
                    (
                        Rect::new(x(e0), y0 + row_h * 0.9 - bh, (x(e1) - x(e0)).max(0.5), bh),
                        "#4393c3".to_string(),
                    )
                })
                .collect();
            svg.cells(&cells);
        }
        if let Some(&m) = d.median.get(j) {
            svg.line(
                &[(x(m), y0 + row_h * 0.05), (x(m), y0 + row_h * 0.95)],
                "#111111",
                1.2,
                None,
            );
        }
        if let Some(&o) = d.optimum.get(j) {
            let (cx, cy, r) = (x(o), y0 + row_h * 0.5, (row_h * 0.3).min(fs * 0.4));
            svg.path(
                &[(cx, cy - r), (cx + r, cy), (cx, cy + r), (cx - r, cy)],
                true,
                "#b2182b",
                None,
                None,
            );
        }
    }
    svg.rect(plot, "none", Some(("#888888", 0.6)));
    svg.x_axis(
        plot,
        (0.0, 1.0),
        5,
        "activation (grey: feasible range; blue: samples; black: median; red: min Σa² optimum)",
    );
}

/// The n x n correlation matrix on a red (-1) to blue (+1) scale.
pub fn correlation(svg: &mut Svg, area: Rect, d: &SampleData) {
    let fs = svg.font_size();
    let n = d.muscles.len().max(1);
    let side = (area.w - fs * 12.0).min(area.h - fs * 7.0).max(10.0);
    let plot = Rect::new(area.x + fs * 7.0, area.y + fs * 0.5, side, side);
    let cell = side / n as f64;
    let scale = Scale::symmetric(1.0, "correlation");
    let mut cells = vec![];
    for (i, row) in d.correlation.iter().enumerate() {
        for (j, &r) in row.iter().enumerate() {
            cells.push((
                Rect::new(
                    plot.x + j as f64 * cell,
                    plot.y + i as f64 * cell,
                    cell,
                    cell,
                ),
                scale.colour(r).hex(),
            ));
        }
    }
    svg.cells(&cells);
    let label = (cell * 0.9).min(fs * 0.8);
    for (i, name) in d.muscles.iter().enumerate() {
        svg.text(
            plot.x - fs * 0.3,
            plot.y + (i as f64 + 0.75) * cell,
            label,
            Anchor::End,
            name,
        );
        let (tx, ty) = (plot.x + (i as f64 + 0.7) * cell, plot.y + plot.h + fs * 0.4);
        svg.text_styled(tx, ty, label, Anchor::End, "#222222", -90.0, name);
    }
    svg.rect(plot, "none", Some(("#888888", 0.6)));
    svg.colour_bar(
        Rect::new(plot.x + plot.w + fs, plot.y, fs * 4.5, plot.h),
        &scale,
    );
}

/// One histogram per cost with the optimum's value as a dashed red line.
pub fn costs(svg: &mut Svg, area: Rect, d: &SampleData) {
    let fs = svg.font_size();
    let k = d.costs.len().max(1);
    let cols = if k > 2 { 2 } else { k };
    let rows = k.div_ceil(cols);
    for (i, (label, h, opt)) in d.costs.iter().enumerate() {
        let cell = area.cell(rows, cols, i / cols, i % cols);
        let plot = cell.inset(fs * 3.0, fs * 1.6, fs * 1.2, fs * 3.4);
        svg.text(
            plot.x + plot.w / 2.0,
            cell.y + fs * 1.1,
            fs,
            Anchor::Middle,
            label,
        );
        let (lo, hi) = (
            h.edges.first().copied().unwrap_or(0.0),
            h.edges.last().copied().unwrap_or(1.0),
        );
        let span = (hi - lo).max(f64::MIN_POSITIVE);
        let x = |v: f64| plot.x + (v - lo) / span * plot.w;
        let peak = h.counts.iter().copied().fold(0.0, f64::max).max(1.0);
        let bars: Vec<(Rect, String)> = h
            .counts
            .iter()
            .enumerate()
            .map(|(b, c)| {
                let bh = plot.h * c / peak;
                (
                    Rect::new(
                        x(h.edges[b]),
                        plot.y + plot.h - bh,
                        (x(h.edges[b + 1]) - x(h.edges[b])).max(0.5),
                        bh,
                    ),
                    "#92c5de".to_string(),
                )
            })
            .collect();
        svg.cells(&bars);
        svg.rect(plot, "none", Some(("#888888", 0.6)));
        if opt.is_finite() {
            svg.line(
                &[(x(*opt), plot.y), (x(*opt), plot.y + plot.h)],
                "#b2182b",
                1.8,
                Some("5 3"),
            );
        }
        svg.x_axis(
            plot,
            (lo, hi),
            5,
            "cost over the samples (red: min Σa² optimum)",
        );
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    fn task() -> Value {
        json!({
            "muscles": ["a", "b"], "lower": [0.1, 0.0], "upper": [0.9, 0.5],
            "quantiles": {"p50": [0.5, 0.2]}, "optimum": {"activation": [0.3, 0.1]},
            "histogram": {"edges": [[0.1, 0.5, 0.9], [0.0, 0.25, 0.5]], "counts": [[3, 1], [0, 4]]},
            "correlation": [[1.0, -0.5], [-0.5, 1.0]],
            "costs": {"sum": {"histogram": {"edges": [0.0, 1.0], "counts": [4]}, "at_optimum": 0.4}},
        })
    }

    #[test]
    fn marginal_strips_sit_inside_the_feasible_bars() {
        let d = SampleData::from_json(&task());
        let mut svg = Svg::new(600, 300);
        let area = svg.full();
        marginals(&mut svg, area, &d);
        let doc = svg.finish();
        // Two grey bars, three non-empty histogram bins, two optimum diamonds.
        assert_eq!(doc.matches(r##"fill="#e4e4e4""##).count(), 2);
        assert_eq!(doc.matches(r##"fill="#4393c3""##).count(), 3);
        assert_eq!(doc.matches(r##"fill="#b2182b""##).count(), 2);
        let mut svg = Svg::new(600, 600);
        correlation(&mut svg, Svg::new(600, 600).full(), &d);
        let doc = svg.finish();
        // -0.5 on the red-white-blue scale is a red tint, +1 the darkest blue.
        assert!(doc.contains(&Scale::symmetric(1.0, "").colour(-0.5).hex()));
        assert!(doc.contains(&Scale::symmetric(1.0, "").colour(1.0).hex()));
    }
}
