//! The `motion_vectormap` result: its JSON (built from the engine's frame
//! maps), its table (one row per frame and direction), its figure and its
//! schema.

use std::collections::BTreeMap;

use serde::Serialize;
use serde_json::Value;
use utoipa::ToSchema;

use crate::feasibility::motion_map::{FrameMap, RANGE_VALUES};
use crate::figures::force_series::{ForceSeries, draw};
use crate::jobs::kinds::figure::{Figure, FigureQuery};
use crate::model::fields::Invalid;
use crate::result::codec::StoredResult;
use crate::result::error::RenderError;
use crate::result::json::{floats, whole};
use crate::result::narrowing::Narrowing;
use crate::result::table::Table;
use crate::sphere::Directions;

/// The kind's name, as results and errors carry it.
pub(super) const KIND: &str = "motion_vectormap";

/// Frame by frame along the motion, the maximum endpoint force per
/// direction; K frames, n directions, a alphas. Null entries: no value (a
/// direction whose status is not `ok`, a bound with no `ok` direction).
#[derive(Debug, Clone, Serialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub(crate) struct MotionVectormap {
    /// Model id.
    pub model: String,
    /// Motion id.
    pub motion: String,
    /// Each frame's time, s, (K).
    pub time_s: Vec<f64>,
    /// Each frame's posture index in the motion, (K).
    pub frames: Vec<usize>,
    /// Unit directions d, the same at every frame, (n, 3).
    #[schema(value_type = Vec<crate::jobs::kinds::fields::Vec3>)]
    pub directions: Vec<[f64; 3]>,
    /// c_k(d) = max c s.t. A_k a = c J_k,v^T d within the activation
    /// limits, N, (K, n); null where the direction is infeasible, unbounded
    /// (J_k,v^T d = 0) or its LP failed.
    pub max_force: Vec<Vec<Option<f64>>>,
    /// max_d c_k(d), N, (K); null where no direction is `ok`.
    pub peak_force: Vec<Option<f64>>,
    /// The index in `directions` of each frame's peak, (K).
    pub peak_index: Vec<Option<usize>>,
    /// The direction of each frame's peak, (K, 3).
    #[schema(value_type = Vec<Option<crate::jobs::kinds::fields::Vec3>>)]
    pub peak_direction: Vec<Option<[f64; 3]>>,
    /// Directions per frame whose status is not `ok`, (K).
    pub not_ok: Vec<u64>,
    /// The muscles of `bounds`, in the model's order.
    pub muscles: Vec<String>,
    /// The alphas of `bounds` (fractions of c_k(d)), ascending, (a).
    pub alphas: Vec<f64>,
    /// Per muscle (by name), the range over directions of its activation
    /// bounds at each alpha and frame.
    pub bounds: BTreeMap<String, BoundRanges>,
    /// With `volume`: each frame's feasible force polytope volume, N^3, (K);
    /// null where the set is empty, unbounded or flat.
    pub volume: Option<Vec<Option<f64>>>,
    /// LPs solved (max-force and bound LPs, and the polytopes' support LPs
    /// not counted).
    pub lp_count: u64,
    /// Bounds known without an LP (at a limit, or implied at the optimum).
    pub implied_bounds: u64,
    /// Bound LPs not solved because no value they could have would move a
    /// range over directions (it lies between a known activation and a range
    /// end already at the muscle's limit).
    pub pruned_bounds: u64,
    /// LPs the fast solver handed to its fallback.
    pub fallbacks: u64,
    /// The motion's columns as used: `{used, ignored, missing}` and, where
    /// the motion has them, its per-frame moment arms and muscle series.
    #[schema(value_type = Object)]
    pub motion_columns: Value,
}

/// One muscle's bounds, summarised over directions: with lower_k(d, alpha)
/// and upper_k(d, alpha) the least and greatest activation a_j over
/// {a in limits : A_k a = alpha c_k(d) J_k,v^T d}, each (a, K) array holds
/// the least or greatest of them over the directions where alpha is `ok`.
#[derive(Debug, Clone, Serialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub(crate) struct BoundRanges {
    /// min_d lower_k(d, alpha): the least activation the muscle needs in any
    /// direction.
    pub lower_min: Vec<Vec<Option<f64>>>,
    /// max_d lower_k(d, alpha): the most it must be activated in some direction.
    pub lower_max: Vec<Vec<Option<f64>>>,
    /// min_d upper_k(d, alpha).
    pub upper_min: Vec<Vec<Option<f64>>>,
    /// max_d upper_k(d, alpha).
    pub upper_max: Vec<Vec<Option<f64>>>,
}

fn finite(x: f64) -> Option<f64> {
    x.is_finite().then_some(x)
}

