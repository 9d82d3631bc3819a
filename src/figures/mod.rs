//! Figures of results as SVG (written as text) and PNG (the same SVG rasterised
//! by resvg with an embedded font). Pure: data in, bytes out; the HTTP edge
//! (`api::figures`) picks the data out of stored results.

pub mod caption;
pub mod colour;
pub mod curves;
pub mod error;
pub mod force_series;
pub mod motion;
pub mod polytope;
pub mod samples;
pub mod sphere;
pub mod svg;
pub mod velocity;

use crate::model::fields::Invalid;
use colour::Scale;
use error::FigureError;
use sphere::{MapPanel, NearestIndex, View};
use svg::{Heading, Svg};

/// Smallest and largest accepted figure side in pixels.
pub const MIN_SIDE: u32 = 100;
pub const MAX_SIDE: u32 = 4000;

/// The image format of a figure.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Format {
    Svg,
    Png,
}

impl Format {
    /// From a file extension (`svg`, `png`).
    pub fn from_extension(ext: &str) -> Option<Format> {
        match ext {
            "svg" => Some(Format::Svg),
            "png" => Some(Format::Png),
            _ => None,
        }
    }

    pub fn content_type(self) -> &'static str {
        match self {
            Format::Svg => "image/svg+xml",
            Format::Png => "image/png",
        }
    }
}

/// The figure's pixel size from the `?width=` and `?height=` query values. With
/// one given, the other keeps the figure's default aspect ratio.
pub fn size(
    width: Option<&str>,
    height: Option<&str>,
    default: (u32, u32),
) -> Result<(u32, u32), Invalid> {
    let parse = |name: &str, v: Option<&str>| -> Result<Option<u32>, Invalid> {
        let Some(s) = v else { return Ok(None) };
        match s.trim().parse::<u32>() {
            Ok(n) if (MIN_SIDE..=MAX_SIDE).contains(&n) => Ok(Some(n)),
            _ => Err(Invalid::one(
                name,
                format!(
                    "expected a whole number of pixels in {MIN_SIDE}..={MAX_SIDE}, found {s:?}"
                ),
            )),
        }
    };
    let (w, h) = (parse("?width", width)?, parse("?height", height)?);
    let aspect = default.1 as f64 / default.0 as f64;
    let fit = |x: f64| (x.round() as u32).clamp(MIN_SIDE, MAX_SIDE);
    Ok(match (w, h) {
        (Some(w), Some(h)) => (w, h),
        (Some(w), None) => (w, fit(w as f64 * aspect)),
        (None, Some(h)) => (fit(h as f64 / aspect), h),
        (None, None) => default,
    })
}

/// The SVG text in the requested format.
pub fn encode(svg: String, format: Format) -> Result<Vec<u8>, FigureError> {
    match format {
        Format::Svg => Ok(svg.into_bytes()),
        Format::Png => svg::to_png(&svg),
    }
}

/// A figure of sphere maps (vectormaps) sharing one colour scale.
pub fn vector_maps(
    heading: &Heading,
    dirs: &[[f64; 3]],
    panels: &[MapPanel],
    cols: usize,
    scale: &Scale,
    view: View,
    (w, h): (u32, u32),
) -> String {
    let mut svg = Svg::new(w, h);
    let area = svg.heading(heading);
    let index = NearestIndex::new(dirs);
    sphere::maps_figure(&mut svg, area, &index, panels, cols, scale, view);
    svg.finish()
}

/// The velocity heatmap (Figure 7, top).
pub fn velocity_heatmap(heading: &Heading, v: &velocity::Velocities, (w, h): (u32, u32)) -> String {
    let mut svg = Svg::new(w, h);
    let area = svg.heading(heading);
    velocity::heatmap(&mut svg, area, v);
    svg.finish()
}

/// The velocity traces with Monte Carlo bands (Figure 7, bottom).
pub fn velocity_traces(heading: &Heading, v: &velocity::Velocities, (w, h): (u32, u32)) -> String {
    let mut svg = Svg::new(w, h);
    let area = svg.heading(heading);
    velocity::traces(&mut svg, area, v);
    svg.finish()
}

