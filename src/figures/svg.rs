//! A minimal SVG writer (text out, no DOM), the rasteriser that turns the same
//! SVG into PNG with the embedded font, and the shared pieces of every figure:
//! titles, axes and colour bars.

use std::fmt::Write;
use std::sync::{Arc, OnceLock};

use super::colour::{Scale, nice_ticks, tick_label};
use super::error::FigureError;

/// DejaVu Sans (Bitstream Vera licence, see assets/fonts/DejaVu-LICENSE.txt):
/// compiled in so PNGs look the same on every machine and need no system fonts.
const FONT: &[u8] = include_bytes!("../../assets/fonts/DejaVuSans.ttf");
/// The family name of the embedded font, used in every `font-family` attribute.
pub const FONT_FAMILY: &str = "DejaVu Sans";

/// A rectangle in figure pixels.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Rect {
    pub x: f64,
    pub y: f64,
    pub w: f64,
    pub h: f64,
}

impl Rect {
    pub fn new(x: f64, y: f64, w: f64, h: f64) -> Rect {
        Rect { x, y, w, h }
    }

    /// The same rectangle shrunk by `l`, `t`, `r`, `b` on each side.
    pub fn inset(self, l: f64, t: f64, r: f64, b: f64) -> Rect {
        Rect::new(
            self.x + l,
            self.y + t,
            (self.w - l - r).max(1.0),
            (self.h - t - b).max(1.0),
        )
    }

    /// Cell (`row`, `col`) of an `rows` x `cols` grid over this rectangle.
    pub fn cell(self, rows: usize, cols: usize, row: usize, col: usize) -> Rect {
        let (cw, ch) = (self.w / cols.max(1) as f64, self.h / rows.max(1) as f64);
        Rect::new(self.x + col as f64 * cw, self.y + row as f64 * ch, cw, ch)
    }
}

/// Text anchor of a label.
#[derive(Debug, Clone, Copy)]
pub enum Anchor {
    Start,
    Middle,
    End,
}

/// What heads a figure: its title, and a caption line saying what it was
/// computed from (model, job, N and the key parameters).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Heading {
    pub title: String,
    pub caption: String,
}

/// An SVG document being written.
pub struct Svg {
    pub width: u32,
    pub height: u32,
    body: String,
    defs: String,
    ids: usize,
}

/// Escapes text for XML content and attributes.
pub fn escape(s: &str) -> String {
    let mut out = String::with_capacity(s.len());
    for c in s.chars() {
        match c {
            '&' => out.push_str("&amp;"),
            '<' => out.push_str("&lt;"),
            '>' => out.push_str("&gt;"),
            '"' => out.push_str("&quot;"),
            '\'' => out.push_str("&apos;"),
            c if (c as u32) < 0x20 && c != '\n' && c != '\t' => {}
            c => out.push(c),
        }
    }
    out
}

/// Coordinates with two decimals: enough for any screen, and short.
fn n(v: f64) -> String {
    if v.is_finite() {
        let s = format!("{v:.2}");
        let s = s.trim_end_matches('0').trim_end_matches('.');
        if s == "-0" { "0".into() } else { s.into() }
    } else {
        "0".into()
    }
}

impl Svg {
    /// A white canvas of `width` x `height` pixels.
    pub fn new(width: u32, height: u32) -> Svg {
        let mut s = Svg {
            width,
            height,
            body: String::new(),
            defs: String::new(),
            ids: 0,
        };
        s.rect(
            Rect::new(0.0, 0.0, width as f64, height as f64),
            "#ffffff",
            None,
        );
        s
    }

    /// The whole figure.
    pub fn full(&self) -> Rect {
        Rect::new(0.0, 0.0, self.width as f64, self.height as f64)
    }

    /// A base font size that scales with the figure.
    pub fn font_size(&self) -> f64 {
        (self.width.min(self.height * 2) as f64 / 60.0).clamp(7.0, 40.0)
    }

