//! Colour maps: viridis (perceptually uniform, for forces and activations) and a
//! blue-white-red diverging map (for signed values: red = positive, as in the
//! dashboard's diverging scales, so a fibre lengthening is red in every view),
//! plus "nice" axis ticks shared by colour bars and axes.

/// An RGB colour.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Rgb(pub u8, pub u8, pub u8);

impl Rgb {
    /// `#rrggbb`, as SVG and CSS want it.
    pub fn hex(self) -> String {
        format!("#{:02x}{:02x}{:02x}", self.0, self.1, self.2)
    }
}

/// Colour of a missing value (a failed or unbounded direction): neutral grey.
pub const MISSING: Rgb = Rgb(0xbb, 0xbb, 0xbb);

/// matplotlib's viridis sampled at nine evenly spaced stops.
const VIRIDIS: [Rgb; 9] = [
    Rgb(0x44, 0x01, 0x54),
    Rgb(0x48, 0x28, 0x78),
    Rgb(0x3e, 0x49, 0x89),
    Rgb(0x31, 0x68, 0x8e),
    Rgb(0x26, 0x82, 0x8e),
    Rgb(0x1f, 0x9e, 0x89),
    Rgb(0x35, 0xb7, 0x79),
    Rgb(0x6e, 0xce, 0x58),
    Rgb(0xfd, 0xe7, 0x25),
];

/// ColorBrewer RdBu (11 classes) reversed: dark blue at 0, white in the
/// middle, dark red at 1.
const RDBU: [Rgb; 11] = [
    Rgb(0x05, 0x30, 0x61),
    Rgb(0x21, 0x66, 0xac),
    Rgb(0x43, 0x93, 0xc3),
    Rgb(0x92, 0xc5, 0xde),
    Rgb(0xd1, 0xe5, 0xf0),
    Rgb(0xf7, 0xf7, 0xf7),
    Rgb(0xfd, 0xdb, 0xc7),
    Rgb(0xf4, 0xa5, 0x82),
    Rgb(0xd6, 0x60, 0x4d),
    Rgb(0xb2, 0x18, 0x2b),
    Rgb(0x67, 0x00, 0x1f),
];

/// A colour map: t in [0, 1] to a colour.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ColourMap {
    Viridis,
    /// Blue (t = 0) through white to red (t = 1).
    RedBlue,
}

impl ColourMap {
    fn stops(self) -> &'static [Rgb] {
        match self {
            ColourMap::Viridis => &VIRIDIS,
            ColourMap::RedBlue => &RDBU,
        }
    }

    /// The colour at `t` (clamped to [0, 1]; NaN gives [`MISSING`]).
    pub fn at(self, t: f64) -> Rgb {
        if t.is_nan() {
            return MISSING;
        }
        let stops = self.stops();
        let x = t.clamp(0.0, 1.0) * (stops.len() - 1) as f64;
        let i = (x.floor() as usize).min(stops.len() - 2);
        let f = x - i as f64;
        let mix = |a: u8, b: u8| (a as f64 + (b as f64 - a as f64) * f).round() as u8;
        let (a, b) = (stops[i], stops[i + 1]);
        Rgb(mix(a.0, b.0), mix(a.1, b.1), mix(a.2, b.2))
    }
}

/// A value range drawn with a colour map, labelled with its unit.
#[derive(Debug, Clone, PartialEq)]
pub struct Scale {
    pub lo: f64,
    pub hi: f64,
    pub map: ColourMap,
    /// Colour-bar label, e.g. "max force (N)".
    pub label: String,
}

impl Scale {
    /// A viridis scale from 0 (forces and activations are non-negative) to the
    /// largest finite value (1 when there is none, so the bar is never empty).
    pub fn from_zero(values: &[f64], label: impl Into<String>) -> Scale {
        let hi = finite_max(values.iter().copied()).filter(|m| *m > 0.0);
        Scale {
            lo: 0.0,
            hi: hi.unwrap_or(1.0),
            map: ColourMap::Viridis,
            label: label.into(),
        }
    }

    /// Activation: always 0..1, so maps of different muscles compare at a glance.
    pub fn activation(label: impl Into<String>) -> Scale {
        Scale {
            lo: 0.0,
            hi: 1.0,
            map: ColourMap::Viridis,
            label: label.into(),
        }
    }

    /// A diverging scale symmetric about zero.
    pub fn symmetric(bound: f64, label: impl Into<String>) -> Scale {
        let b = if bound.is_finite() && bound > 0.0 {
            bound
        } else {
            1.0
        };
        Scale {
            lo: -b,
            hi: b,
            map: ColourMap::RedBlue,
            label: label.into(),
        }
    }

