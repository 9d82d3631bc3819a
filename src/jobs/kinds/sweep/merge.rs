//! The merge of partial vectormaps of consecutive ranges of a sweep's
//! visiting order into the vectormap of their union, in the caller's
//! direction order, with the bound series kept or compressed as gathered.

use nalgebra::DMatrix;

use crate::feasibility::vectormap::{alpha_one, spread, widen};
use crate::feasibility::{DirectionStatus, Vectormap};
use crate::jobs::split::ChunkError;
use crate::result::codec::{FrameCoder, Frames, StoredResult};
use crate::result::layout::{Bound, Field, PartArray};
use crate::sphere::Directions;

/// Model `model`'s bound series, one per part: those of its `heads` where
/// decoded, else from the stored `parts`, one series (the frames that hold it)
/// at a time, so the merge does not hold the parts' bounds whole (~320 MB at
/// 100,000 directions of the paper's sweep).
pub(super) struct PartBounds<'a> {
    pub(crate) heads: &'a [Vectormap],
    pub parts: &'a [&'a StoredResult],
    pub model: usize,
}

impl PartBounds<'_> {
    /// Part `p`'s series of muscle `mi` (the upper bounds or the lower), all
    /// alphas: [alphas x m] values for the part's m directions in its order.
    /// They are decoded into `buf` unless the part's head holds them.
    fn block<'a>(
        &'a self,
        p: usize,
        upper: bool,
        mi: usize,
        buf: &'a mut Vec<f64>,
    ) -> Result<&'a [f64], ChunkError> {
        let head = &self.heads[p];
        let len = head.n_dirs() * head.alphas.len();
        let range = mi * len..(mi + 1) * len;
        if head.lower.len() == len * head.muscles.len() {
            let v = if upper { &head.upper } else { &head.lower };
            return Ok(&v[range]);
        }
        let bound = if upper { Bound::Upper } else { Bound::Lower };
        let field = Field::Part {
            model: self.model,
            array: PartArray::Bound(bound),
        };
        self.parts[p]
            .range_into(&field, range, buf)
            .map_err(|e| ChunkError::Corrupt(e.to_string()))
    }

    /// Muscle `mi`'s series of all parts (its upper bounds or its lower),
    /// gathered into `out`, [alphas x n] in the caller's order: the value at
    /// position i of part p goes to direction `spans[p][i]`.
    fn gather(
        &self,
        spans: &[&[usize]],
        upper: bool,
        mi: usize,
        out: &mut [f64],
        buf: &mut Vec<f64>,
    ) -> Result<(), ChunkError> {
        let n: usize = spans.iter().map(|to| to.len()).sum();
        for (p, to) in spans.iter().enumerate() {
            if to.is_empty() {
                continue;
            }
            let block = self.block(p, upper, mi, buf)?;
            for (series, out) in block.chunks_exact(to.len()).zip(out.chunks_exact_mut(n)) {
                for (&k, &x) in to.iter().zip(series) {
                    out[k] = x;
                }
            }
        }
        Ok(())
    }
}

/// Joins vectormaps of consecutive ranges of a sweep's visiting `order`
/// (same alphas and muscles) into the vectormap of their union, in the
/// caller's order: the value at visiting position i goes to direction
/// `order[i]`. One pass over the values, written in place (the bound series
/// and activation columns in parallel). Pure: the merged map equals the map
/// computed over the union at once when every part starts at a multiple of
/// `SWEEP_CHUNK`.
pub fn merge_vectormaps(parts: &[Vectormap], order: &[usize]) -> Result<Vectormap, ChunkError> {
    let bounds = PartBounds {
        heads: parts,
        parts: &[],
        model: 0,
    };
    Ok(merge_parts(parts, &bounds, order, false)?.map)
}

/// A merged vectormap, its bound series either in the map or compressed.
pub(crate) struct Merged {
    /// With `encoded`, its `lower` and `upper` are empty.
    pub map: Vectormap,
    pub(crate) encoded: Option<EncodedBounds>,
}

