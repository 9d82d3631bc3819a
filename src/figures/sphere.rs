//! Vectormaps on a flat page: map projections of the direction sphere and
//! nearest-direction rasters, so each computed direction is drawn as the filled
//! cell of sphere points closest to it (a raster Voronoi diagram), with no
//! interpolation that would invent values between directions.

use std::f64::consts::{FRAC_PI_2, PI};

use super::colour::{MISSING, Scale};
use super::svg::{Anchor, Rect, Svg};

/// How the sphere is flattened. Both are 2:1; longitude 0 (+x) is the centre,
/// latitude +90 (+z) the top.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Projection {
    /// Equal-area: areas of high force are not exaggerated near the poles.
    Mollweide,
    /// Plate carrée: latitude and longitude read straight off the axes.
    Equirectangular,
}

impl Projection {
    /// Parses `mollweide` or `equirectangular`.
    pub fn parse(s: &str) -> Option<Projection> {
        match s {
            "mollweide" => Some(Projection::Mollweide),
            "equirectangular" => Some(Projection::Equirectangular),
            _ => None,
        }
    }

    /// Map coordinates (u right, v up, both in [-1, 1]) of a latitude and
    /// longitude in radians.
    pub fn forward(self, lat: f64, lon: f64) -> (f64, f64) {
        match self {
            Projection::Equirectangular => (lon / PI, lat / FRAC_PI_2),
            Projection::Mollweide => {
                // Solve 2t + sin 2t = pi sin(lat) by Newton's method.
                let target = PI * lat.sin();
                let mut t = lat;
                for _ in 0..30 {
                    let f = 2.0 * t + (2.0 * t).sin() - target;
                    let d = 2.0 + 2.0 * (2.0 * t).cos();
                    if d.abs() < 1e-12 {
                        break;
                    }
                    t -= f / d;
                }
                ((lon / PI) * t.cos(), t.sin())
            }
        }
    }

    /// Latitude and longitude (radians) at map coordinates, or `None` outside the map.
    pub fn inverse(self, u: f64, v: f64) -> Option<(f64, f64)> {
        if !(-1.0..=1.0).contains(&u) || !(-1.0..=1.0).contains(&v) {
            return None;
        }
        match self {
            Projection::Equirectangular => Some((v * FRAC_PI_2, u * PI)),
            Projection::Mollweide => {
                let t = v.asin();
                let c = t.cos();
                let lon = if c > 1e-12 { PI * u / c } else { 0.0 };
                if lon.abs() > PI {
                    return None;
                }
                let lat = ((2.0 * t + (2.0 * t).sin()) / PI).clamp(-1.0, 1.0).asin();
                Some((lat, lon))
            }
        }
    }
}

/// The unit vector at a latitude and longitude (radians), in the guide's (docs/guide.md)
/// convention: latitude from the x-y plane towards +z, longitude from +x to +y.
pub fn unit(lat: f64, lon: f64) -> [f64; 3] {
    [lat.cos() * lon.cos(), lat.cos() * lon.sin(), lat.sin()]
}

/// Nearest-direction queries on the sphere through a uniform grid over the
/// cube [-1, 1]^3: expected O(1) per query for well-spread direction sets.
pub struct NearestIndex {
    dirs: Vec<[f64; 3]>,
    g: usize,
    cells: Vec<Vec<usize>>,
}

impl NearestIndex {
    /// Indexes `dirs` (unit vectors; non-finite ones are never returned).
    pub fn new(dirs: &[[f64; 3]]) -> NearestIndex {
        let g = ((dirs.len() as f64).sqrt().ceil() as usize).clamp(1, 64);
        let mut cells = vec![vec![]; g * g * g];
        let mut kept = Vec::with_capacity(dirs.len());
        for (i, d) in dirs.iter().enumerate() {
            if d.iter().all(|x| x.is_finite()) {
                kept.push(i);
                let c = Self::cell_of(g, d);
                cells[(c[0] * g + c[1]) * g + c[2]].push(i);
            }
        }
        NearestIndex {
            dirs: dirs.to_vec(),
            g,
            cells,
        }
    }

    fn cell_of(g: usize, p: &[f64; 3]) -> [usize; 3] {
        p.map(|x| (((x + 1.0) / 2.0 * g as f64).floor().max(0.0) as usize).min(g - 1))
    }

