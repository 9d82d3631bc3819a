//! What the motion kinds (`motion_feasibility`, `motion_vectormap`) share
//! about a stored motion's frames: the `frames` request (a time range and a
//! stride) and the postures it picks, and the check that a model converted
//! from OpenSim is analysed only on a motion carrying its per-frame moment
//! arms.

use nalgebra::DMatrix;
use serde::{Deserialize, Serialize};
use utoipa::ToSchema;

use crate::model::fields::{Invalid, Reader, child};
use crate::model::motion::bind::BoundMotion;
use crate::model::{LimbModel, Motion};

/// Most frames one job analyses (after `frames` picks them).
pub(crate) const MAX_FRAMES: usize = 20_000;

/// Slack on the frame range [from, to]: 1e-9 s relative (at least 1e-9 s),
/// so a bound written from a frame's printed time keeps that frame.
const RANGE_SLACK: f64 = 1e-9;

/// The frames analysed: the motion's postures whose times lie in
/// [`from`, `to`] (s; default its first and last), every `every`-th of them
/// from the first (default 1). At most 20,000 frames.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct FramesRequest {
    /// First time, s.
    pub from: Option<f64>,
    /// Last time, s.
    pub to: Option<f64>,
    /// Take every k-th frame, 1 to 100,000 (default 1).
    #[schema(minimum = 1, maximum = 100_000, default = 1)]
    pub every: Option<u64>,
}

impl FramesRequest {
    /// What the schema cannot say: a range with `from <= to`.
    pub fn check(&self, r: &mut Reader, path: &str) {
        if let (Some(a), Some(b)) = (self.from, self.to)
            && a > b
        {
            r.error(
                child(path, "to"),
                format!("expected to >= from, found from {a} and to {b}"),
            );
        }
    }
}

/// Muscle names at `/muscles/i` without control characters, each listed once.
pub(crate) fn check_muscles(r: &mut Reader, muscles: Option<&[String]>) {
    for (i, name) in muscles.into_iter().flatten().enumerate() {
        super::fields::check_name(r, name, &child("/muscles", i));
        if muscles.is_some_and(|m| m[..i].contains(name)) {
            r.error(child("/muscles", i), format!("{name:?} is listed twice"));
        }
    }
}

/// A motion job's caption: `subject` and the frames of its canonical
/// parameters.
pub fn caption(subject: String, params: &serde_json::Value) -> String {
    let f = &params["frames"];
    format!(
        "{subject} · frames {}–{} s every {}",
        f["from"], f["to"], f["every"]
    )
}

/// Whether `model`'s moment arms hold at one posture only: it was converted
/// from OpenSim (its `conversion` says where its moment arms come from).
pub fn posture_dependent(model: &LimbModel) -> bool {
    model
        .conversion
        .as_ref()
        .is_some_and(|c| c.get("moment_arms").is_some())
}

/// Refuses (on `/motion`) a posture-dependent model with a motion that lacks
/// per-frame moment arms for some of its muscles: the model's own moment arms
/// would be used at every frame, silently wrong.
pub(crate) fn require_moment_arms(
    model: &LimbModel,
    bound: &BoundMotion<'_>,
) -> Result<(), Invalid> {
    if !posture_dependent(model) {
        return Ok(());
    }
    let constant = match &bound.columns.moment_arms {
        None => model.muscle_names(),
        Some(u) => u.constant().to_vec(),
    };
    if constant.is_empty() {
        return Ok(());
    }
    Err(Invalid::one(
        "/motion",
        format!(
            "model {:?} was converted from OpenSim, so its moment arms hold at one posture only, \
             but motion {:?} has no per-frame moment arms for {} of its muscles ({}); \
             convert the motion with `musclefeas-opensim motion` to carry them",
            model.name,
            bound.motion.name,
            constant.len(),
            list(&constant)
        ),
    ))
}

/// The postures `frames` picks, and `frames` with its defaults filled in.
pub fn pick(
    req: Option<&FramesRequest>,
    motion: &Motion,
) -> Result<(FramesRequest, Vec<usize>), Invalid> {
    let n = motion.n_postures();
    let (first, last) = (motion.time(0), motion.time(n - 1));
    let from = req.and_then(|f| f.from).unwrap_or(first);
    let to = req.and_then(|f| f.to).unwrap_or(last);
    let every = req.and_then(|f| f.every).unwrap_or(1).max(1);
    let slack = |x: f64| RANGE_SLACK * x.abs().max(1.0);
    let postures: Vec<usize> = (0..n)
        .filter(|&k| {
            let t = motion.time(k);
            t >= from - slack(from) && t <= to + slack(to)
        })
        .step_by(every as usize)
        .collect();
    if postures.is_empty() {
        return Err(Invalid::one(
            "/frames",
            format!(
                "no frame of motion {:?} (times [{first}, {last}] s) lies in [{from}, {to}] s",
                motion.name
            ),
        ));
    }
    if postures.len() > MAX_FRAMES {
        return Err(Invalid::one(
            child("/frames", "every"),
            format!(
                "{} frames picked, at most {MAX_FRAMES} are analysed per job: raise frames.every or narrow frames.from/to",
                postures.len()
            ),
        ));
    }
    let canonical = FramesRequest {
        from: Some(from),
        to: Some(to),
        every: Some(every),
    };
    Ok((canonical, postures))
}

/// The first 10 items, comma-separated, and how many more.
pub fn list<T: std::fmt::Display>(items: &[T]) -> String {
    let shown: Vec<String> = items.iter().take(10).map(|x| x.to_string()).collect();
    match items.len().saturating_sub(10) {
        0 => shown.join(", "),
        more => format!("{} and {more} more", shown.join(", ")),
    }
}

/// Whether the frames have endpoint Jacobians: the motion's per-frame ones,
/// or the model's own when its moment arms do not depend on posture.
pub(crate) fn has_jacobians(model: &LimbModel, bound: &BoundMotion<'_>) -> bool {
    bound.motion.endpoint_jacobians.is_some()
        || (!posture_dependent(model) && model.endpoint_jacobian.is_some())
}

/// J_k (6 x model dofs) at posture k, from the motion's per-frame Jacobians
/// or else the model's posture-independent one (see [`has_jacobians`]);
/// an error on `/motion` when the motion's Jacobians lack a model dof.
pub(crate) fn jacobian_at(
    model: &LimbModel,
    bound: &BoundMotion<'_>,
    k: usize,
) -> Result<DMatrix<f64>, Invalid> {
    if let Some(j) = bound.jacobian_at(k) {
        return Ok(j);
    }
    let constant = (!posture_dependent(model))
        .then_some(model.endpoint_jacobian.as_ref())
        .flatten();
    constant.cloned().ok_or_else(|| {
        Invalid::one(
            "/motion",
            format!(
                "the motion's Jacobians lack a column for model dofs {}",
                list(&bound.columns.missing)
            ),
        )
    })
}