/// A merged vectormap's bound series compressed as the merge gathers them
/// from the parts, a muscle at a time: the merge then skips writing the
/// whole map's (~300 MB at 100,000 directions of the paper's sweep) for
/// encoding to read again.
pub(crate) struct EncodedBounds {
    /// Per muscle, its lower and upper bounds, [alphas x n] each (the rows
    /// `Vectormap::lower` and `upper` would hold).
    pub arrays: Vec<[Frames; 2]>,
    /// `Vectormap::width_at_max` of the merged map.
    pub width_at_max: Vec<f64>,
}

/// `merge_vectormaps` of `parts` whose bound series come from `bounds`; with
/// `encode`, those series are compressed ([`EncodedBounds`]) rather than kept.
pub(super) fn merge_parts(
    parts: &[Vectormap],
    bounds: &PartBounds<'_>,
    order: &[usize],
    encode: bool,
) -> Result<Merged, ChunkError> {
    use rayon::prelude::*;
    let first = parts
        .first()
        .ok_or_else(|| ChunkError::Gap("no parts".into()))?;
    let cols = first.activation_at_max.ncols();
    if let Some(bad) = parts.iter().find(|p| {
        p.alphas != first.alphas
            || p.muscles != first.muscles
            || p.activation_at_max.ncols() != cols
    }) {
        return Err(ChunkError::Mismatch(format!(
            "alphas {:?} / muscles {:?} vs {:?} / {:?}",
            bad.alphas, bad.muscles, first.alphas, first.muscles
        )));
    }
    let n: usize = parts.iter().map(Vectormap::n_dirs).sum();
    if !crate::feasibility::vectormap::is_permutation(order, n) {
        return Err(ChunkError::Mismatch(format!(
            "{n} directions in the parts, {} in the order (a permutation of them)",
            order.len()
        )));
    }
    let (n_a, n_m) = (first.alphas.len(), first.muscles.len());
    // Each part with the slice of `order` its positions map through.
    let mut spans = Vec::with_capacity(parts.len());
    let mut off = 0;
    for p in parts {
        spans.push((p, &order[off..off + p.n_dirs()]));
        off += p.n_dirs();
    }
    let to: Vec<&[usize]> = spans.iter().map(|(_, to)| *to).collect();
    // Row `row` of n values of every part (`series(p, row)`) scattered to the caller's positions.
    let scatter = |out: &mut [f64], series: &dyn Fn(&Vectormap) -> &[f64]| {
        for (p, to) in &spans {
            for (&k, &x) in to.iter().zip(series(p)) {
                out[k] = x;
            }
        }
    };
    // Every value is written below (`order` is a permutation of 0..n and the
    // parts cover it), so the large arrays start as zeroed pages rather than
    // being filled first (~300 MB at 100,000 directions).
    let series = if encode { 0 } else { n_m * n_a * n };
    let mut vm = Vectormap {
        directions: Directions(vec![nalgebra::Vector3::zeros(); n]),
        max_force: vec![f64::NAN; n],
        min_force: vec![f64::NAN; n],
        activation_at_max: DMatrix::from_vec(n, cols, vec![0.0; n * cols]),
        status: vec![DirectionStatus::Failed; n],
        alphas: first.alphas.clone(),
        alpha_status: vec![DirectionStatus::Failed; n_a * n],
        muscles: first.muscles.clone(),
        lower: vec![0.0; series],
        upper: vec![0.0; series],
        lp_count: parts.iter().map(|p| p.lp_count).sum(),
        implied_bounds: parts.iter().map(|p| p.implied_bounds).sum(),
        fallbacks: parts.iter().map(|p| p.fallbacks).sum(),
    };
    for (p, to) in &spans {
        for (pos, &k) in to.iter().enumerate() {
            vm.directions.0[k] = p.directions.0[pos];
            vm.status[k] = p.status[pos];
        }
        let m = p.n_dirs();
        for ai in 0..n_a {
            let (src, dst) = (&p.alpha_status[ai * m..], &mut vm.alpha_status[ai * n..]);
            for (&k, &st) in to.iter().zip(src) {
                dst[k] = st;
            }
        }
    }
    scatter(&mut vm.max_force, &|p| &p.max_force);
    scatter(&mut vm.min_force, &|p| &p.min_force);
    if n > 0 {
        // Column-major: column j of every part is contiguous.
        let act = vm.activation_at_max.as_mut_slice();
        act.par_chunks_mut(n).enumerate().for_each(|(j, out)| {
            scatter(out, &|p| {
                let m = p.n_dirs();
                &p.activation_at_max.as_slice()[j * m..(j + 1) * m]
            })
        });
        if !encode {
            // [(mi * n_a + ai) * n + k]: one muscle's series per block of n_a rows.
            let blocks = vm
                .lower
                .par_chunks_mut(n_a * n)
                .zip(vm.upper.par_chunks_mut(n_a * n));
            blocks
                .enumerate()
                .try_for_each_init(Vec::new, |buf, (mi, (lower, upper))| {
                    bounds.gather(&to, false, mi, lower, buf)?;
                    bounds.gather(&to, true, mi, upper, buf)
                })?;
        }
    }
    let encoded = encode
        .then(|| encode_bounds(bounds, &to, n_m, &vm.alphas))
        .transpose()?;
    Ok(Merged { map: vm, encoded })
}

