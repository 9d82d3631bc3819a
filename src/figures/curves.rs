//! Exact bound curves of one muscle in one direction (`"alphas": "exact"` jobs):
//! the lower and upper feasible activation over alpha, linear between the
//! parametric LP's breakpoints, with the feasible band between them shaded and
//! the alpha from which the band has closed (redundancy lost) marked.

use super::colour::{nice_ticks, tick_label};
use super::svg::{Anchor, Rect, Svg};

/// A piecewise-linear curve: breakpoints (alpha, activation), alpha ascending.
pub type Curve = Vec<(f64, f64)>;

/// What the figure draws.
#[derive(Debug, Clone, PartialEq)]
pub struct BoundCurves {
    pub lower: Curve,
    pub upper: Curve,
    /// Left end of the alpha axis (the job's `alpha_min`).
    pub alpha_min: f64,
}

/// The curve's value at `a`: linear interpolation between breakpoints, held
/// constant beyond the ends; NaN for an empty curve.
pub fn value_at(c: &[(f64, f64)], a: f64) -> f64 {
    let Some(&(a0, v0)) = c.first() else {
        return f64::NAN;
    };
    if a <= a0 {
        return v0;
    }
    for w in c.windows(2) {
        let ((a0, v0), (a1, v1)) = (w[0], w[1]);
        if a <= a1 {
            return if a1 > a0 {
                v0 + (v1 - v0) * (a - a0) / (a1 - a0)
            } else {
                v1
            };
        }
    }
    c[c.len() - 1].1
}

/// The smallest alpha from which upper - lower <= `tol` up to the last
/// breakpoint, if any: from there the muscle's activation is fixed. Both curves
/// are linear between their merged breakpoints, so testing those is exact.
pub fn collapse_alpha(b: &BoundCurves, tol: f64) -> Option<f64> {
    let mut at: Vec<f64> = b.lower.iter().chain(&b.upper).map(|p| p.0).collect();
    at.sort_by(f64::total_cmp);
    at.dedup();
    let mut from = None;
    for &a in at.iter().rev() {
        if value_at(&b.upper, a) - value_at(&b.lower, a) <= tol {
            from = Some(a);
        } else {
            break;
        }
    }
    from
}

