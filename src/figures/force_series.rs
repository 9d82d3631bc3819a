//! The figure of a `motion_vectormap` result: the maximum endpoint force
//! c_k(d) in chosen directions over the motion's time, one line per
//! direction, with each frame's peak max_d c_k(d) as a dashed line above them.

use super::colour::{ColourMap, finite_max, tick_label};
use super::motion::runs;
use super::svg::{Anchor, Rect, Svg};

/// The series the figure draws: NaN where a frame has no value.
#[derive(Debug, Clone, PartialEq)]
pub struct ForceSeries {
    pub time_s: Vec<f64>,
    /// (label, c_k(d) per frame) per chosen direction.
    pub lines: Vec<(String, Vec<f64>)>,
    /// max_d c_k(d) per frame.
    pub peak: Vec<f64>,
}

/// The lines over time under their legend, force from 0 to the largest peak.
pub fn draw(svg: &mut Svg, area: Rect, d: &ForceSeries) {
    let fs = svg.font_size();
    let legend_rows = d.lines.len().div_ceil(3) as f64 + 1.0;
    let plot = area.inset(fs * 4.0, fs, fs, fs * (3.5 + 1.2 * legend_rows));
    let all = d.peak.iter().chain(d.lines.iter().flat_map(|l| &l.1));
    let ymax = finite_max(all.copied())
        .unwrap_or(1.0)
        .max(f64::MIN_POSITIVE)
        * 1.05;
    let (t0, t1) = match (d.time_s.first(), d.time_s.last()) {
        (Some(&a), Some(&b)) => (a, b),
        _ => (0.0, 1.0),
    };
    let span = (t1 - t0).max(f64::MIN_POSITIVE);
    let px = |k: usize, y: f64| {
        (
            plot.x + plot.w * (d.time_s[k] - t0) / span,
            plot.y + plot.h * (1.0 - y.clamp(0.0, ymax) / ymax),
        )
    };
    svg.rect(plot, "#fafafa", Some(("#999999", 0.6)));
    let n = d.time_s.len();
    let colour = |i: usize| {
        let t = i as f64 / (d.lines.len().max(2) - 1) as f64;
        ColourMap::Viridis.at(0.9 * t).hex()
    };
    for r in runs(n, &[&d.peak]) {
        let line: Vec<_> = r.map(|k| px(k, d.peak[k])).collect();
        svg.line(&line, "#333333", 1.6, Some("6 3"));
    }
    for (i, (_, ys)) in d.lines.iter().enumerate() {
        for r in runs(n, &[ys]) {
            let line: Vec<_> = r.map(|k| px(k, ys[k])).collect();
            match line[..] {
                [p] => svg.circle(p, (fs * 0.25).max(1.5), &colour(i), None),
                _ => svg.line(&line, &colour(i), 1.4, None),
            }
        }
    }
    for y in [0.0, ymax / 2.0, ymax / 1.05] {
        let (_, py) = px(0, y);
        let label = tick_label((y * 10.0).round() / 10.0);
        svg.text(
            plot.x - fs * 0.3,
            py + fs * 0.3,
            fs * 0.8,
            Anchor::End,
            &label,
        );
    }
    svg.x_axis(plot, (t0, t1), 6, "time (s)");
    let row0 = plot.y + plot.h + fs * 4.0;
    let (x, fs8) = (area.x + area.w / 2.0, fs * 0.85);
    svg.text(
        x,
        row0,
        fs8,
        Anchor::Middle,
        "max endpoint force c(d) (N) per direction d; dashed: the frame's peak over all directions",
    );
    for (i, (label, _)) in d.lines.iter().enumerate() {
        let cell = Rect::new(area.x, row0 + fs * 1.2 * (1 + i / 3) as f64, area.w, fs);
        let cx = cell.x + cell.w * (0.15 + 0.3 * (i % 3) as f64);
        svg.line(
            &[(cx, cell.y - fs * 0.3), (cx + fs * 1.5, cell.y - fs * 0.3)],
            &colour(i),
            2.0,
            None,
        );
        svg.text(cx + fs * 1.8, cell.y, fs8, Anchor::Start, label);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn draws_a_line_per_direction_and_the_peak() {
        let d = ForceSeries {
            time_s: vec![0.0, 0.1, 0.2],
            lines: vec![
                ("d0".into(), vec![10.0, f64::NAN, 12.0]),
                ("d1".into(), vec![5.0, 6.0, 7.0]),
            ],
            peak: vec![20.0, 21.0, 22.0],
        };
        let mut svg = Svg::new(800, 500);
        let area = svg.full();
        draw(&mut svg, area, &d);
        let out = svg.finish();
        // d0 breaks at its missing frame into two dots; d1 and the peak are lines.
        assert_eq!(out.matches("<circle").count(), 2, "{out}");
        assert!(out.contains("d1") && out.contains("6 3"), "{out}");
    }
}
