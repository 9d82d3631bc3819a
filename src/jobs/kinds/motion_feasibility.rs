//! The `motion_feasibility` kind: along a motion, frame by frame, whether the
//! model's muscles can produce a task's joint moments (its capacity), each
//! muscle's activation range over every pattern that produces them, and the
//! static-optimization pattern inside that range (engine:
//! [`crate::feasibility::motion`]); with `samples`, uniform samples of each
//! feasible frame's activation set summarised per muscle
//! ([`crate::feasibility::motion_samples`]).

use super::fields::limits;
use super::prelude::*;
use super::sampler::SamplesRequest;
use crate::feasibility::motion::{Frame, FrameResult, MotionError, analyse};
use crate::feasibility::motion_samples::{MotionSampleError, sample_frames};
use crate::jobs::inputs::load_task;
use crate::lp::choice::SolverChoice;
use crate::model::fields::child;
use crate::sampling::SamplerSpec;

mod frames;
mod request;
mod result;
mod samples;

pub use request::{DEFAULT_SAMPLES, Request};
pub(crate) use result::MotionFeasibility;

pub(crate) struct Kind;

/// A validated job: its frames, the muscles reported and how it is solved.
#[derive(Debug)]
struct MotionFeasibilityJob {
    frames: frames::Frames,
    dofs: Vec<String>,
    /// Model indices of the reported muscles, and their names.
    selected: Vec<usize>,
    names: Vec<String>,
    /// The reported muscles' lower activation limits.
    floor: Vec<f64>,
    /// The static optimum's p.
    exponent: f64,
    solver: SolverChoice,
    /// The sampler of each feasible frame, when asked for.
    sampler: Option<SamplerSpec>,
    /// Model muscles.
    n_muscles: usize,
}

impl Definition for Kind {
    const NAME: &'static str = result::KIND;
    const SUMMARY: &'static str = "Frame by frame along a motion: whether the muscles can produce a task's joint moments, each muscle's activation range, and the static-optimization pattern";
    type Request = Request;
    type Result = super::results::WithProvenance<MotionFeasibility>;
}

#[async_trait::async_trait]
impl JobKind for Kind {
    fn example(&self, model: &str, motion: &str) -> Value {
        json!({"model": model, "motion": motion, "task": "t_example",
               "frames": {"from": 0.1, "to": 0.4, "every": 2}})
    }

    fn defaults(&self) -> Value {
        json!({"activation_limits": {}, "exponent": 2.0, "solver": SolverChoice::Fast})
    }

    fn table(&self) -> Option<TableForm> {
        Some(result::table)
    }

    fn figures(&self) -> &'static [Figure] {
        &result::FIGURES
    }

    fn caption(&self, params: &Value) -> Vec<String> {
        let task = format!("task {}", params["task"].as_str().unwrap_or("?"));
        vec![super::motion_frames::caption(task, params)]
    }

    async fn prepare(
        &self,
        body: &Map<String, Value>,
        inputs: &dyn Inputs,
    ) -> Result<(Value, Box<dyn Job>), Invalid> {
        let req: Request = read_request(body)?;
        let model = load_model(&req.model, "/model", inputs).await?;
        let motion = load_motion(&req.motion, "/motion", inputs).await?;
        let task = load_task(&req.task, "/task", inputs).await?;
        let (lower, upper) = limits(&req.activation_limits).bounds(&model)?;
        let mut selected = match &req.muscles {
            None => (0..model.n_muscles()).collect(),
            Some(names) => {
                let mut r = Reader::new();
                let found: Vec<usize> = (names.iter().enumerate())
                    .filter_map(|(i, m)| {
                        let j = model.muscle_index(m);
                        if j.is_none() {
                            r.error(
                                child("/muscles", i),
                                format!("model {:?} has no muscle {m:?}", model.name),
                            );
                        }
                        j
                    })
                    .collect();
                r.finish(found)?
            }
        };
        selected.sort_unstable();
        let names: Vec<String> = selected
            .iter()
            .map(|&j| model.muscles[j].name.clone())
            .collect();
        let frames = frames::frames(&req, (&model, &motion, &task), (&lower, &upper))?;
        let selected_floor = selected.iter().map(|&j| lower[j]).collect();
        let solver = req.solver.unwrap_or_default();
        let exponent = req.exponent.unwrap_or(2.0);
        let sampler = req.samples.as_ref().map(|s| s.spec(DEFAULT_SAMPLES));
        if let Some(spec) = &sampler {
            let steps = frames.frames.len() as u64 * spec.steps();
            let max = super::activation_samples::MAX_STEPS;
            if steps > max {
                return Err(Invalid::one(
                    "/samples",
                    format!(
                        "the walk would take {steps} steps (frames x (chains x burn_in + samples x thinning)); at most {max}: fewer frames, samples or thinning"
                    ),
                ));
            }
        }
        let canonical = Request {
            model: req.model,
            motion: req.motion,
            task: req.task,
            muscles: Some(names.clone()),
            activation_limits: Some(req.activation_limits.unwrap_or_default()),
            frames: Some(frames.canonical.clone()),
            exponent: Some(exponent),
            solver: Some(solver),
            samples: sampler.as_ref().map(SamplesRequest::canonical),
        };
        let job = MotionFeasibilityJob {
            frames,
            dofs: model.dofs.clone(),
            selected,
            names,
            floor: selected_floor,
            exponent,
            solver,
            sampler,
            n_muscles: model.n_muscles(),
        };
        Ok((json!(canonical), Box::new(job)))
    }
}