impl MotionVectormap {
    /// The result of frames `maps` (one per frame).
    pub fn new(
        (model, motion): (&str, &str),
        (postures, times): (&[usize], &[f64]),
        dirs: &Directions,
        (muscles, alphas): (Vec<String>, &[f64]),
        maps: &[FrameMap],
        motion_columns: Value,
    ) -> Self {
        let directions = dirs.as_arrays();
        let n_a = alphas.len();
        let series = |mi: usize, v: usize| -> Vec<Vec<Option<f64>>> {
            (0..n_a)
                .map(|ai| {
                    (maps.iter())
                        .map(|m| finite(m.bound_ranges[(mi * n_a + ai) * RANGE_VALUES + v]))
                        .collect()
                })
                .collect()
        };
        let bounds = (muscles.iter().enumerate())
            .map(|(mi, name)| {
                let b = BoundRanges {
                    lower_min: series(mi, 0),
                    lower_max: series(mi, 1),
                    upper_min: series(mi, 2),
                    upper_max: series(mi, 3),
                };
                (name.clone(), b)
            })
            .collect();
        let any_volume = maps.iter().any(|m| m.volume.is_some());
        MotionVectormap {
            model: model.into(),
            motion: motion.into(),
            time_s: times.to_vec(),
            frames: postures.to_vec(),
            max_force: (maps.iter())
                .map(|m| m.max_force.iter().map(|&c| finite(c)).collect())
                .collect(),
            peak_force: maps.iter().map(|m| m.peak.map(|p| p.0)).collect(),
            peak_index: maps.iter().map(|m| m.peak.map(|p| p.1)).collect(),
            peak_direction: maps
                .iter()
                .map(|m| m.peak.map(|p| directions[p.1]))
                .collect(),
            directions,
            not_ok: maps.iter().map(|m| m.not_ok).collect(),
            muscles,
            alphas: alphas.to_vec(),
            bounds,
            volume: any_volume.then(|| maps.iter().map(|m| m.volume).collect()),
            lp_count: maps.iter().map(|m| m.lp_count).sum(),
            implied_bounds: maps.iter().map(|m| m.implied_bounds).sum(),
            pruned_bounds: maps.iter().map(|m| m.pruned_bounds).sum(),
            fallbacks: maps.iter().map(|m| m.fallbacks).sum(),
            motion_columns,
        }
    }
}

/// The result as a table, one row per frame and direction: `frame`,
/// `time_s`, `direction` (its index), `x`, `y`, `z`, `max_force` (NaN where
/// null), frame-major.
pub(super) fn table(r: &StoredResult, n: &Narrowing) -> Result<Table, RenderError> {
    let result = whole(KIND, r, n, None)?;
    let (frames, times) = (floats(&result["frames"]), floats(&result["time_s"]));
    let dirs: Vec<Vec<f64>> = (result["directions"].as_array().into_iter().flatten())
        .map(floats)
        .collect();
    let nd = dirs.len();
    let rows = frames.len() * nd;
    let per_row = |f: &dyn Fn(usize, usize) -> f64| -> Vec<f64> {
        (0..rows).map(|i| f(i / nd, i % nd)).collect()
    };
    let force = |k: usize, d: usize| result["max_force"][k][d].as_f64().unwrap_or(f64::NAN);
    let cols = vec![
        ("frame".to_string(), per_row(&|k, _| frames[k])),
        ("time_s".to_string(), per_row(&|k, _| times[k])),
        ("direction".to_string(), per_row(&|_, d| d as f64)),
        ("x".to_string(), per_row(&|_, d| dirs[d][0])),
        ("y".to_string(), per_row(&|_, d| dirs[d][1])),
        ("z".to_string(), per_row(&|_, d| dirs[d][2])),
        ("max_force".to_string(), per_row(&force)),
    ];
    Ok(Table::from_columns(cols))
}

/// The directions of `?direction=` (comma-separated indices), by default
/// those nearest +-x, +-y and +-z, each once.
fn chosen(result: &Value, q: &FigureQuery) -> Result<Vec<usize>, Invalid> {
    let dirs: Vec<Vec<f64>> = (result["directions"].as_array().into_iter().flatten())
        .map(floats)
        .collect();
    let Some(list) = q.direction.as_deref() else {
        let mut picked: Vec<usize> = vec![];
        for axis in 0..6 {
            let sign = if axis % 2 == 0 { 1.0 } else { -1.0 };
            let nearest = (0..dirs.len())
                .max_by(|&a, &b| (sign * dirs[a][axis / 2]).total_cmp(&(sign * dirs[b][axis / 2])));
            if let Some(k) = nearest.filter(|k| !picked.contains(k)) {
                picked.push(k);
            }
        }
        return Ok(picked);
    };
    (list.split(',').map(str::trim))
        .map(|s| match s.parse::<usize>() {
            Ok(k) if k < dirs.len() => Ok(k),
            _ => Err(Invalid::one(
                "?direction",
                format!(
                    "expected comma-separated direction indices below {}, found {s:?}",
                    dirs.len()
                ),
            )),
        })
        .collect()
}

/// The series of the figure: the chosen directions' c_k(d) and the peak.
fn series(r: &StoredResult, q: &FigureQuery) -> Result<ForceSeries, Invalid> {
    let result = &r.meta["result"];
    let label = |d: &Value| {
        let v = floats(d);
        format!("d = ({:.2}, {:.2}, {:.2})", v[0], v[1], v[2])
    };
    let lines = chosen(result, q)?
        .into_iter()
        .map(|d| {
            let ys = (result["max_force"].as_array().into_iter().flatten())
                .map(|row| row[d].as_f64().unwrap_or(f64::NAN))
                .collect();
            (format!("#{d} {}", label(&result["directions"][d])), ys)
        })
        .collect();
    Ok(ForceSeries {
        time_s: floats(&result["time_s"]),
        lines,
        peak: (result["peak_force"].as_array().into_iter().flatten())
            .map(|x| x.as_f64().unwrap_or(f64::NAN))
            .collect(),
    })
}

pub(super) static FIGURES: [Figure; 1] = [Figure {
    name: "max_force_over_time",
    default_size: |_, _| (1000, 600),
    draw: |ctx, r, q, size| {
        let d = series(r, q)?;
        let heading = ctx.heading("Maximum endpoint force along the motion", None);
        let mut svg = crate::figures::svg::Svg::new(size.0, size.1);
        let area = svg.heading(&heading);
        draw(&mut svg, area, &d);
        Ok(svg.finish())
    },
}];