    /// The colour of `v` (NaN: [`MISSING`]).
    pub fn colour(&self, v: f64) -> Rgb {
        if !v.is_finite() {
            return MISSING;
        }
        let span = self.hi - self.lo;
        let t = if span > 0.0 {
            (v - self.lo) / span
        } else {
            0.5
        };
        self.map.at(t)
    }
}

/// Largest finite value, if any.
pub fn finite_max(values: impl Iterator<Item = f64>) -> Option<f64> {
    values.filter(|v| v.is_finite()).reduce(f64::max)
}

/// About `target` evenly spaced round numbers (1, 2 or 5 times a power of ten)
/// covering [lo, hi].
pub fn nice_ticks(lo: f64, hi: f64, target: usize) -> Vec<f64> {
    if !(lo.is_finite() && hi.is_finite()) || hi <= lo {
        return vec![lo];
    }
    let raw = (hi - lo) / target.max(1) as f64;
    let mag = 10f64.powf(raw.log10().floor());
    let step = [1.0, 2.0, 5.0, 10.0]
        .iter()
        .map(|m| m * mag)
        .find(|s| *s >= raw)
        .unwrap_or(10.0 * mag);
    let first = (lo / step).ceil() as i64;
    let last = (hi / step + 1e-9).floor() as i64;
    (first..=last).map(|k| k as f64 * step).collect()
}

/// A tick label without float noise (0.30000000000000004 -> "0.3").
pub fn tick_label(v: f64) -> String {
    let s = format!("{:.4}", v);
    let s = s.trim_end_matches('0').trim_end_matches('.');
    if s == "-0" { "0".into() } else { s.into() }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn maps_hit_their_end_stops_and_missing_is_grey() {
        assert_eq!(ColourMap::Viridis.at(0.0), VIRIDIS[0]);
        assert_eq!(ColourMap::Viridis.at(1.0), VIRIDIS[8]);
        assert_eq!(ColourMap::Viridis.at(7.0), VIRIDIS[8]);
        assert_eq!(ColourMap::RedBlue.at(0.5), RDBU[5]);
        assert_eq!(ColourMap::Viridis.at(f64::NAN), MISSING);
        let s = Scale::symmetric(5.0, "v");
        assert_eq!(s.colour(-5.0), RDBU[0]);
        assert_eq!(s.colour(f64::INFINITY), MISSING);
    }

    /// Positive is red and negative blue, at both ends, here and in the
    /// dashboard's diverging table (assets/dashboard/scale.js), so a signed
    /// quantity reads the same in a server figure and on screen.
    #[test]
    fn diverging_scales_agree_with_the_dashboard() {
        let js = include_str!("../../assets/dashboard/scale.js");
        let table = &js[js.find("const RDBU = [").unwrap()..];
        let table = &table[..table.find("];").unwrap()];
        let rows: Vec<Vec<u8>> = table
            .split('[')
            .skip(2)
            .map(|r| {
                r[..r.find(']').unwrap()]
                    .split(',')
                    .map(|v| v.trim().parse().unwrap())
                    .collect()
            })
            .collect();
        let (neg, pos) = (&rows[0], &rows[rows.len() - 1]);
        assert!(neg[2] > neg[0] && pos[0] > pos[2], "dashboard: {rows:?}");
        let s = Scale::symmetric(2.0, "v");
        let (n, p) = (s.colour(-2.0), s.colour(2.0));
        assert!(n.2 > n.0 && p.0 > p.2, "server: {n:?} at -2, {p:?} at +2");
    }

    #[test]
    fn scales_survive_empty_and_degenerate_data() {
        let s = Scale::from_zero(&[f64::NAN], "N");
        assert_eq!((s.lo, s.hi), (0.0, 1.0));
        assert_eq!(Scale::from_zero(&[0.0, 0.0], "N").colour(0.0), VIRIDIS[0]);
        assert_eq!(Scale::symmetric(0.0, "v").hi, 1.0);
    }

    #[test]
    fn ticks_are_round_and_cover_the_range() {
        assert_eq!(
            nice_ticks(0.0, 1.0, 5),
            vec![0.0, 0.2, 0.4, 0.6000000000000001, 0.8, 1.0]
        );
        assert_eq!(nice_ticks(0.0, 63.0, 5), vec![0.0, 20.0, 40.0, 60.0]);
        assert_eq!(tick_label(0.6000000000000001), "0.6");
        assert_eq!(tick_label(-0.0), "0");
        assert_eq!(nice_ticks(3.0, 3.0, 5), vec![3.0]);
    }
}