impl Job for MotionFeasibilityJob {
    fn kind(&self) -> &'static str {
        Kind::NAME
    }

    /// Its samples (frames x samples) count as Monte Carlo iterations.
    fn size(&self) -> JobSize {
        JobSize {
            iterations: (self.frames.frames.len() as u64 * self.samples(), "/samples"),
            ..JobSize::default()
        }
    }

    /// With samples: each frame's set-up on its muscles and its walk, like
    /// `activation_samples` (the LPs are bounded by the frame count).
    fn cost(&self) -> crate::jobs::cost::Cost {
        use crate::jobs::cost::mul;
        let Some(spec) = &self.sampler else {
            return crate::jobs::cost::Cost::default();
        };
        let (k, n) = (self.frames.frames.len() as u64, self.n_muscles as u64);
        crate::jobs::cost::Cost {
            setup_work: (mul(&[k, n, n, n]), "/samples"),
            walk_work: (mul(&[k, spec.steps(), n]), "/samples"),
            ..Default::default()
        }
    }

    /// One unit per frame, and one per walk step of each frame's chains.
    fn total_work(&self) -> u64 {
        let steps = self.sampler.as_ref().map_or(0, SamplerSpec::steps);
        self.frames.frames.len() as u64 * (1 + steps)
    }

    /// A unit is a frame's LPs or a walk step; the samples are a share of them.
    fn per_unit(&self) -> crate::telemetry::PerUnit {
        let units = self.total_work().max(1) as f64;
        let frames = self.frames.frames.len() as f64;
        crate::telemetry::PerUnit {
            lps: 0.0,
            samples: frames * self.samples() as f64 / units,
        }
    }

    fn run(&self, control: &Control) -> Result<ResultDoc, RunError> {
        let frames: &[Frame] = &self.frames.frames;
        // The sampler holds the muscles whose range is a point, so it needs
        // every muscle's range.
        let all: Vec<usize> = (0..self.n_muscles).collect();
        let ranged = if self.sampler.is_some() {
            &all
        } else {
            &self.selected
        };
        let engine = |e: MotionError| {
            let cancelled = matches!(e, MotionError::Cancelled(_));
            engine_error(e, cancelled)
        };
        let mut results =
            analyse(frames, ranged, self.exponent, self.solver, control).map_err(engine)?;
        let samples = match &self.sampler {
            None => None,
            Some(spec) => {
                let s = sample_frames(frames, &results, &self.frames.postures, spec, control)
                    .map_err(|e| {
                        let cancelled = matches!(e, MotionSampleError::Cancelled(_));
                        engine_error(e, cancelled)
                    })?;
                results.iter_mut().for_each(|r| self.narrow(r));
                Some((spec, s))
            }
        };
        let out = MotionFeasibility::new(
            &self.frames,
            &results,
            &self.dofs,
            (&self.selected, self.names.clone(), &self.floor),
            self.exponent,
            samples.as_ref().map(|(spec, s)| (*spec, s.as_slice())),
        );
        // The LP solver's settings; the QPs are clarabel's (request `solver`).
        let solver = crate::lp::choice::make_solver(self.solver).describe();
        Ok(ResultDoc::whole(json!(out), solver))
    }
}

impl MotionFeasibilityJob {
    /// Samples per frame (0 without sampling).
    fn samples(&self) -> u64 {
        self.sampler.as_ref().map_or(0, |s| s.samples as u64)
    }

    /// A frame's ranges over every muscle narrowed to the selected ones.
    fn narrow(&self, r: &mut FrameResult) {
        for range in [&mut r.lower, &mut r.upper].into_iter().flatten() {
            *range = self.selected.iter().map(|&j| range[j]).collect();
        }
    }
}
