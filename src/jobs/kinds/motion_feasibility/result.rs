//! The `motion_feasibility` result: its JSON (built from the engine's frame
//! results), its table (one row per frame), its figures and its schema.

use serde::Serialize;
use serde_json::Value;
use utoipa::ToSchema;

use super::frames::Frames;
use super::samples::MotionSamples;
use crate::feasibility::motion::{FrameResult, FrameStatus, falls_short};
use crate::feasibility::motion_samples::FrameSamples;
use crate::figures::motion::{Redundancy, capacity, needed, ranges};
use crate::figures::redundancy_figure;
use crate::jobs::kinds::figure::{Figure, FigureQuery};
use crate::model::fields::Invalid;
use crate::result::codec::StoredResult;
use crate::result::error::RenderError;
use crate::result::json::{floats, strings, whole};
use crate::result::narrowing::Narrowing;
use crate::result::table::Table;
use crate::sampling::SamplerSpec;

/// Frame by frame along the motion: the task's capacity, each selected
/// muscle's activation range over the patterns that produce the task, and
/// the static-optimization pattern; K frames, m dofs, s selected muscles.
/// Null entries: no value (ranges and optimum of a frame that is not
/// feasible, the capacity of an unbounded frame).
#[derive(Debug, Clone, Serialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub(crate) struct MotionFeasibility {
    /// Each frame's time, s, (K).
    pub time_s: Vec<f64>,
    /// Each frame's posture index in the motion, (K).
    pub frames: Vec<usize>,
    /// (K).
    pub status: Vec<FrameStatus>,
    /// max s with A_k a = s tau_k within the limits, (K); null where
    /// unbounded (tau_k = 0, or every multiple producible).
    pub capacity: Vec<Option<f64>>,
    /// capacity >= 1 (within 1e-9), (K).
    pub feasible: Vec<bool>,
    /// The model's dofs: the rows of `tau`, `passive_moments`, `shortfall`.
    pub dofs: Vec<String>,
    /// tau_k, the task less the passive moments: what the activations
    /// produce, N m or N, (m x K).
    pub tau: Vec<Vec<f64>>,
    /// R_k f_k, the passive fibre forces' moments, (m x K).
    pub(crate) passive_moments: Vec<Vec<f64>>,
    /// A_k a* - tau_k for the least-squares closest activation a* (0 where
    /// feasible), (m x K).
    pub(crate) shortfall: Vec<Vec<f64>>,
    /// Per frame, the dofs whose |shortfall| exceeds 1e-6 (1 + |tau|).
    pub short_dofs: Vec<Vec<String>>,
    /// The selected muscles: the rows of `lower`, `upper`, `optimum`,
    /// `optimum_force`, in the model's order.
    pub muscles: Vec<String>,
    /// min a_j over {a : A_k a = tau_k, lo <= a <= hi}, (s x K).
    pub lower: Vec<Vec<Option<f64>>>,
    /// max a_j over the same set, (s x K).
    pub upper: Vec<Vec<Option<f64>>>,
    /// Each selected muscle's lower activation limit, (s): a muscle is
    /// needed at a frame when its `lower` exceeds this (figure `needed`).
    pub activation_floor: Vec<f64>,
    /// p of the optimum's objective sum_j a_j^p (the request's `exponent`).
    pub exponent: f64,
    /// argmin sum_j a_j^p over the same set (static optimization), (s x K).
    pub optimum: Vec<Vec<Option<f64>>>,
    /// The optimum's tendon forces F_jk a_jk + f_jk (active plus passive),
    /// N, (s x K).
    pub optimum_force: Vec<Vec<Option<f64>>>,
    /// sum of a_j^2 over every muscle at the optimum, (K).
    pub sum_squares: Vec<Option<f64>>,
    /// LPs and QPs solved.
    pub solves: u64,
    /// `{load, used, ignored}`: the task's load (`generalized_forces` or
    /// `endpoint_force`), the task columns used (in the model's dof order)
    /// and those the model lacks.
    #[schema(value_type = Object)]
    pub task_columns: Value,
    /// The motion's columns as used: `{used, ignored, missing}` and, where
    /// the motion has them, its per-frame moment arms and muscle series.
    #[schema(value_type = Object)]
    pub motion_columns: Value,
    /// With the request's `samples`: the uniform samples' summaries per
    /// frame and selected muscle.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub samples: Option<MotionSamples>,
}

