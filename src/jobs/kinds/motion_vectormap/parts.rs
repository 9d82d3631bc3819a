//! A `motion_vectormap` chunk's partial result: its frames' [`FrameMap`]s as
//! binary arrays (so the merge reads back the computed bits), one row per
//! frame: `max_force` (directions), `bound_ranges` (4 per muscle and alpha)
//! and `frame` (peak force, peak direction index, directions not ok,
//! volume, LPs, implied bounds, fallbacks, pruned bounds; NaN for none).

use std::time::Instant;

use crate::feasibility::motion_map::{FrameMap, RANGE_VALUES};
use crate::jobs::split::{ChunkError, Part, encode_part};
use crate::result::codec::ResultDoc;
use crate::result::layout::Field;

/// Values per frame in the `frame` array.
const FRAME_VALUES: usize = 8;

/// Values per frame in parts stored before the count of pruned bounds (read
/// as none pruned, so a job queued across an upgrade keeps its parts).
const FRAME_VALUES_BEFORE_PRUNING: usize = 7;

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
            m.pruned_bounds as f64,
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
    let width = [FRAME_VALUES, FRAME_VALUES_BEFORE_PRUNING]
        .into_iter()
        .find(|w| rows.len() == c * w);
    let (Some(width), true, true) = (width, max_force.len() == c * n, ranges.len() == c * r) else {
        return Err(part.corrupt("arrays of the wrong length".into()));
    };
    let some = |x: f64| (!x.is_nan()).then_some(x);
    Ok((0..c)
        .map(|i| {
            let row = &rows[i * width..(i + 1) * width];
            FrameMap {
                max_force: max_force[i * n..(i + 1) * n].to_vec(),
                peak: some(row[0]).zip(some(row[1]).map(|k| k as usize)),
                not_ok: row[2] as u64,
                bound_ranges: ranges[i * r..(i + 1) * r].to_vec(),
                volume: some(row[3]),
                lp_count: row[4] as u64,
                implied_bounds: row[5] as u64,
                fallbacks: row[6] as u64,
                pruned_bounds: row.get(7).map_or(0, |&x| x as u64),
            }
        })
        .collect())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::result::codec::StoredResult;
    use crate::store::ChunkRecord;

    fn part(bytes: Vec<u8>, frames: u64) -> Part {
        Part {
            chunk: ChunkRecord {
                job_id: "j".into(),
                index: 0,
                start: 0,
                end: frames,
            },
            stored: StoredResult::open(bytes).unwrap(),
            compute_s: 0.0,
        }
    }

    /// Frames round-trip through a part; a part written before the count of
    /// pruned bounds (7 values a frame) still decodes, with none pruned.
    #[test]
    fn frames_round_trip_and_older_parts_decode() {
        let frame = |k: u64| FrameMap {
            max_force: vec![1.0 + k as f64, f64::NAN],
            peak: Some((1.0 + k as f64, 0)),
            not_ok: 1,
            bound_ranges: vec![0.0, 0.5, 0.25, 1.0],
            volume: None,
            lp_count: 10 + k,
            implied_bounds: 20,
            pruned_bounds: 30 + k,
            fallbacks: 0,
        };
        let maps = vec![frame(0), frame(1)];
        let shape = Shape {
            directions: 2,
            ranges: 1,
        };
        let back = decode(&part(encode(&maps, Instant::now()), 2), shape).unwrap();
        assert_eq!(
            format!("{back:?}"),
            format!("{maps:?}"),
            "NaN-aware equality"
        );
        let mut doc = ResultDoc::new(serde_json::json!({}));
        doc.push(field("max_force"), vec![1, 2], vec![2.0, 3.0]);
        doc.push(field("bound_ranges"), vec![1, 4], vec![0.0, 0.5, 0.25, 1.0]);
        let old_row = vec![3.0, 1.0, 0.0, f64::NAN, 7.0, 8.0, 0.0];
        doc.push(field("frame"), vec![1, 7], old_row);
        let old = decode(&part(encode_part(doc, Instant::now()), 1), shape).unwrap();
        assert_eq!((old[0].lp_count, old[0].implied_bounds), (7, 8));
        assert_eq!((old[0].pruned_bounds, old[0].peak), (0, Some((3.0, 1))));
        let mut doc = ResultDoc::new(serde_json::json!({}));
        doc.push(field("max_force"), vec![1, 2], vec![2.0, 3.0]);
        doc.push(field("bound_ranges"), vec![1, 4], vec![0.0; 4]);
        doc.push(field("frame"), vec![1, 6], vec![0.0; 6]);
        assert!(decode(&part(encode_part(doc, Instant::now()), 1), shape).is_err());
    }
}
