//! The `motion_vectormap` kind: the feasible force set along a motion. Per
//! frame, the maximum endpoint force in each direction from the frame's own
//! moment arms, strengths and endpoint Jacobian, each frame's peak and its
//! direction, and optionally the range over directions of chosen muscles'
//! activation bounds at fractions alpha of the maximum and the volume of the
//! frame's force polytope (engine: [`crate::feasibility::motion_map`]).
//! Large jobs split over workers a few frames at a time.

use super::fields::{DirectionsRequest, limits};
use super::motion_frames::{has_jacobians, jacobian_at, pick, require_moment_arms};
use super::prelude::*;
use super::sweep::request::AlphaList;
use super::vectormap::{DEFAULT_ALPHAS, muscle_indices};
use crate::feasibility::motion_map::{FrameMap, motion_map};
use crate::feasibility::{ForceProblem, SweepSpec};
use crate::jobs::cost::{Cost, MAX_MOTION_LP_WORK, motion_sweep};
use crate::lp::choice::{SolverChoice, make_solver};
use crate::sphere::Directions;

mod parts;
mod request;
mod result;

pub use request::Request;
pub(crate) use result::MotionVectormap;

pub(crate) struct Kind;

/// A validated job: one force problem per frame and what each computes.
#[derive(Debug)]
struct MotionVectormapJob {
    model_id: String,
    motion_id: String,
    problems: Vec<ForceProblem>,
    postures: Vec<usize>,
    times: Vec<f64>,
    directions: Directions,
    sweep: SweepSpec,
    volume: bool,
    solver: SolverChoice,
    motion_columns: Value,
}

impl Definition for Kind {
    const NAME: &'static str = result::KIND;
    const SUMMARY: &'static str = "Frame by frame along a motion: the maximum endpoint force per direction, its peak, the range of chosen muscles' activation bounds and the force polytope's volume";
    type Request = Request;
    type Result = super::results::WithProvenance<MotionVectormap>;
}

#[async_trait::async_trait]
impl JobKind for Kind {
    fn example(&self, model: &str, motion: &str) -> Value {
        json!({"model": model, "motion": motion, "directions": {"fibonacci": 2000},
               "frames": {"every": 2}})
    }

    fn defaults(&self) -> Value {
        json!({"muscles": [], "alphas": [], "volume": false, "activation_limits": {},
               "solver": SolverChoice::default()})
    }

    fn table(&self) -> Option<TableForm> {
        Some(result::table)
    }

    fn figures(&self) -> &'static [Figure] {
        &result::FIGURES
    }

    fn caption(&self, params: &Value) -> Vec<String> {
        let motion = format!("motion {}", params["motion"].as_str().unwrap_or("?"));
        vec![super::motion_frames::caption(motion, params)]
    }

    fn chunked(&self) -> bool {
        true
    }

    async fn prepare(
        &self,
        body: &Map<String, Value>,
        inputs: &dyn Inputs,
    ) -> Result<(Value, Box<dyn Job>), Invalid> {
        let req: Request = read_request(body)?;
        let model = load_model(&req.model, "/model", inputs).await?;
        let motion = load_motion(&req.motion, "/motion", inputs).await?;
        let bound = motion
            .bind(&model)
            .map_err(super::fields::label_fit_errors)?;
        require_moment_arms(&model, &bound)?;
        if !has_jacobians(&model, &bound) {
            return Err(Invalid::one(
                "/motion",
                format!(
                    "motion {:?} has no per-frame endpoint Jacobians (`musclefeas-opensim motion \
                     --endpoint BODY`) and model {:?} has no posture-independent one: \
                     the endpoint forces cannot be mapped to joint torques",
                    motion.name, model.name
                ),
            ));
        }
        let mut muscles = muscle_indices(Some(req.muscles.as_deref().unwrap_or(&[])), &model)?;
        let listed = req.alphas.as_ref().map(AlphaList::sorted);
        // No muscles or no alphas: a max-force map only, one canonical form.
        let alphas = match listed {
            _ if muscles.is_empty() => vec![],
            Some(a) if a.is_empty() => {
                muscles.clear();
                a
            }
            Some(a) => a,
            None => DEFAULT_ALPHAS.to_vec(),
        };
        let limits_req = req.activation_limits.unwrap_or_default();
        let (lower, upper) = limits(&Some(limits_req.clone())).bounds(&model)?;
        let (frames, postures) = pick(req.frames.as_ref(), &motion)?;
        let mut problems = Vec::with_capacity(postures.len());
        for &k in &postures {
            problems.push(ForceProblem::at_posture(
                bound.torque_matrix_at(k),
                &jacobian_at(&model, &bound, k)?,
                lower.clone(),
                upper.clone(),
                model.muscle_names(),
            ));
        }
        let directions = req.directions.directions();
        let solver = req.solver.unwrap_or_default();
        let volume = req.volume.unwrap_or(false);
        let canonical = Request {
            model: req.model.clone(),
            motion: req.motion.clone(),
            directions: DirectionsRequest::canonical(&directions),
            frames: Some(frames),
            muscles: Some(
                (muscles.iter())
                    .map(|&j| model.muscles[j].name.clone())
                    .collect(),
            ),
            alphas: Some(AlphaList(alphas.clone())),
            volume: Some(volume),
            activation_limits: Some(limits_req),
            solver: Some(solver),
        };
        let job = MotionVectormapJob {
            model_id: req.model,
            motion_id: req.motion,
            problems,
            times: postures.iter().map(|&k| motion.time(k)).collect(),
            postures,
            directions,
            sweep: SweepSpec { alphas, muscles },
            volume,
            solver,
            motion_columns: bound.columns.to_json(),
        };
        Ok((json!(canonical), Box::new(job)))
    }
}

