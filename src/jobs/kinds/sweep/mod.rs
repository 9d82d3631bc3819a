//! What the sweep kinds (`vectormap`, `vectormap_stats`) share: a sweep of
//! directions over one or more force problems, split into chunks of whole
//! sweep chunks (`SWEEP_CHUNK` directions, starting at a multiple of it) that
//! any worker computes with a fresh solver in direction order, so the merged
//! result of a split job equals the same job run whole, bit for bit
//! (`Sweep::plan`, `Sweep::run_chunk`, `Sweep::merge`); the stored
//! documents (`doc`), the merge of partial vectormaps (`merge`), the request
//! checks (`request`), the JSON pieces and table (`result`) and the sphere
//! figures (`figures`) both kinds serve.

pub mod doc;
pub mod figures;
pub mod merge;
pub mod request;
pub mod result;

use std::time::Instant;

use nalgebra::DMatrix;
use serde_json::json;

use self::doc::status_codes;
use self::merge::{Merged, PartBounds, merge_parts};
use crate::control::Control;
use crate::feasibility::vectormap::{SWEEP_CHUNK, vectormap_in_order, visiting_order};
use crate::feasibility::{DirectionStatus, ForceProblem, SweepSpec, Vectormap};
use crate::jobs::error::RunError;
use crate::jobs::split::{ChunkError, ChunkSize, Part};
use crate::lp::choice::{SolverChoice, make_solver};
use crate::result::codec::{FRAME_VALUES, ResultDoc};
use crate::result::layout::{Bound, Field, PartArray};
use crate::sphere::Directions;
use crate::store::{ChunkPlan, ChunkRecord};

/// What a sweep job computes: one vectormap per problem on the directions.
pub(crate) struct Sweep<'a> {
    pub problems: Vec<&'a ForceProblem>,
    pub(crate) specs: Vec<SweepSpec>,
    pub directions: &'a Directions,
    pub solver: SolverChoice,
}