/// A draw of a [`motion::Redundancy`] into the heading's area.
pub type DrawRedundancy = fn(&mut Svg, svg::Rect, &motion::Redundancy);

/// A `motion_feasibility` figure: `draw` (ranges or capacity) under the heading.
pub fn redundancy_figure(
    heading: &Heading,
    d: &motion::Redundancy,
    draw: DrawRedundancy,
    (w, h): (u32, u32),
) -> String {
    let mut svg = Svg::new(w, h);
    let area = svg.heading(heading);
    draw(&mut svg, area, d);
    svg.finish()
}

/// Exact lower and upper activation bounds over alpha in one direction.
pub fn bound_curves(heading: &Heading, b: &curves::BoundCurves, (w, h): (u32, u32)) -> String {
    let mut svg = Svg::new(w, h);
    let area = svg.heading(heading);
    curves::draw(&mut svg, area, b);
    svg.finish()
}

/// The force polytope and its slice (Figure 2).
pub fn polytope(heading: &Heading, p: &polytope::PolytopeData, (w, h): (u32, u32)) -> String {
    let mut svg = Svg::new(w, h);
    let area = svg.heading(heading);
    polytope::draw(&mut svg, area, p);
    svg.finish()
}

/// One of the sampler's figures (`samples::marginals`, `correlation`, `costs`).
pub fn sample_figure(
    heading: &Heading,
    d: &samples::SampleData,
    draw: fn(&mut Svg, svg::Rect, &samples::SampleData),
    (w, h): (u32, u32),
) -> String {
    let mut svg = Svg::new(w, h);
    let area = svg.heading(heading);
    draw(&mut svg, area, d);
    svg.finish()
}

#[cfg(test)]
mod tests {
    use super::*;
    use sphere::Projection;

    #[test]
    fn sizes_are_bounded_and_keep_the_aspect() {
        assert_eq!(size(None, None, (1000, 500)).unwrap(), (1000, 500));
        assert_eq!(size(Some("400"), None, (1000, 500)).unwrap(), (400, 200));
        assert_eq!(size(None, Some("300"), (1000, 500)).unwrap(), (600, 300));
        assert_eq!(size(Some("150"), None, (1000, 500)).unwrap(), (150, 100));
        for bad in ["99", "4001", "-5", "wide", ""] {
            let e = size(Some(bad), None, (1000, 500)).unwrap_err();
            assert_eq!(e.0[0].path, "?width");
        }
        assert_eq!(
            size(None, Some("0"), (10, 10)).unwrap_err().0[0].path,
            "?height"
        );
    }

    #[test]
    fn a_map_figure_renders_to_png_of_the_requested_size() {
        let dirs: Vec<[f64; 3]> = (0..50)
            .map(|k| {
                let z = 1.0 - (2.0 * k as f64 + 1.0) / 50.0;
                let t = k as f64 * 2.4;
                let r = (1.0 - z * z).sqrt();
                [r * t.cos(), r * t.sin(), z]
            })
            .collect();
        let values: Vec<f64> = dirs.iter().map(|d| 10.0 + 50.0 * d[0]).collect();
        let scale = Scale::from_zero(&values, "max force (N)");
        let panels = [MapPanel::plain("max", &values)];
        for projection in [Projection::Mollweide, Projection::Equirectangular] {
            let p = View {
                projection,
                centre_deg: 0.0,
            };
            let heading = Heading {
                title: "t".into(),
                caption: "cat · job j_1 · N = 50 directions".into(),
            };
            let svg = vector_maps(&heading, &dirs, &panels, 1, &scale, p, (300, 160));
            assert!(svg.contains(r#"width="300" height="160""#));
            assert!(svg.contains(">cat · job j_1 · N = 50 directions</text>"));
            let png = encode(svg, Format::Png).unwrap();
            assert_eq!(u32::from_be_bytes(png[16..20].try_into().unwrap()), 300);
            assert_eq!(u32::from_be_bytes(png[20..24].try_into().unwrap()), 160);
        }
    }
}