    /// Index of the direction nearest to the unit vector `p` (None when empty).
    pub fn nearest(&self, p: &[f64; 3]) -> Option<usize> {
        let g = self.g as i64;
        let c = Self::cell_of(self.g, p).map(|x| x as i64);
        let cell = 2.0 / self.g as f64;
        let mut best: Option<(f64, usize)> = None;
        for r in 0..=g {
            // Every point in ring r is at least (r - 1) cells away.
            if let Some((d2, _)) = best
                && ((r - 1).max(0) as f64 * cell).powi(2) > d2
            {
                break;
            }
            for i in (c[0] - r).max(0)..=(c[0] + r).min(g - 1) {
                for j in (c[1] - r).max(0)..=(c[1] + r).min(g - 1) {
                    for k in (c[2] - r).max(0)..=(c[2] + r).min(g - 1) {
                        let ring = (i - c[0]).abs().max((j - c[1]).abs()).max((k - c[2]).abs());
                        if ring != r {
                            continue;
                        }
                        for &idx in &self.cells[((i * g + j) * g + k) as usize] {
                            let d = &self.dirs[idx];
                            let d2 = (d[0] - p[0]).powi(2)
                                + (d[1] - p[1]).powi(2)
                                + (d[2] - p[2]).powi(2);
                            if best.is_none_or(|(b, _)| d2 < b) {
                                best = Some((d2, idx));
                            }
                        }
                    }
                }
            }
        }
        best.map(|(_, i)| i)
    }
}

/// One map of a figure: a title, one value per direction and, optionally,
/// directions to hatch with the legend line that says what hatching means.
pub struct MapPanel<'a> {
    pub title: String,
    pub values: &'a [f64],
    pub hatch: Option<Hatch<'a>>,
}

impl<'a> MapPanel<'a> {
    /// A panel without hatching.
    pub fn plain(title: impl Into<String>, values: &'a [f64]) -> MapPanel<'a> {
        MapPanel {
            title: title.into(),
            values,
            hatch: None,
        }
    }
}

/// Hatching of a map: per direction whether it is hatched (`flags`, none when
/// unknown) and the legend line under the map.
pub struct Hatch<'a> {
    pub flags: Option<&'a [bool]>,
    pub legend: String,
}

/// How a map is laid out: its projection and the longitude (degrees) drawn in
/// its middle, so a band of high values need not be cut at the edge.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct View {
    pub projection: Projection,
    pub centre_deg: f64,
}

/// `x` degrees wrapped into [-180, 180).
pub fn wrap_deg(x: f64) -> f64 {
    (x + 180.0).rem_euclid(360.0) - 180.0
}

/// Largest raster: ample for the spacing of any direction set up to 200,000.
const MAX_COLS: usize = 480;

/// Runs of equal consecutive `Some` items of a raster row: (start, end, item).
fn runs<T: PartialEq + Clone>(row: &[Option<T>]) -> Vec<(usize, usize, T)> {
    let mut out: Vec<(usize, usize, T)> = Vec::new();
    for (col, item) in row.iter().enumerate() {
        match (item, out.last_mut()) {
            (Some(x), Some((_, end, cur))) if *end == col && cur == x => *end = col + 1,
            (Some(x), _) => out.push((col, col + 1, x.clone())),
            (None, _) => {}
        }
    }
    out
}