impl Sweep<'_> {
    /// LP solves per direction, over all problems: the max-force LP and two
    /// per muscle and alpha, sum of 1 + 2 * alphas * muscles (an estimate:
    /// bounds implied at the optimum are not solved).
    pub(crate) fn lps_per_direction(&self) -> u64 {
        self.specs
            .iter()
            .map(|s| 1 + 2 * (s.alphas.len() * s.muscles.len()) as u64)
            .sum()
    }

    /// The chunks, in direction order; None when no more directions than one
    /// chunk. A chunk holds about `size.lps()` LP solves
    /// ([`ChunkSize::directions`]), so a light sweep is cut into fewer,
    /// longer chunks than a heavy one. Units are the job's progress units
    /// (directions times models), so they sum to `Job::total_work`.
    pub(crate) fn plan(&self, size: ChunkSize) -> Option<Vec<ChunkPlan>> {
        let n = self.directions.len();
        let per = size.directions(self.lps_per_direction());
        if n <= per {
            return None;
        }
        let models = self.problems.len() as u64;
        Some(
            (0..n)
                .step_by(per)
                .map(|start| {
                    let end = (start + per).min(n);
                    ChunkPlan {
                        start: start as u64,
                        end: end as u64,
                        units: (end - start) as u64 * models,
                    }
                })
                .collect(),
        )
    }

    /// The directions of a chunk, checked against the job.
    fn chunk_directions(&self, start: u64, end: u64) -> Result<Directions, ChunkError> {
        let (s, e) = (start as usize, end as usize);
        if s >= e || e > self.directions.len() || !s.is_multiple_of(SWEEP_CHUNK) {
            return Err(ChunkError::Gap(format!(
                "chunk {s}..{e} of {} directions",
                self.directions.len()
            )));
        }
        // Positions s..e of the whole job's visiting order, so the chunk repeats the
        // whole sweep's solves (see `visiting_order`).
        Ok(Directions(
            visiting_order(self.directions).1.0[s..e].to_vec(),
        ))
    }

    /// Computes one chunk and encodes its partial result (per model `i`:
    /// arrays `i/max_force`, `i/min_force`, `i/status`, `i/alpha_status`,
    /// `i/activation`, `i/lower`, `i/upper` in `Vectormap` layout; meta
    /// `lp_count`, `implied_bounds`, `fallbacks`, `compute_s`).
    pub(crate) fn run_chunk(
        &self,
        chunk: &ChunkRecord,
        control: &Control,
    ) -> Result<Vec<u8>, RunError> {
        let t0 = Instant::now();
        let dirs = self.chunk_directions(chunk.start, chunk.end)?;
        control.set_total((dirs.len() * self.problems.len()) as u64);
        let choice = self.solver;
        let mut doc = ResultDoc::new(json!({}));
        let (mut lps, mut implied, mut fallbacks) = (vec![], vec![], vec![]);
        for (i, (p, s)) in self.problems.iter().zip(&self.specs).enumerate() {
            let identity: Vec<usize> = (0..dirs.len()).collect();
            let vm = vectormap_in_order(p, &dirs, &identity, s, &|| make_solver(choice), control)?;
            let (n, cols) = vm.activation_at_max.shape();
            let act: Vec<f64> = (0..n)
                .flat_map(|k| (0..cols).map(move |j| (k, j)))
                .map(|(k, j)| vm.activation_at_max[(k, j)])
                .collect();
            let part = |array| Field::Part { model: i, array };
            doc.push(part(PartArray::MaxForce), vec![n], vm.max_force.clone());
            doc.push(part(PartArray::MinForce), vec![n], vm.min_force.clone());
            doc.push(part(PartArray::Status), vec![n], status_codes(&vm.status));
            let alpha_codes = status_codes(&vm.alpha_status);
            let n_codes = alpha_codes.len();
            doc.push(part(PartArray::AlphaStatus), vec![n_codes], alpha_codes);
            doc.push(part(PartArray::Activation), vec![n, cols], act);
            for (bound, data) in [(Bound::Lower, vm.lower), (Bound::Upper, vm.upper)] {
                doc.push(part(PartArray::Bound(bound)), vec![data.len()], data);
            }
            lps.push(vm.lp_count);
            implied.push(vm.implied_bounds);
            fallbacks.push(vm.fallbacks);
        }
        doc.meta = json!({
            "lp_count": lps,
            "implied_bounds": implied,
            "fallbacks": fallbacks,
            "compute_s": t0.elapsed().as_secs_f64(),
        });
        Ok(doc.encode())
    }

    /// Per model, the vectormap of all `parts` (their chunks in direction
    /// order), in the job's direction order. With `encode` the bound series
    /// come compressed ([`merge::EncodedBounds`]) rather than in the maps.
    pub fn merge(&self, parts: &[Part], encode: bool) -> Result<Vec<Merged>, ChunkError> {
        let heads = {
            use rayon::prelude::*;
            parts
                .par_iter()
                .map(|p| self.heads(p))
                .collect::<Result<Vec<_>, _>>()?
        };
        let mut per_model: Vec<Vec<Vectormap>> = vec![vec![]; self.problems.len()];
        for part_heads in heads {
            for (all, vm) in per_model.iter_mut().zip(part_heads) {
                all.push(vm);
            }
        }
        let stored: Vec<_> = parts.iter().map(|p| &p.stored).collect();
        // The parts follow the visiting order; the result follows the caller's.
        let order = &visiting_order(self.directions).0;
        per_model
            .iter()
            .enumerate()
            .map(|(model, heads)| {
                let bounds = PartBounds {
                    heads,
                    parts: &stored,
                    model,
                };
                merge_parts(heads, &bounds, order, encode)
            })
            .collect()
    }

    /// A chunk's partial result decoded: per model the vectormap of its
    /// chunk, whose bound series are decoded only when a series is shorter
    /// than a frame (else `lower` and `upper` are empty and the merge decodes
    /// them a series at a time from the stored part, see [`PartBounds`]),
    /// each array checked to have its length.
    fn heads(&self, part: &Part) -> Result<Vec<Vectormap>, ChunkError> {
        let chunk = &part.chunk;
        let dirs = self.chunk_directions(chunk.start, chunk.end)?;
        let n = dirs.len();
        let count = |key: &str, i: usize| part.stored.meta[key][i].as_u64();
        let mut heads = vec![];
        for (i, (p, s)) in self.problems.iter().zip(&self.specs).enumerate() {
            let field = |array| Field::Part { model: i, array };
            let array = |array| part.array(&field(array));
            let max_force = array(PartArray::MaxForce)?;
            let (codes, act) = (array(PartArray::Status)?, array(PartArray::Activation)?);
            let min_force = array(PartArray::MinForce)?;
            let alpha_codes = array(PartArray::AlphaStatus)?;
            let cols = p.n_muscles();
            let bounds = s.alphas.len() * s.muscles.len() * n;
            let bound_len = |b| part.stored.len(&field(PartArray::Bound(b)));
            // A series shorter than a frame shares its frames with others: each
            // would be decoded again for every series it holds.
            let (lower, upper) = if n < FRAME_VALUES {
                let lower = array(PartArray::Bound(Bound::Lower))?;
                (lower, array(PartArray::Bound(Bound::Upper))?)
            } else {
                (vec![], vec![])
            };
            if max_force.len() != n
                || min_force.len() != n
                || alpha_codes.len() != s.alphas.len() * n
                || codes.len() != n
                || act.len() != n * cols
                || bound_len(Bound::Lower) != Some(bounds)
                || bound_len(Bound::Upper) != Some(bounds)
            {
                return Err(part.corrupt("arrays of the wrong length".into()));
            }
            let statuses = |codes: &[f64]| {
                codes
                    .iter()
                    .map(|&c| DirectionStatus::from_code(c))
                    .collect::<Option<Vec<_>>>()
                    .ok_or_else(|| part.corrupt("unknown direction status".into()))
            };
            let (status, alpha_status) = (statuses(&codes)?, statuses(&alpha_codes)?);
            let counted = |key: &str| count(key, i).ok_or_else(|| part.corrupt(key.into()));
            heads.push(Vectormap {
                directions: dirs.clone(),
                max_force,
                min_force,
                activation_at_max: DMatrix::from_row_slice(n, cols, &act),
                status,
                alphas: s.alphas.clone(),
                alpha_status,
                muscles: s.muscles.iter().map(|&j| p.muscles[j].clone()).collect(),
                lower,
                upper,
                lp_count: counted("lp_count")?,
                // Absent in chunks stored before bounds were implied: none were.
                implied_bounds: count("implied_bounds", i).unwrap_or(0),
                fallbacks: counted("fallbacks")?,
            });
        }
        Ok(heads)
    }
}