/// The bound series of `n_m` muscles gathered from the parts
/// ([`PartBounds::gather`]) and compressed, in parallel over the muscles;
/// each thread holds one muscle's [alphas x n] lower and upper bounds, and
/// each muscle's alpha = 1 ranges are kept to fold `width_at_max` in muscle
/// order.
fn encode_bounds(
    bounds: &PartBounds<'_>,
    to: &[&[usize]],
    n_m: usize,
    alphas: &[f64],
) -> Result<EncodedBounds, ChunkError> {
    use rayon::prelude::*;
    let n: usize = to.iter().map(|t| t.len()).sum();
    let len = alphas.len() * n;
    let one = alpha_one(alphas).map(|ai| ai * n..(ai + 1) * n);
    let per_muscle = (0..n_m)
        .into_par_iter()
        .map_init(
            || {
                (
                    FrameCoder::new(),
                    vec![0.0; len],
                    vec![0.0; len],
                    Vec::new(),
                )
            },
            |(coder, lower, upper, buf), mi| {
                bounds.gather(to, false, mi, lower, buf)?;
                bounds.gather(to, true, mi, upper, buf)?;
                let at_max = one
                    .clone()
                    .map(|r| spread(&lower[r.clone()], &upper[r]).collect::<Vec<_>>());
                Ok(([coder.frames(lower), coder.frames(upper)], at_max))
            },
        )
        .collect::<Result<Vec<_>, ChunkError>>()?;
    let mut width_at_max = vec![if one.is_some() { 0.0 } else { f64::NAN }; n];
    let mut arrays = Vec::with_capacity(n_m);
    for (frames, at_max) in per_muscle {
        if let Some(ranges) = at_max {
            widen(&mut width_at_max, ranges);
        }
        arrays.push(frames);
    }
    Ok(EncodedBounds {
        arrays,
        width_at_max,
    })
}

#[cfg(test)]
mod tests {
    use super::super::tests::{bits, demo_json};
    use super::*;
    use crate::control::Control;
    use crate::feasibility::vectormap::{SWEEP_CHUNK, vectormap_in_order, visiting_order};
    use crate::feasibility::{ActivationLimits, ForceProblem, SweepSpec};
    use crate::lp::clarabel::Clarabel;
    use crate::model::LimbModel;
    use crate::result::codec::ResultDoc;
    use serde_json::json;