/// Draws `values` (one per direction of `index`) as a projected map filling the
/// largest 2:1 area inside `area`, with outline, graticule and axis labels;
/// the cells of directions flagged in `hatch` are overlaid with white stripes
/// (as the dashboard draws them). Returns the map's rectangle.
pub fn draw_map(
    svg: &mut Svg,
    area: Rect,
    index: &NearestIndex,
    values: &[f64],
    hatch: Option<&[bool]>,
    scale: &Scale,
    view: View,
) -> Rect {
    let w = area.w.min(area.h * 2.0);
    let h = w / 2.0;
    let map = Rect::new(
        area.x + (area.w - w) / 2.0,
        area.y + (area.h - h) / 2.0,
        w,
        h,
    );
    let cols = (w.round() as usize).clamp(8, MAX_COLS);
    let rows = (cols / 2).max(4);
    let (cw, ch) = (map.w / cols as f64, map.h / rows as f64);
    let centre = view.centre_deg.to_radians();
    let (mut cells, mut hatched) = (Vec::new(), Vec::new());
    for row in 0..rows {
        let v = 1.0 - (row as f64 + 0.5) / rows as f64 * 2.0;
        let nearest: Vec<Option<Option<usize>>> = (0..cols)
            .map(|col| {
                let u = (col as f64 + 0.5) / cols as f64 * 2.0 - 1.0;
                let (lat, lon) = view.projection.inverse(u, v)?;
                Some(index.nearest(&unit(lat, lon + centre)))
            })
            .collect();
        let fills: Vec<Option<String>> = nearest
            .iter()
            .map(|n| {
                n.map(|i| {
                    i.and_then(|i| values.get(i).copied())
                        .map_or(MISSING, |x| scale.colour(x))
                        .hex()
                })
            })
            .collect();
        let flags: Vec<Option<()>> = nearest
            .iter()
            .map(|n| {
                let i = (*n)??;
                hatch
                    .and_then(|h| h.get(i).copied())
                    .unwrap_or(false)
                    .then_some(())
            })
            .collect();
        // A hair of overlap hides seams between cells.
        let rect = |start: usize, end: usize| {
            Rect::new(
                map.x + start as f64 * cw,
                map.y + row as f64 * ch,
                (end - start) as f64 * cw + 0.4,
                ch + 0.4,
            )
        };
        cells.extend(runs(&fills).into_iter().map(|(a, b, f)| (rect(a, b), f)));
        hatched.extend(runs(&flags).into_iter().map(|(a, b, _)| rect(a, b)));
    }
    svg.cells(&cells);
    if !hatched.is_empty() {
        let fill = svg.stripes((w / 90.0).max(6.0));
        let runs: Vec<(Rect, String)> = hatched.into_iter().map(|r| (r, fill.clone())).collect();
        svg.cells(&runs);
    }
    graticule(svg, map, view);
    map
}

/// Outline, parallels every 30 degrees and meridians every 60, and the labels
/// of the endpoint axes where they pierce the sphere (none within 10 degrees
/// of the edge, where they would be cut).
fn graticule(svg: &mut Svg, map: Rect, view: View) {
    let projection = view.projection;
    let to_px = |(u, v): (f64, f64)| {
        (
            map.x + (u + 1.0) / 2.0 * map.w,
            map.y + (1.0 - v) / 2.0 * map.h,
        )
    };
    let deg = PI / 180.0;
    let grid = "#ffffff";
    for lat in (-60..=60).step_by(30) {
        let pts: Vec<_> = (-180..=180)
            .step_by(5)
            .map(|lon| to_px(projection.forward(lat as f64 * deg, lon as f64 * deg)))
            .collect();
        svg.line(&pts, grid, 0.5, Some("2 3"));
    }
    for lon in (-180..180).step_by(60) {
        let rel = wrap_deg(lon as f64 - view.centre_deg);
        if rel.abs() > 179.0 {
            continue;
        }
        let pts: Vec<_> = (-90..=90)
            .step_by(5)
            .map(|lat| to_px(projection.forward(lat as f64 * deg, rel * deg)))
            .collect();
        svg.line(&pts, grid, 0.5, Some("2 3"));
    }
    let mut outline: Vec<_> = (-90..=90)
        .map(|lat| to_px(projection.forward(lat as f64 * deg, PI)))
        .collect();
    outline.extend(
        (-90..=90)
            .rev()
            .map(|lat| to_px(projection.forward(lat as f64 * deg, -PI))),
    );
    svg.path(&outline, true, "none", Some(("#333333", 1.0)), None);
    let fs = (map.h / 14.0).clamp(6.0, 18.0);
    for (label, lat, lon) in [
        ("+x", 0.0, 0.0),
        ("−x", 0.0, 180.0),
        ("+y", 0.0, 90.0),
        ("−y", 0.0, -90.0),
        ("+z", 88.0, 0.0),
        ("−z", -88.0, 0.0),
    ] {
        let rel = if lat == 0.0 {
            wrap_deg(lon - view.centre_deg)
        } else {
            0.0
        };
        if rel.abs() > 170.0 {
            continue;
        }
        let (x, y) = to_px(projection.forward(lat * deg, rel * deg));
        let dy = if lat > 0.0 {
            fs * 1.1
        } else if lat < 0.0 {
            -fs * 0.4
        } else {
            fs * 0.35
        };
        svg.text_styled(x, y + dy, fs, Anchor::Middle, "#ffffff", 0.0, label);
    }
}