#[cfg(test)]
pub(super) mod tests {
    use super::*;
    use crate::jobs::inputs::MemoryInputs;
    use crate::jobs::run::{self, run};
    use crate::jobs::spec::{Prepared, prepare};
    use crate::model::{LimbModel, content_id};
    use crate::result::codec::StoredResult;
    use serde_json::Value;

    pub(in crate::jobs::kinds::sweep) fn demo_json() -> Value {
        let path = concat!(env!("CARGO_MANIFEST_DIR"), "/examples/demo-leg.json");
        serde_json::from_slice(&std::fs::read(path).expect("demo model")).expect("json")
    }

    pub(in crate::jobs::kinds::sweep) fn bits(v: &[f64]) -> Vec<u64> {
        v.iter().map(|x| x.to_bits()).collect()
    }

    /// The demo model and a stronger copy, as stored inputs, and their ids.
    fn demo_inputs() -> (MemoryInputs, Vec<String>) {
        let demo = demo_json();
        let mut other = demo.clone();
        other["name"] = json!("demo-leg-stronger");
        other["muscles"][0]["max_isometric_force"] =
            json!(other["muscles"][0]["max_isometric_force"].as_f64().unwrap() * 1.5);
        let mut inputs = MemoryInputs::default();
        let mut ids = vec![];
        for m in [&demo, &other] {
            let canonical = LimbModel::from_json_bytes(&serde_json::to_vec(m).unwrap())
                .unwrap()
                .to_canonical_json();
            let id = content_id("m_", &canonical);
            inputs
                .0
                .insert(id.clone(), serde_json::to_vec(&canonical).unwrap());
            ids.push(id);
        }
        (inputs, ids)
    }

    /// The partial results of `planned`'s chunks, each computed and encoded.
    fn run_chunks(
        prepared: &Prepared,
        planned: &[ChunkPlan],
    ) -> Vec<(ChunkRecord, Option<Vec<u8>>)> {
        planned
            .iter()
            .enumerate()
            .map(|(i, c)| {
                let chunk = ChunkRecord {
                    job_id: prepared.id.clone(),
                    index: i as u32,
                    start: c.start,
                    end: c.end,
                };
                let bytes = run::run_chunk(&prepared.spec, &chunk, &Control::new()).unwrap();
                (chunk, Some(bytes))
            })
            .collect()
    }

    /// Every array of `merged` equals `whole`'s, bit for bit, and so do they
    /// stored and opened again.
    fn assert_same_doc(merged: &ResultDoc, whole: &ResultDoc) {
        assert_eq!(merged.arrays.len(), whole.arrays.len());
        let stored = [merged, whole].map(|d| StoredResult::open(d.encode()).unwrap());
        for (a, b) in merged.arrays.iter().zip(&whole.arrays) {
            assert_eq!((&a.field, &a.shape), (&b.field, &b.shape));
            assert_eq!(bits(&a.values()), bits(&b.values()), "{}", a.field);
            let [from_merged, from_whole] = stored.each_ref().map(|s| s.array(&a.field).unwrap());
            assert_eq!(bits(&from_merged), bits(&from_whole), "{} stored", a.field);
        }
        assert_eq!(merged.meta["lp_count"], whole.meta["lp_count"]);
        assert_eq!(merged.meta["implied_bounds"], whole.meta["implied_bounds"]);
    }