    pub fn rect(&mut self, r: Rect, fill: &str, stroke: Option<(&str, f64)>) {
        let _ = write!(
            self.body,
            r#"<rect x="{}" y="{}" width="{}" height="{}" fill="{fill}""#,
            n(r.x),
            n(r.y),
            n(r.w),
            n(r.h)
        );
        if let Some((c, w)) = stroke {
            let _ = write!(self.body, r#" stroke="{c}" stroke-width="{}""#, n(w));
        }
        self.body.push_str("/>");
    }

    /// Raster cells: rectangles drawn without anti-aliasing so neighbours do not
    /// leave hairline seams.
    pub fn cells(&mut self, cells: &[(Rect, String)]) {
        self.body.push_str(r#"<g shape-rendering="crispEdges">"#);
        for (r, fill) in cells {
            let _ = write!(
                self.body,
                r#"<rect x="{}" y="{}" width="{}" height="{}" fill="{fill}"/>"#,
                n(r.x),
                n(r.y),
                n(r.w),
                n(r.h)
            );
        }
        self.body.push_str("</g>");
    }

    /// A polyline (`closed`: polygon) through `pts`.
    pub fn line(&mut self, pts: &[(f64, f64)], stroke: &str, width: f64, dash: Option<&str>) {
        self.path(pts, false, "none", Some((stroke, width)), dash);
    }

    pub fn path(
        &mut self,
        pts: &[(f64, f64)],
        closed: bool,
        fill: &str,
        stroke: Option<(&str, f64)>,
        dash: Option<&str>,
    ) {
        if pts.len() < 2 {
            return;
        }
        let mut d = String::new();
        for (i, (x, y)) in pts.iter().enumerate() {
            let _ = write!(d, "{}{} {}", if i == 0 { "M" } else { "L" }, n(*x), n(*y));
        }
        if closed {
            d.push('Z');
        }
        let _ = write!(self.body, r#"<path d="{d}" fill="{fill}""#);
        match stroke {
            Some((c, w)) => {
                let _ = write!(
                    self.body,
                    r#" stroke="{c}" stroke-width="{}" stroke-linejoin="round""#,
                    n(w)
                );
            }
            None => self.body.push_str(r#" stroke="none""#),
        }
        if let Some(d) = dash {
            let _ = write!(self.body, r#" stroke-dasharray="{d}""#);
        }
        self.body.push_str("/>");
    }

    /// A filled circle of radius `r` centred at (`cx`, `cy`).
    pub fn circle(
        &mut self,
        (cx, cy): (f64, f64),
        r: f64,
        fill: &str,
        stroke: Option<(&str, f64)>,
    ) {
        let _ = write!(
            self.body,
            r#"<circle cx="{}" cy="{}" r="{}" fill="{fill}""#,
            n(cx),
            n(cy),
            n(r)
        );
        if let Some((c, w)) = stroke {
            let _ = write!(self.body, r#" stroke="{c}" stroke-width="{}""#, n(w));
        }
        self.body.push_str("/>");
    }

    pub fn text(&mut self, x: f64, y: f64, size: f64, anchor: Anchor, s: &str) {
        self.text_styled(x, y, size, anchor, "#222222", 0.0, s);
    }

    /// Text at (`x`, `y`) (baseline), optionally rotated by `rotate` degrees about it.
    #[allow(clippy::too_many_arguments)]
    pub fn text_styled(
        &mut self,
        x: f64,
        y: f64,
        size: f64,
        anchor: Anchor,
        fill: &str,
        rotate: f64,
        s: &str,
    ) {
        let a = match anchor {
            Anchor::Start => "start",
            Anchor::Middle => "middle",
            Anchor::End => "end",
        };
        let _ = write!(
            self.body,
            r#"<text x="{}" y="{}" font-family="{FONT_FAMILY}" font-size="{}" text-anchor="{a}" fill="{fill}""#,
            n(x),
            n(y),
            n(size)
        );
        if rotate != 0.0 {
            let _ = write!(
                self.body,
                r#" transform="rotate({} {} {})""#,
                n(rotate),
                n(x),
                n(y)
            );
        }
        let _ = write!(self.body, ">{}</text>", escape(s));
    }

    /// A vertical gradient along `scale` (top = high), returning its fill reference.
    fn gradient(&mut self, scale: &Scale) -> String {
        self.ids += 1;
        let id = format!("g{}", self.ids);
        let _ = write!(
            self.defs,
            r#"<linearGradient id="{id}" x1="0" y1="1" x2="0" y2="0">"#
        );
        for k in 0..=16 {
            let t = k as f64 / 16.0;
            let c = scale.map.at(t).hex();
            let _ = write!(self.defs, r#"<stop offset="{}" stop-color="{c}"/>"#, n(t));
        }
        self.defs.push_str("</linearGradient>");
        format!("url(#{id})")
    }

    /// Diagonal white stripes (lines x + y = const, `period` pixels apart along
    /// x, a fifth of it wide: the dashboard's hatching), returning their fill
    /// reference.
    pub fn stripes(&mut self, period: f64) -> String {
        self.ids += 1;
        let id = format!("h{}", self.ids);
        let step = period * std::f64::consts::FRAC_1_SQRT_2;
        let _ = write!(
            self.defs,
            r##"<pattern id="{id}" class="hatch" width="{}" height="{}" patternUnits="userSpaceOnUse" patternTransform="rotate(45)"><rect width="{}" height="{}" fill="#ffffff"/></pattern>"##,
            n(step),
            n(step),
            n((step / 5.0).max(1.0)),
            n(step)
        );
        format!("url(#{id})")
    }

    /// A colour bar with ticks and its label (unit) in `area`.
    pub fn colour_bar(&mut self, area: Rect, scale: &Scale) {
        let fs = self.font_size() * 0.85;
        let bar = Rect::new(
            area.x + fs * 0.5,
            area.y + fs,
            (fs * 1.2).min(area.w * 0.3),
            (area.h - 2.0 * fs).max(1.0),
        );
        let fill = self.gradient(scale);
        self.rect(bar, &fill, Some(("#444444", 0.6)));
        let span = scale.hi - scale.lo;
        for t in nice_ticks(scale.lo, scale.hi, 5) {
            let y = bar.y + bar.h
                - if span > 0.0 {
                    (t - scale.lo) / span
                } else {
                    0.5
                } * bar.h;
            let x = bar.x + bar.w;
            self.line(&[(x, y), (x + fs * 0.3, y)], "#444444", 0.8, None);
            self.text(
                x + fs * 0.45,
                y + fs * 0.35,
                fs,
                Anchor::Start,
                &tick_label(t),
            );
        }
        let lx = area.x + area.w - fs * 0.3;
        let ly = bar.y + bar.h / 2.0;
        self.text_styled(lx, ly, fs, Anchor::Middle, "#222222", -90.0, &scale.label);
    }

    /// The title line at the top of the figure and the caption line at its
    /// foot (shrunk to fit the width); returns the space left between them.
    pub fn heading(&mut self, h: &Heading) -> Rect {
        let fs = self.font_size() * 1.15;
        let full = self.full();
        self.text(full.w / 2.0, fs * 1.3, fs, Anchor::Middle, &h.title);
        let mut bottom = 0.0;
        if !h.caption.is_empty() {
            // DejaVu Sans averages about 0.56 em per character.
            let chars = h.caption.chars().count() as f64;
            let cs = (self.font_size() * 0.8).min((full.w - fs) / (0.56 * chars));
            let y = full.h - cs * 0.5;
            self.text_styled(
                full.w / 2.0,
                y,
                cs,
                Anchor::Middle,
                "#555555",
                0.0,
                &h.caption,
            );
            bottom = cs * 1.6;
        }
        full.inset(0.0, fs * 2.0, 0.0, bottom)
    }

    /// An x axis under `plot`: round ticks for values `lo..hi` (about `ticks` of
    /// them) placed linearly from the plot's left to its right edge, and `label`
    /// centred below them.
    pub fn x_axis(&mut self, plot: Rect, (lo, hi): (f64, f64), ticks: usize, label: &str) {
        let fs = self.font_size();
        let span = hi - lo;
        let py = plot.y + plot.h;
        for t in nice_ticks(lo, hi, ticks) {
            let px = if span > 0.0 {
                plot.x + (t - lo) / span * plot.w
            } else {
                plot.x + plot.w / 2.0
            };
            self.line(&[(px, py), (px, py + fs * 0.3)], "#444444", 0.8, None);
            self.text(px, py + fs * 1.3, fs * 0.85, Anchor::Middle, &tick_label(t));
        }
        self.text(
            plot.x + plot.w / 2.0,
            py + fs * 2.6,
            fs,
            Anchor::Middle,
            label,
        );
    }

    /// The finished document, with its requested width and height attributes.
    pub fn finish(self) -> String {
        format!(
            r#"<?xml version="1.0" encoding="UTF-8"?>
<svg xmlns="http://www.w3.org/2000/svg" width="{w}" height="{h}" viewBox="0 0 {w} {h}"><defs>{}</defs>{}</svg>
"#,
            self.defs,
            self.body,
            w = self.width,
            h = self.height
        )
    }
}

/// A font database holding only the embedded font, built once.
fn fonts() -> Arc<resvg::usvg::fontdb::Database> {
    static DB: OnceLock<Arc<resvg::usvg::fontdb::Database>> = OnceLock::new();
    DB.get_or_init(|| {
        let mut db = resvg::usvg::fontdb::Database::new();
        db.load_font_data(FONT.to_vec());
        db.set_sans_serif_family(FONT_FAMILY);
        Arc::new(db)
    })
    .clone()
}

/// Every text of an SVG produced by this module with its box in figure pixels
/// (x0, y0, x1, y1), laid out with the embedded font as the PNG draws it: for
/// tests that labels lie inside the figure.
#[cfg(test)]
pub fn text_boxes(svg: &str) -> Vec<(String, [f32; 4])> {
    use resvg::usvg::{Group, Node, Options, Tree};
    fn walk(g: &Group, out: &mut Vec<(String, [f32; 4])>) {
        for node in g.children() {
            match node {
                Node::Group(g) => walk(g, out),
                Node::Text(t) => {
                    let text = t.chunks().iter().map(|c| c.text()).collect();
                    let b = t.abs_bounding_box();
                    out.push((text, [b.left(), b.top(), b.right(), b.bottom()]));
                }
                _ => {}
            }
        }
    }
    let options = Options {
        fontdb: fonts(),
        font_family: FONT_FAMILY.into(),
        ..Default::default()
    };
    let tree = Tree::from_str(svg, &options).expect("a valid SVG");
    let mut out = vec![];
    walk(tree.root(), &mut out);
    out
}

/// Rasterises an SVG produced by this module to a PNG of its own pixel size.
pub fn to_png(svg: &str) -> Result<Vec<u8>, FigureError> {
    let options = resvg::usvg::Options {
        fontdb: fonts(),
        font_family: FONT_FAMILY.into(),
        ..Default::default()
    };
    let tree = resvg::usvg::Tree::from_str(svg, &options)
        .map_err(|e| FigureError::Raster(e.to_string()))?;
    let size = tree.size().to_int_size();
    let mut pixmap = resvg::tiny_skia::Pixmap::new(size.width(), size.height())
        .ok_or_else(|| FigureError::Raster("empty figure".into()))?;
    resvg::render(
        &tree,
        resvg::tiny_skia::Transform::default(),
        &mut pixmap.as_mut(),
    );
    pixmap
        .encode_png()
        .map_err(|e| FigureError::Raster(e.to_string()))
}

/// The characters of `text` the embedded font has no glyph for (PNG figures
/// would draw its missing-glyph box there).
#[cfg(test)]
pub(crate) fn missing_glyphs(text: &str) -> Vec<char> {
    let face = ttf_parser::Face::parse(FONT, 0).expect("the embedded font parses");
    let mut missing: Vec<char> = text
        .chars()
        .filter(|&c| !c.is_control() && face.glyph_index(c).is_none())
        .collect();
    missing.dedup();
    missing
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn missing_glyphs_names_characters_the_font_lacks() {
        assert_eq!(
            missing_glyphs("α ≤ 1 · Σ a² ⊥ (0, 0, 1)"),
            Vec::<char>::new()
        );
        assert_eq!(missing_glyphs("slice ⟂ n"), vec!['⟂']);
    }

    #[test]
    fn text_is_escaped_and_numbers_are_short() {
        assert_eq!(escape("a<b & \"c\"\u{1}"), "a&lt;b &amp; &quot;c&quot;");
        assert_eq!(n(1.0), "1");
        assert_eq!(n(-0.001), "0");
        assert_eq!(n(f64::NAN), "0");
        assert_eq!(n(2.456), "2.46");
    }

    #[test]
    fn png_has_the_svg_size_and_draws_text_with_the_embedded_font() {
        let mut s = Svg::new(120, 80);
        s.text(10.0, 40.0, 20.0, Anchor::Start, "Force");
        let png = to_png(&s.finish()).unwrap();
        assert_eq!(&png[..8], b"\x89PNG\r\n\x1a\n");
        assert_eq!(u32::from_be_bytes(png[16..20].try_into().unwrap()), 120);
        assert_eq!(u32::from_be_bytes(png[20..24].try_into().unwrap()), 80);
        // Text was drawn: the PNG is larger than a blank canvas of that size.
        let blank = to_png(&Svg::new(120, 80).finish()).unwrap();
        assert!(
            png.len() > blank.len() + 100,
            "{} vs {}",
            png.len(),
            blank.len()
        );
    }
}