/// Map panels in a grid of `cols` columns sharing one colour scale, with the
/// colour bar on the right: the layout of the paper's Figures 2 (right), 3 and 4.
/// A hatched panel has its legend (a hatched swatch and its line) under the map.
pub fn maps_figure(
    svg: &mut Svg,
    area: Rect,
    index: &NearestIndex,
    panels: &[MapPanel],
    cols: usize,
    scale: &Scale,
    view: View,
) {
    let fs = svg.font_size();
    let bar_w = fs * 5.5;
    let grid = area.inset(fs * 0.5, 0.0, bar_w, fs * 0.5);
    let cols = cols.clamp(1, panels.len().max(1));
    let rows = panels.len().div_ceil(cols).max(1);
    for (i, p) in panels.iter().enumerate() {
        let cell = grid.cell(rows, cols, i / cols, i % cols);
        let tfs = fs.min(cell.h / 8.0).max(6.0);
        svg.text(
            cell.x + cell.w / 2.0,
            cell.y + tfs * 1.1,
            tfs,
            Anchor::Middle,
            &p.title,
        );
        let legend = if p.hatch.is_some() { tfs * 1.8 } else { 0.0 };
        let body = cell.inset(fs * 0.3, tfs * 1.5, fs * 0.3, fs * 0.2 + legend);
        let flags = p.hatch.as_ref().and_then(|h| h.flags);
        let map = draw_map(svg, body, index, p.values, flags, scale, view);
        if let Some(h) = &p.hatch {
            hatch_legend(svg, map, cell, tfs, h);
        }
    }
    let bar = Rect::new(
        area.x + area.w - bar_w,
        grid.y + grid.h * 0.1,
        bar_w,
        grid.h * 0.8,
    );
    svg.colour_bar(bar, scale);
}

/// The legend line under a hatched map: a grey swatch hatched as the map is
/// (when the flags are known) and the legend text, shrunk to the cell's width.
fn hatch_legend(svg: &mut Svg, map: Rect, cell: Rect, tfs: f64, h: &Hatch) {
    let y = map.y + map.h + tfs * 1.5;
    // DejaVu Sans averages about 0.56 em per character.
    let chars = h.legend.chars().count() as f64 + 4.0;
    let lfs = tfs.min(cell.w / (0.56 * chars)).max(6.0);
    let swatch = lfs * 1.6;
    let width = swatch + lfs * 0.5 + 0.56 * lfs * (chars - 4.0);
    let x = cell.x + ((cell.w - width) / 2.0).max(0.0);
    let mut tx = x;
    if h.flags.is_some() {
        let r = Rect::new(x, y - lfs * 0.85, swatch, lfs);
        svg.rect(r, "#888888", None);
        let fill = svg.stripes(6.0);
        svg.rect(r, &fill, Some(("#444444", 0.6)));
        tx += swatch + lfs * 0.5;
    }
    svg.text(tx, y, lfs, Anchor::Start, &h.legend);
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn projections_invert_each_other() {
        for p in [Projection::Mollweide, Projection::Equirectangular] {
            for (lat, lon) in [(0.3, -2.0), (-1.2, 3.0), (0.0, 0.0), (1.5, 1.0)] {
                let (u, v) = p.forward(lat, lon);
                let (la, lo) = p.inverse(u, v).unwrap();
                assert!((la - lat).abs() < 1e-9 && (lo - lon).abs() < 1e-9, "{p:?}");
            }
        }
        assert!(Projection::Mollweide.inverse(0.99, 0.99).is_none());
        assert!(Projection::Equirectangular.inverse(1.5, 0.0).is_none());
    }

    #[test]
    fn nearest_matches_brute_force() {
        let dirs: Vec<[f64; 3]> = (0..300)
            .map(|k| {
                let z = 1.0 - (2.0 * k as f64 + 1.0) / 300.0;
                let t = k as f64 * 2.399963;
                let r = (1.0 - z * z).sqrt();
                [r * t.cos(), r * t.sin(), z]
            })
            .collect();
        let idx = NearestIndex::new(&dirs);
        for q in 0..200 {
            let p = unit(q as f64 * 0.37 % 3.0 - 1.5, q as f64 * 1.7 % 6.2 - 3.1);
            let brute = (0..dirs.len())
                .min_by(|&a, &b| {
                    let d = |i: usize| (0..3).map(|c| (dirs[i][c] - p[c]).powi(2)).sum::<f64>();
                    d(a).total_cmp(&d(b))
                })
                .unwrap();
            assert_eq!(idx.nearest(&p), Some(brute));
        }
        assert_eq!(NearestIndex::new(&[]).nearest(&[1.0, 0.0, 0.0]), None);
        assert_eq!(
            NearestIndex::new(&[[f64::NAN; 3], [0.0, 0.0, 1.0]]).nearest(&[1.0, 0.0, 0.0]),
            Some(1)
        );
    }
}
