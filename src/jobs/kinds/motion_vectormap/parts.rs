//! A `motion_vectormap` chunk's partial result: its frames' [`FrameMap`]s as
//! binary arrays (so the merge reads back the computed bits), one row per
//! frame: `max_force` (directions), `bound_ranges` (4 per muscle and alpha)
//! and `frame` (peak force, peak direction index, directions not ok,
//! volume, LPs, implied bounds, fallbacks; NaN for none).

use std::time::Instant;

use crate::feasibility::motion_map::{FrameMap, RANGE_VALUES};
use crate::jobs::split::{ChunkError, Part, encode_part};
use crate::result::codec::ResultDoc;
use crate::result::layout::Field;

/// Values per frame in the `frame` array.
const FRAME_VALUES: usize = 7;

fn field(name: &str) -> Field {
    Field::Own {
        kind: super::result::KIND.into(),
        name: name.into(),
    }
}

/// The row lengths a job's parts have.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Shape {
    pub directions: usize,
    /// Selected muscles times alphas.
    pub ranges: usize,
}

/// `x` as stored: NaN for none.
fn or_nan(x: Option<f64>) -> f64 {
    x.unwrap_or(f64::NAN)
}

/// The chunk's encoded partial result, computed since `t0`.
pub fn encode(maps: &[FrameMap], t0: Instant) -> Vec<u8> {
    let mut doc = ResultDoc::new(serde_json::json!({}));
    let c = maps.len();
    let cat = |f: &dyn Fn(&FrameMap) -> Vec<f64>| maps.iter().flat_map(f).collect::<Vec<f64>>();
    let n = maps.first().map_or(0, |m| m.max_force.len());
    let r = maps.first().map_or(0, |m| m.bound_ranges.len());
    doc.push(
        field("max_force"),
        vec![c, n],
        cat(&|m| m.max_force.clone()),
    );
    doc.push(
        field("bound_ranges"),
        vec![c, r],
        cat(&|m| m.bound_ranges.clone()),
    );
    let rows = cat(&|m| {
        vec![
            or_nan(m.peak.map(|p| p.0)),
            or_nan(m.peak.map(|p| p.1 as f64)),
            m.not_ok as f64,
            or_nan(m.volume),
            m.lp_count as f64,
            m.implied_bounds as f64,
            m.fallbacks as f64,
        ]
    });
    doc.push(field("frame"), vec![c, FRAME_VALUES], rows);
    encode_part(doc, t0)
}

/// The frames of `part`, checked to have the job's `shape`.
pub fn decode(part: &Part, shape: Shape) -> Result<Vec<FrameMap>, ChunkError> {
    let c = (part.chunk.end - part.chunk.start) as usize;
    let (n, r) = (shape.directions, shape.ranges * RANGE_VALUES);
    let max_force = part.array(&field("max_force"))?;
    let ranges = part.array(&field("bound_ranges"))?;
    let rows = part.array(&field("frame"))?;
    if max_force.len() != c * n || ranges.len() != c * r || rows.len() != c * FRAME_VALUES {
        return Err(part.corrupt("arrays of the wrong length".into()));
    }
    let some = |x: f64| (!x.is_nan()).then_some(x);
    Ok((0..c)
        .map(|i| {
            let row = &rows[i * FRAME_VALUES..(i + 1) * FRAME_VALUES];
            FrameMap {
                max_force: max_force[i * n..(i + 1) * n].to_vec(),
                peak: some(row[0]).zip(some(row[1]).map(|k| k as usize)),
                not_ok: row[2] as u64,
                bound_ranges: ranges[i * r..(i + 1) * r].to_vec(),
                volume: some(row[3]),
                lp_count: row[4] as u64,
                implied_bounds: row[5] as u64,
                fallbacks: row[6] as u64,
            }
        })
        .collect())
}