    /// Field by field, comparing floats by their bits (NaN included).
    fn assert_same(a: &Vectormap, b: &Vectormap) {
        assert_eq!(a.directions, b.directions);
        assert_eq!(bits(&a.max_force), bits(&b.max_force));
        assert_eq!(bits(&a.min_force), bits(&b.min_force));
        assert_eq!(a.alpha_status, b.alpha_status);
        assert_eq!(
            bits(a.activation_at_max.as_slice()),
            bits(b.activation_at_max.as_slice())
        );
        assert_eq!(a.status, b.status);
        assert_eq!((&a.alphas, &a.muscles), (&b.alphas, &b.muscles));
        assert_eq!(bits(&a.lower), bits(&b.lower));
        assert_eq!(bits(&a.upper), bits(&b.upper));
        assert_eq!(
            (a.lp_count, a.implied_bounds, a.fallbacks),
            (b.lp_count, b.implied_bounds, b.fallbacks)
        );
    }

    #[test]
    fn merge_of_chunked_vectormaps_equals_the_unchunked_vectormap() {
        let model = LimbModel::from_json_bytes(&serde_json::to_vec(&demo_json()).unwrap()).unwrap();
        let p = ForceProblem::new(&model, &ActivationLimits::default()).unwrap();
        let spec = SweepSpec {
            alphas: vec![0.5, 1.0],
            muscles: vec![0, 3, 5],
        };
        let dirs = Directions::fibonacci(3 * SWEEP_CHUNK + 40);
        let make = || -> Box<dyn crate::lp::LpSolver> { Box::new(Clarabel::new()) };
        let whole =
            crate::feasibility::vectormap(&p, &dirs, &spec, &make, &Control::new()).unwrap();
        // Uneven parts of whole sweep chunks of the visiting order: 2 + 1 + the remainder.
        let shared = visiting_order(&dirs);
        let (order, visited) = (&shared.0, &shared.1);
        let cuts = [0, 2 * SWEEP_CHUNK, 3 * SWEEP_CHUNK, dirs.len()];
        let parts: Vec<Vectormap> = cuts
            .windows(2)
            .map(|w| {
                let sub = Directions(visited.0[w[0]..w[1]].to_vec());
                let identity: Vec<usize> = (0..sub.len()).collect();
                vectormap_in_order(&p, &sub, &identity, &spec, &make, &Control::new()).unwrap()
            })
            .collect();
        assert_same(&merge_vectormaps(&parts, order).unwrap(), &whole);
        // Compressed as gathered, with an empty part among them: the frames
        // hold the whole map's rows, and its width at maximal force.
        let empty = Directions(vec![]);
        let none = vectormap_in_order(&p, &empty, &[], &spec, &make, &Control::new()).unwrap();
        let with_empty = [&parts[..1], &[none], &parts[1..]].concat();
        let bounds = PartBounds {
            heads: &with_empty,
            parts: &[],
            model: 0,
        };
        let merged = merge_parts(&with_empty, &bounds, order, true).unwrap();
        let encoded = merged.encoded.expect("encoded");
        assert!(merged.map.lower.is_empty() && merged.map.upper.is_empty());
        assert_eq!(bits(&encoded.width_at_max), bits(&whole.width_at_max()));
        let row = spec.alphas.len() * dirs.len();
        for (mi, [lower, upper]) in encoded.arrays.iter().enumerate() {
            let mut doc = ResultDoc::new(json!({}));
            doc.push_frames(Field::LatDeg, vec![row], lower.clone());
            doc.push_frames(Field::LonDeg, vec![row], upper.clone());
            let rows = mi * row..(mi + 1) * row;
            assert_eq!(
                bits(&doc.arrays[0].values()),
                bits(&whole.lower[rows.clone()])
            );
            assert_eq!(bits(&doc.arrays[1].values()), bits(&whole.upper[rows]));
        }
        assert!(matches!(
            merge_vectormaps(&[], order),
            Err(ChunkError::Gap(_))
        ));
        assert!(matches!(
            merge_vectormaps(&parts, &order[1..]),
            Err(ChunkError::Mismatch(_))
        ));
    }
}