/// Draws the curves in `area`: activation (0..1) up, alpha (alpha_min..1) across.
pub fn draw(svg: &mut Svg, area: Rect, b: &BoundCurves) {
    let fs = svg.font_size();
    let plot = area.inset(fs * 4.0, fs * 0.8, fs * 1.2, fs * 3.2);
    let a0 = b
        .lower
        .iter()
        .chain(&b.upper)
        .map(|p| p.0)
        .fold(b.alpha_min, f64::min)
        .min(1.0 - 1e-9);
    let x = |a: f64| plot.x + plot.w * (a - a0) / (1.0 - a0);
    let y = |v: f64| plot.y + plot.h * (1.0 - v.clamp(0.0, 1.0));
    svg.rect(plot, "#fafafa", Some(("#999999", 0.8)));
    for t in nice_ticks(0.0, 1.0, 5) {
        svg.line(
            &[(plot.x, y(t)), (plot.x + plot.w, y(t))],
            "#e4e4e4",
            0.6,
            None,
        );
        svg.text(
            plot.x - fs * 0.3,
            y(t) + fs * 0.35,
            fs * 0.85,
            Anchor::End,
            &tick_label(t),
        );
    }
    svg.x_axis(plot, (a0, 1.0), 6, "α (fraction of the maximal force)");
    let (lx, ly) = (area.x + fs * 1.1, plot.y + plot.h / 2.0);
    svg.text_styled(lx, ly, fs, Anchor::Middle, "#222222", -90.0, "activation");
    let pts =
        |c: &[(f64, f64)]| -> Vec<(f64, f64)> { c.iter().map(|&(a, v)| (x(a), y(v))).collect() };
    let mut band = pts(&b.upper);
    band.extend(pts(&b.lower).into_iter().rev());
    svg.path(&band, true, "#c6dbef", None, None);
    for (c, colour) in [(&b.lower, "#b2182b"), (&b.upper, "#2166ac")] {
        let p = pts(c);
        svg.line(&p, colour, 2.0, None);
        for &(px, py) in &p {
            svg.rect(Rect::new(px - 2.0, py - 2.0, 4.0, 4.0), colour, None);
        }
    }
    if let Some(a) = collapse_alpha(b, 1e-6).filter(|&a| a < 1.0) {
        svg.line(
            &[(x(a), plot.y), (x(a), plot.y + plot.h)],
            "#333333",
            1.0,
            Some("4 3"),
        );
        svg.text(
            x(a) - fs * 0.3,
            plot.y + fs * 1.1,
            fs * 0.85,
            Anchor::End,
            &format!("fixed from α = {}", tick_label(a)),
        );
    }
    // The key sits under the plot, right of the axis label, clear of the curves.
    let (kx, ky) = (plot.x + plot.w - fs * 11.0, plot.y + plot.h + fs * 2.6);
    for (i, (label, colour)) in [("upper", "#2166ac"), ("lower", "#b2182b")]
        .into_iter()
        .enumerate()
    {
        let x0 = kx + i as f64 * fs * 6.0;
        svg.line(
            &[(x0, ky - fs * 0.3), (x0 + fs * 1.5, ky - fs * 0.3)],
            colour,
            2.0,
            None,
        );
        svg.text(x0 + fs * 1.8, ky, fs * 0.85, Anchor::Start, label);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample() -> BoundCurves {
        // Lower rises from 0 at 0.6 to 0.8 at 1; upper falls from 1 at 0.7 to 0.8 at 0.9.
        BoundCurves {
            lower: vec![(0.5, 0.0), (0.6, 0.0), (1.0, 0.8)],
            upper: vec![(0.5, 1.0), (0.7, 1.0), (0.9, 0.8), (1.0, 0.8)],
            alpha_min: 0.5,
        }
    }

    #[test]
    fn interpolates_between_breakpoints_and_holds_at_the_ends() {
        let c = sample().lower;
        assert_eq!(value_at(&c, 0.4), 0.0);
        assert!((value_at(&c, 0.8) - 0.4).abs() < 1e-12);
        assert_eq!(value_at(&c, 1.2), 0.8);
        assert!(value_at(&[], 0.5).is_nan());
        // A vertical step (repeated alpha) takes the value reached first.
        assert_eq!(value_at(&[(0.5, 0.0), (0.7, 0.2), (0.7, 0.6)], 0.7), 0.2);
    }

    #[test]
    fn the_band_closes_where_lower_meets_upper() {
        // upper - lower at 0.9: 0.8 - 0.6 = 0.2; at 1: 0. Closed only at alpha 1.
        assert_eq!(collapse_alpha(&sample(), 1e-6), Some(1.0));
        let mut b = sample();
        b.lower = vec![(0.5, 0.0), (0.6, 0.0), (0.9, 0.8), (1.0, 0.8)];
        assert_eq!(collapse_alpha(&b, 1e-6), Some(0.9));
        b.upper[3].1 = 0.9;
        assert_eq!(collapse_alpha(&b, 1e-6), None);
    }

    #[test]
    fn draws_both_curves_their_breakpoints_and_the_closing_line() {
        let mut b = sample();
        b.lower = vec![(0.5, 0.0), (0.6, 0.0), (0.9, 0.8), (1.0, 0.8)];
        let mut svg = Svg::new(600, 400);
        let area = svg.full();
        draw(&mut svg, area, &b);
        let doc = svg.finish();
        assert_eq!(
            doc.matches(r##"stroke="#b2182b" stroke-width="2""##)
                .count(),
            2,
            "lower curve and its key"
        );
        assert_eq!(
            doc.matches(r##"fill="#b2182b""##).count(),
            4,
            "one marker per lower breakpoint"
        );
        assert_eq!(
            doc.matches(r##"fill="#2166ac""##).count(),
            4,
            "one marker per upper breakpoint"
        );
        assert!(doc.contains("fixed from α = 0.9"), "closing alpha labelled");
        assert_eq!(doc.matches(r#"stroke-dasharray="4 3""#).count(), 1);
        // The plot spans alpha 0.5..1 left to right: the lower curve's first
        // point is at the plot's left edge, its last at the right edge, and
        // activation 0.8 is 80 % of the way up.
        let fs = (600f64.min(800.0) / 60.0).clamp(7.0, 40.0);
        let plot = area.inset(fs * 4.0, fs * 0.8, fs * 1.2, fs * 3.2);
        let d = doc
            .split(r##"stroke="#b2182b" stroke-width="2""##)
            .next()
            .unwrap();
        let path = &d[d.rfind("d=\"").unwrap() + 3..];
        let path = &path[..path.find('"').unwrap()];
        let pts: Vec<(f64, f64)> = path
            .split(['M', 'L'])
            .filter(|s| !s.is_empty())
            .map(|s| {
                let mut it = s.split(' ').map(|t| t.parse::<f64>().unwrap());
                (it.next().unwrap(), it.next().unwrap())
            })
            .collect();
        assert_eq!(pts.len(), 4);
        assert!((pts[0].0 - plot.x).abs() < 0.01 && (pts[3].0 - (plot.x + plot.w)).abs() < 0.01);
        assert!((pts[0].1 - (plot.y + plot.h)).abs() < 0.01);
        assert!((pts[3].1 - (plot.y + 0.2 * plot.h)).abs() < 0.01, "{pts:?}");
    }
}