    /// Parts whose series span several frames, starting mid-frame (8,448
    /// directions: 1 + 1/32 frames), with a short last part: the merge decodes
    /// the long parts' bounds a series at a time and the short one's whole,
    /// and stores the numbers of the job run whole.
    #[tokio::test]
    async fn merges_of_parts_longer_than_a_frame_store_the_numbers_of_whole_runs() {
        let (inputs, ids) = demo_inputs();
        let part = 33 * SWEEP_CHUNK;
        assert!(part > FRAME_VALUES && !part.is_multiple_of(FRAME_VALUES));
        let n = 2 * part + 700;
        let request = json!({"kind": "vectormap", "model": ids[0], "directions": {"fibonacci": n},
                             "alphas": [0.6, 1.0], "muscles": ["flexor", "knee_extensor", "dorsiflexor"]});
        let prepared = prepare(&request, &inputs).await.unwrap();
        let whole = run(
            &prepared.spec,
            &prepared.id,
            &prepared.params,
            &Control::new(),
        )
        .unwrap();
        // LPs per direction: 1 + 2 x 2 alphas x 3 muscles.
        let w = 13;
        let planned = run::plan(
            &prepared.spec,
            ChunkSize::new(33 * w * SWEEP_CHUNK as u64).unwrap(),
        )
        .unwrap();
        let lens: Vec<u64> = planned.iter().map(|c| c.end - c.start).collect();
        assert_eq!(lens, [part as u64, part as u64, 700]);
        let parts = run_chunks(&prepared, &planned);
        let merged = run::merge(&prepared.spec, &prepared.id, &prepared.params, parts).unwrap();
        assert_same_doc(&merged, &whole);
    }

    /// Planned, computed chunk by chunk, encoded, decoded and merged: the stored
    /// result's arrays equal those of the job run whole, for both sweep kinds.
    #[tokio::test]
    async fn split_jobs_store_the_numbers_of_whole_runs() {
        let (inputs, ids) = demo_inputs();
        let n = 2 * SWEEP_CHUNK + 7;
        // With the LPs per direction of each: 1 + 2 x 2 alphas x 8 muscles,
        // and 2 models x (1 + 2 x 8 muscles).
        for (request, w) in [
            (
                json!({"kind": "vectormap", "model": ids[0], "directions": {"fibonacci": n}, "alphas": [0.7, 1.0]}),
                33,
            ),
            (
                json!({"kind": "vectormap_stats", "models": ids, "directions": {"fibonacci": n}, "alphas": [1.0]}),
                34,
            ),
        ] {
            let prepared = prepare(&request, &inputs).await.unwrap();
            let whole = run(
                &prepared.spec,
                &prepared.id,
                &prepared.params,
                &Control::new(),
            )
            .unwrap();
            // One sweep chunk of the heavier request's work (2 models x (1 + 2 x 8
            // muscles)) per chunk: 3 chunks of 256, 256 and 7 directions for both.
            let size = ChunkSize::new(34 * SWEEP_CHUNK as u64).unwrap();
            let planned = run::plan(&prepared.spec, size).unwrap();
            assert_eq!(planned.len(), 3);
            // Two sweep chunks of its own work: 2 chunks.
            let size = ChunkSize::new(2 * w * SWEEP_CHUNK as u64).unwrap();
            assert_eq!(run::plan(&prepared.spec, size).unwrap().len(), 2);
            assert_eq!(
                planned.iter().map(|c| c.units).sum::<u64>(),
                prepared.spec.total_work()
            );
            let parts = run_chunks(&prepared, &planned);
            let merged = run::merge(
                &prepared.spec,
                &prepared.id,
                &prepared.params,
                parts.clone(),
            )
            .unwrap();
            assert_same_doc(&merged, &whole);
            // A missing chunk is an error, not a short result.
            let mut gappy = parts;
            gappy.remove(1);
            assert!(run::merge(&prepared.spec, &prepared.id, &prepared.params, gappy).is_err());
        }
        assert!(
            run::plan(
                &prepare(
                    &json!({"kind": "vectormap", "model": ids[0], "directions": {"fibonacci": 10}}),
                    &inputs
                )
                .await
                .unwrap()
                .spec,
                ChunkSize::default()
            )
            .is_none()
        );
    }
}