impl MotionFeasibility {
    /// The result of `frames` analysed into `results` (one per frame), for
    /// the model `dofs` and the `selected` muscles (model indices; `names`
    /// their names, `floor` their lower limits), the optimum's `exponent`,
    /// and the sampler with each frame's samples where asked for.
    pub fn new(
        f: &Frames,
        results: &[FrameResult],
        dofs: &[String],
        (selected, names, floor): (&[usize], Vec<String>, &[f64]),
        exponent: f64,
        samples: Option<(&SamplerSpec, &[Option<FrameSamples>])>,
    ) -> Self {
        let model_muscles = (f.frames.first()).map_or(&[][..], |fr| fr.problem.muscles.as_slice());
        let k_count = results.len();
        let per_dof = |v: &dyn Fn(usize, usize) -> f64| -> Vec<Vec<f64>> {
            (0..dofs.len())
                .map(|i| (0..k_count).map(|k| v(i, k)).collect())
                .collect()
        };
        let per_muscle = |v: &dyn Fn(usize, usize, &FrameResult) -> Option<f64>| {
            (0..selected.len())
                .map(|s| {
                    (results.iter().enumerate())
                        .map(|(k, r)| v(s, k, r))
                        .collect()
                })
                .collect()
        };
        MotionFeasibility {
            time_s: f.times.clone(),
            frames: f.postures.clone(),
            status: results.iter().map(|r| r.status).collect(),
            capacity: results.iter().map(|r| r.capacity).collect(),
            feasible: results
                .iter()
                .map(|r| r.status == FrameStatus::Feasible)
                .collect(),
            dofs: dofs.to_vec(),
            tau: per_dof(&|i, k| f.frames[k].tau[i]),
            passive_moments: per_dof(&|i, k| f.passive_moments[k][i]),
            shortfall: per_dof(&|i, k| results[k].shortfall[i]),
            short_dofs: (results.iter().enumerate())
                .map(|(k, r)| {
                    (dofs.iter().enumerate())
                        .filter(|&(i, _)| falls_short(r.shortfall[i], f.frames[k].tau[i]))
                        .map(|(_, d)| d.clone())
                        .collect()
                })
                .collect(),
            muscles: names,
            lower: per_muscle(&|s, _, r| r.lower.as_ref().map(|l| l[s])),
            upper: per_muscle(&|s, _, r| r.upper.as_ref().map(|u| u[s])),
            activation_floor: floor.to_vec(),
            exponent,
            optimum: per_muscle(&|s, _, r| r.optimum.as_ref().map(|a| a[selected[s]])),
            optimum_force: per_muscle(&|s, k, r| {
                let (j, fr) = (selected[s], &f.frames[k]);
                r.optimum
                    .as_ref()
                    .map(|a| fr.strengths[j] * a[j] + fr.passive[j])
            }),
            sum_squares: (results.iter())
                .map(|r| r.optimum.as_ref().map(|a| a.iter().map(|x| x * x).sum()))
                .collect(),
            solves: results.iter().map(|r| r.solves).sum(),
            task_columns: f.task_columns.clone(),
            motion_columns: f.motion_columns.clone(),
            samples: samples.map(|(spec, s)| MotionSamples::new(spec, s, selected, model_muscles)),
        }
    }
}

/// The kind's name, as results and errors carry it.
pub(super) const KIND: &str = "motion_feasibility";

/// The result as a table, one row per frame: `frame`, `time_s`,
/// `capacity`, `feasible` (1 or 0), then `tau_<dof>` and `shortfall_<dof>`
/// per dof and `lower_<muscle>`, `upper_<muscle>`, `optimum_<muscle>` per
/// muscle, and with samples `samples_<stat>_<muscle>` per muscle for the
/// stats [`SAMPLE_COLUMNS`] (NaN where null).
pub(super) fn table(r: &StoredResult, n: &Narrowing) -> Result<Table, RenderError> {
    let result = whole(KIND, r, n, None)?;
    let nullable = |v: &Value| -> Vec<f64> {
        (v.as_array().into_iter().flatten())
            .map(|x| x.as_f64().unwrap_or(f64::NAN))
            .collect()
    };
    let mut cols = vec![
        ("frame".to_string(), floats(&result["frames"])),
        ("time_s".to_string(), floats(&result["time_s"])),
        ("capacity".to_string(), nullable(&result["capacity"])),
        (
            "feasible".to_string(),
            (result["feasible"].as_array().into_iter().flatten())
                .map(|b| f64::from(u8::from(b.as_bool() == Some(true))))
                .collect(),
        ),
    ];
    for (i, d) in strings(&result["dofs"]).iter().enumerate() {
        for key in ["tau", "shortfall"] {
            cols.push((format!("{key}_{d}"), floats(&result[key][i])));
        }
    }
    let sampled = &result["samples"];
    for (s, m) in strings(&result["muscles"]).iter().enumerate() {
        for key in ["lower", "upper", "optimum"] {
            cols.push((format!("{key}_{m}"), nullable(&result[key][s])));
        }
        if sampled.is_object() {
            for key in SAMPLE_COLUMNS {
                cols.push((format!("samples_{key}_{m}"), nullable(&sampled[key][s])));
            }
        }
    }
    Ok(Table::from_columns(cols))
}

/// The per-muscle sample summaries the table carries.
pub(super) const SAMPLE_COLUMNS: [&str; 6] = ["mean", "p05", "p50", "p95", "rhat", "ess"];

/// `?muscles=`, comma-separated (default all).
fn redundancy(r: &StoredResult, q: &FigureQuery) -> Result<Redundancy, Invalid> {
    let muscles: Option<Vec<String>> = q.muscles.as_deref().map(|s| {
        (s.split(',').map(str::trim))
            .filter(|t| !t.is_empty())
            .map(String::from)
            .collect()
    });
    Redundancy::from_json(&r.meta["result"], muscles.as_deref())
}

pub(super) static FIGURES: [Figure; 3] = [
    Figure {
        name: "activation_ranges",
        default_size: |_, _| (1000, 700),
        draw: |ctx, r, q, size| {
            let d = redundancy(r, q)?;
            let heading = ctx.heading(
                "Feasible activation range per frame, with the static optimum",
                None,
            );
            Ok(redundancy_figure(&heading, &d, ranges, size))
        },
    },
    Figure {
        name: "capacity",
        default_size: |_, _| (1000, 450),
        draw: |ctx, r, q, size| {
            let d = redundancy(r, q)?;
            let heading = ctx.heading("Capacity for the task along the motion", None);
            Ok(redundancy_figure(&heading, &d, capacity, size))
        },
    },
    Figure {
        name: "needed",
        default_size: |_, _| (1000, 700),
        draw: |ctx, r, q, size| {
            let d = redundancy(r, q)?;
            let heading = ctx.heading(
                "Muscles every pattern producing the task needs, frame by frame",
                None,
            );
            Ok(redundancy_figure(&heading, &d, needed, size))
        },
    },
];
