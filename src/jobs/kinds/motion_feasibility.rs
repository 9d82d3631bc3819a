//! The `motion_feasibility` kind: along a motion, frame by frame, whether the
//! model's muscles can produce a task's joint moments (its capacity), each
//! muscle's activation range over every pattern that produces them, and the
//! static-optimization pattern inside that range (engine:
//! [`crate::feasibility::motion`]).

use super::fields::limits;
use super::prelude::*;
use crate::feasibility::motion::{Frame, analyse};
use crate::jobs::inputs::load_task;
use crate::lp::choice::SolverChoice;
use crate::model::fields::child;

mod frames;
mod request;
mod result;

pub use request::{FramesRequest, MAX_FRAMES, Request};
pub use result::MotionFeasibility;

pub struct Kind;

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
        let canonical = Request {
            model: req.model,
            motion: req.motion,
            task: req.task,
            muscles: Some(names.clone()),
            activation_limits: Some(req.activation_limits.unwrap_or_default()),
            frames: Some(frames.canonical.clone()),
            exponent: Some(exponent),
            solver: Some(solver),
        };
        let job = MotionFeasibilityJob {
            frames,
            dofs: model.dofs.clone(),
            selected,
            names,
            floor: selected_floor,
            exponent,
            solver,
        };
        Ok((json!(canonical), Box::new(job)))
    }
}

impl Job for MotionFeasibilityJob {
    fn kind(&self) -> &'static str {
        Kind::NAME
    }

    fn size(&self) -> JobSize {
        JobSize::default()
    }

    /// One unit per frame.
    fn total_work(&self) -> u64 {
        self.frames.frames.len() as u64
    }

    fn run(&self, control: &Control) -> Result<ResultDoc, RunError> {
        let frames: &[Frame] = &self.frames.frames;
        let results = analyse(frames, &self.selected, self.exponent, self.solver, control)
            .map_err(|e| {
                let cancelled = matches!(e, crate::feasibility::motion::MotionError::Cancelled(_));
                engine_error(e, cancelled)
            })?;
        let out = MotionFeasibility::new(
            &self.frames,
            &results,
            &self.dofs,
            (&self.selected, self.names.clone(), &self.floor),
            self.exponent,
        );
        // The LP solver's settings; the QPs are clarabel's (request `solver`).
        let solver = crate::lp::choice::make_solver(self.solver).describe();
        Ok(ResultDoc::whole(json!(out), solver))
    }
}
