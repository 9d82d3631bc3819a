//! The frames of a `motion_feasibility` job: the motion's postures `frames`
//! picks, each with A_k = R_k diag(F_k), the passive forces f_k and the net
//! task tau_k = task(t_k) - R_k f_k (task(t_k) = J_k^T w(t_k) for an
//! endpoint-force task), or the request field that makes one impossible.

use nalgebra::DVector;
use serde_json::{Value, json};

use super::request::Request;
use crate::feasibility::ForceProblem;
use crate::feasibility::motion::Frame;
use crate::jobs::kinds::fields::label_fit_errors;
use crate::jobs::kinds::motion_frames::{
    FramesRequest, has_jacobians, jacobian_at, list, pick, require_moment_arms,
};
use crate::model::fields::{FieldError, Invalid};
use crate::model::motion::bind::BoundMotion;
use crate::model::task::Load;
use crate::model::{LimbModel, Motion, Task};

/// The frames of a job, ready for the engine.
#[derive(Debug, Clone)]
pub struct Frames {
    pub frames: Vec<Frame>,
    /// The motion posture of each frame.
    pub postures: Vec<usize>,
    pub times: Vec<f64>,
    /// R_k f_k per frame.
    pub(crate) passive_moments: Vec<DVector<f64>>,
    /// The canonical `frames` (its defaults filled in).
    pub canonical: FramesRequest,
    /// The motion's columns as used ([`crate::model::motion::bind::ColumnUse`]).
    pub motion_columns: Value,
    /// `{load, used, ignored}`: the task's columns the frames read.
    pub task_columns: Value,
}

/// The frames of `req` on `model`, `motion` and `task`, with the activation
/// limits `lower`, `upper` of every model muscle.
pub fn frames(
    req: &Request,
    (model, motion, task): (&LimbModel, &Motion, &Task),
    (lower, upper): (&[f64], &[f64]),
) -> Result<Frames, Invalid> {
    let bound = motion.bind(model).map_err(label_fit_errors)?;
    require_moment_arms(model, &bound)?;
    let (canonical, postures) = pick(req.frames.as_ref(), motion)?;
    let times: Vec<f64> = postures.iter().map(|&k| motion.time(k)).collect();
    let outside: Vec<f64> = (times.iter().copied())
        .filter(|&t| task.at(t).is_err())
        .collect();
    if !outside.is_empty() {
        let path = if req.frames.is_some() {
            "/frames"
        } else {
            "/task"
        };
        return Err(Invalid::one(
            path,
            format!(
                "{} of {} frames lie outside task {:?}'s times [{}, {}] s: t = {} s; \
                 choose frames within the task with frames.from and frames.to",
                outside.len(),
                times.len(),
                task.name,
                task.times[0],
                task.times[task.times.len() - 1],
                list(&outside)
            ),
        ));
    }
    let (task_at, task_columns) = task_map(model, &bound, task)?;
    let (mut out, mut passive_moments) = (vec![], vec![]);
    for (&k, &t) in postures.iter().zip(&times) {
        let demand = task_at(k, t)?;
        let passive = bound.passive_torques_at(k);
        out.push(Frame {
            problem: ForceProblem::of_torques(
                bound.torque_matrix_at(k),
                lower.to_vec(),
                upper.to_vec(),
                model.muscle_names(),
            ),
            tau: demand - &passive,
            strengths: bound.strengths_at(k).iter().copied().collect(),
            passive: bound.passive_forces_at(k).iter().copied().collect(),
        });
        passive_moments.push(passive);
    }
    Ok(Frames {
        frames: out,
        postures,
        times,
        passive_moments,
        canonical,
        motion_columns: bound.columns.to_json(),
        task_columns,
    })
}

/// The task at posture k and time t in the model's dofs, and its columns.
type TaskAt<'a> = Box<dyn Fn(usize, f64) -> Result<DVector<f64>, Invalid> + 'a>;

/// How the task is read at each frame: its generalized forces in the model's
/// dof order, or J_k^T w(t) for an endpoint force (J_k the motion's
/// per-frame Jacobian, or the model's own when its moment arms do not depend
/// on posture).
fn task_map<'a>(
    model: &'a LimbModel,
    bound: &'a BoundMotion<'a>,
    task: &'a Task,
) -> Result<(TaskAt<'a>, Value), Invalid> {
    let in_task = |e: Invalid| {
        Invalid(
            (e.0.into_iter())
                .map(|f| FieldError::new("/task", format!("task at {}: {}", f.path, f.message)))
                .collect(),
        )
    };
    match &task.load {
        Load::GeneralizedForces { dofs, .. } => {
            let (cols, ignored) = task.columns_for(model).map_err(in_task)?;
            let used: Vec<&String> = cols.iter().map(|&c| &dofs[c]).collect();
            let columns = json!({"load": "generalized_forces", "used": used, "ignored": ignored});
            let at = move |_k: usize, t: f64| -> Result<DVector<f64>, Invalid> {
                let row = task.at(t).map_err(in_task)?;
                Ok(DVector::from_iterator(
                    cols.len(),
                    cols.iter().map(|&c| row[c]),
                ))
            };
            Ok((Box::new(at), columns))
        }
        Load::EndpointForce { .. } => {
            if !has_jacobians(model, bound) {
                return Err(Invalid::one(
                    "/task",
                    format!(
                        "task {:?} is an endpoint force, but motion {:?} has no per-frame endpoint \
                         Jacobians (`musclefeas-opensim motion --endpoint BODY`) and model {:?} \
                         has no posture-independent one",
                        task.name, bound.motion.name, model.name
                    ),
                ));
            }
            let columns = json!({"load": "endpoint_force", "used": [], "ignored": []});
            let at = move |k: usize, t: f64| -> Result<DVector<f64>, Invalid> {
                let j = jacobian_at(model, bound, k)?;
                let w = task
                    .wrench_at(t)
                    .expect("an endpoint task")
                    .map_err(in_task)?;
                Ok(j.transpose() * DVector::from_column_slice(&w))
            };
            Ok((Box::new(at), columns))
        }
    }
}