impl Job for MotionVectormapJob {
    fn kind(&self) -> &'static str {
        Kind::NAME
    }

    fn size(&self) -> JobSize {
        JobSize {
            directions: (self.total_work(), "/directions"),
            ..JobSize::default()
        }
    }

    /// Every frame's sweep ([`motion_sweep`]), within its own LP-work limit.
    fn cost(&self) -> Cost {
        let p = &self.problems[0];
        let (work, values) = motion_sweep(
            self.problems.len(),
            self.directions.len(),
            self.sweep.alphas.len(),
            self.sweep.muscles.len(),
            (p.n_muscles(), p.n_dofs()),
        );
        Cost {
            lp_work: (work, "/directions"),
            lp_limit: Some(MAX_MOTION_LP_WORK),
            result_values: (values, "/directions"),
            ..Default::default()
        }
    }

    /// Directions times frames.
    fn total_work(&self) -> u64 {
        (self.directions.len() * self.problems.len()) as u64
    }

    fn run(&self, control: &Control) -> Result<ResultDoc, RunError> {
        let maps = self.compute(&self.problems, control)?;
        Ok(self.doc(&maps))
    }

    fn split(&self) -> Option<&dyn Split> {
        Some(self)
    }
}

impl MotionVectormapJob {
    /// The force sets of `problems` (some or all of the job's frames).
    fn compute(
        &self,
        problems: &[ForceProblem],
        control: &Control,
    ) -> Result<Vec<FrameMap>, RunError> {
        let choice = self.solver;
        motion_map(
            problems,
            &self.directions,
            &self.sweep,
            self.volume,
            &|| make_solver(choice),
            control,
        )
        .map_err(RunError::from)
    }

    /// The stored result of all frames' `maps`.
    fn doc(&self, maps: &[FrameMap]) -> ResultDoc {
        let names = (self.sweep.muscles.iter())
            .map(|&j| self.problems[0].muscles[j].clone())
            .collect();
        let out = MotionVectormap::new(
            (&self.model_id, &self.motion_id),
            (&self.postures, &self.times),
            &self.directions,
            (names, &self.sweep.alphas),
            maps,
            self.motion_columns.clone(),
        );
        ResultDoc::whole(json!(out), make_solver(self.solver).describe())
    }

    /// LP solves per frame: per direction the max-force LP and two per
    /// muscle and alpha (an estimate: implied bounds are not solved).
    fn lps_per_frame(&self) -> u64 {
        let s = &self.sweep;
        self.directions.len() as u64 * (1 + 2 * (s.alphas.len() * s.muscles.len()) as u64)
    }
}

/// Split over its frames: a chunk is a run of whole frames, about
/// `size.lps()` LP solves (at least one frame), and its frames' numbers are
/// those of the job run whole (each frame's sweep starts afresh).
impl Split for MotionVectormapJob {
    fn plan(&self, size: ChunkSize) -> Option<Vec<ChunkPlan>> {
        let k = self.problems.len();
        let per = (size.lps() / self.lps_per_frame().max(1)).max(1) as usize;
        if k <= per {
            return None;
        }
        let n = self.directions.len() as u64;
        Some(
            (0..k)
                .step_by(per)
                .map(|start| {
                    let end = (start + per).min(k);
                    ChunkPlan {
                        start: start as u64,
                        end: end as u64,
                        units: (end - start) as u64 * n,
                    }
                })
                .collect(),
        )
    }

    fn extent(&self) -> u64 {
        self.problems.len() as u64
    }

    fn run_chunk(&self, chunk: &ChunkRecord, control: &Control) -> Result<Vec<u8>, RunError> {
        let t0 = std::time::Instant::now();
        let (s, e) = (chunk.start as usize, chunk.end as usize);
        if s >= e || e > self.problems.len() {
            return Err(crate::jobs::split::ChunkError::Gap(format!(
                "chunk {s}..{e} of {} frames",
                self.problems.len()
            ))
            .into());
        }
        control.set_total(((e - s) * self.directions.len()) as u64);
        let maps = self.compute(&self.problems[s..e], control)?;
        Ok(parts::encode(&maps, t0))
    }

    fn merge(&self, parts: Vec<Part>) -> Result<ResultDoc, RunError> {
        let shape = parts::Shape {
            directions: self.directions.len(),
            ranges: self.sweep.muscles.len() * self.sweep.alphas.len(),
        };
        let mut maps = Vec::with_capacity(self.problems.len());
        for part in &parts {
            maps.extend(parts::decode(part, shape)?);
        }
        Ok(self.doc(&maps))
    }
}
