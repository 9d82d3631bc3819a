//! The stored documents of the sweep kinds: a vectormap (with its exact
//! bound curves) and the statistics across models, one array per muscle and
//! bound so a narrowed read decodes only what it serves.

use std::sync::Arc;

use serde_json::json;

use super::merge::EncodedBounds;
use crate::feasibility::curves::BoundCurves;
use crate::feasibility::stats::VectormapStats;
use crate::feasibility::vectormap::DirectionStatus;
use crate::feasibility::{ForceProblem, Vectormap};
use crate::lp::choice::{SolverChoice, make_solver};
use crate::result::codec::ResultDoc;
use crate::result::layout::{Bound, Field, Stat};
use crate::sphere::Directions;

/// The stored result of a `vectormap` job; `encoded` holds its bound series
/// when a merge has compressed them (`vm`'s own are then empty).
pub(crate) fn vectormap_doc(
    model_id: &str,
    problem: &ForceProblem,
    choice: SolverChoice,
    vm: Vectormap,
    encoded: Option<EncodedBounds>,
) -> ResultDoc {
    let mut doc = ResultDoc::new(json!({
        "model": model_id,
        "activation_muscles": problem.muscles,
        "solver": make_solver(choice).describe(),
        "lp_count": vm.lp_count,
        "implied_bounds": vm.implied_bounds,
        "fallbacks": vm.fallbacks,
    }));
    push_directions(&mut doc, &vm.directions);
    push_vectormap(&mut doc, vm, encoded, &problem.muscles);
    doc
}

/// The stored result of a `vectormap_stats` job.
pub(crate) fn stats_doc(
    model_ids: &[String],
    choice: SolverChoice,
    st: &VectormapStats,
) -> ResultDoc {
    let directions = &st.directions;
    let mut doc = ResultDoc::new(json!({
        "models": model_ids,
        "shared_muscles": st.shared_muscles,
        "alphas": st.alphas,
        "solver": make_solver(choice).describe(),
        "lp_count": st.per_model.iter().map(|v| v.lp_count).sum::<u64>(),
        "implied_bounds": st.per_model.iter().map(|v| v.implied_bounds).sum::<u64>(),
        "fallbacks": st.per_model.iter().map(|v| v.fallbacks).sum::<u64>(),
    }));
    push_directions(&mut doc, directions);
    let n = directions.len();
    doc.push(
        Field::StatMaxForce(Stat::Mean),
        vec![n],
        st.mean_max_force.clone(),
    );
    doc.push(
        Field::StatMaxForce(Stat::Sd),
        vec![n],
        st.sd_max_force.clone(),
    );
    let shape = vec![st.shared_muscles.len(), st.alphas.len(), n];
    for (stat, bound, data) in [
        (Stat::Mean, Bound::Lower, &st.mean_lower),
        (Stat::Sd, Bound::Lower, &st.sd_lower),
        (Stat::Mean, Bound::Upper, &st.mean_upper),
        (Stat::Sd, Bound::Upper, &st.sd_upper),
    ] {
        doc.push(Field::StatBound(stat, bound), shape.clone(), data.clone());
    }
    for (i, vm) in st.per_model.iter().enumerate() {
        doc.push(Field::ModelMaxForce(i), vec![n], vm.max_force.clone());
        doc.push(Field::ModelStatus(i), vec![n], status_codes(&vm.status));
        // Each individual's bounds of the shared muscles, in the layout of the means.
        for (bound, data) in [(Bound::Lower, &vm.lower), (Bound::Upper, &vm.upper)] {
            doc.push(model_bound(i, bound), shape.clone(), data.clone());
        }
    }
    doc
}

/// Model `i`'s bounds in a stats result, (m, a, n) over the shared muscles
/// (results stored before they were kept have none).
pub(crate) fn model_bound(i: usize, bound: Bound) -> Field {
    Field::own("vectormap_stats", format!("model{i}_{}", bound.name()))
}

pub(crate) fn push_directions(doc: &mut ResultDoc, dirs: &Directions) {
    let n = dirs.len();
    let xyz: Vec<f64> = dirs.0.iter().flat_map(|d| [d.x, d.y, d.z]).collect();
    let (lat, lon) = dirs.lat_lon_deg();
    doc.push(Field::Directions, vec![n, 3], xyz);
    doc.push(Field::LatDeg, vec![n], lat);
    doc.push(Field::LonDeg, vec![n], lon);
}

/// Statuses as numbers: 0 ok, 1 infeasible, 2 unbounded, 3 failed.
pub(crate) fn status_codes(status: &[DirectionStatus]) -> Vec<f64> {
    status.iter().map(|s| s.code()).collect()
}

/// Stores exact bound curves: per muscle and bound, the breakpoints of all
/// directions flattened as [alpha, value, alpha, value, ...] with per-direction offsets
/// (in breakpoints) so a direction's curve is `points[off[k]..off[k+1]]`.
pub(crate) fn push_curves(doc: &mut ResultDoc, names: &[String], c: &BoundCurves) {
    let meta = doc.meta.as_object_mut().expect("object");
    meta.insert("alpha_min".into(), json!(c.alpha_min));
    meta.insert("curve_failures".into(), json!(c.failures));
    for (mi, name) in names.iter().enumerate() {
        for (bound, curves) in [(Bound::Lower, &c.lower[mi]), (Bound::Upper, &c.upper[mi])] {
            let mut offsets = Vec::with_capacity(curves.len() + 1);
            let mut points = Vec::new();
            offsets.push(0.0);
            for curve in curves {
                points.extend(curve.iter().flat_map(|&(a, v)| [a, v]));
                offsets.push((points.len() / 2) as f64);
            }
            let n_points = points.len() / 2;
            let muscle = name.clone();
            doc.push(
                Field::CurvePoints {
                    bound,
                    muscle: muscle.clone(),
                },
                vec![n_points, 2],
                points,
            );
            doc.push(
                Field::CurveOffsets { bound, muscle },
                vec![curves.len() + 1],
                offsets,
            );
        }
    }
}

/// Stores a vectormap: one array per muscle and bound, so narrowing by muscle
/// reads only that muscle's frames. The arrays share the map's buffers (a
/// 100,000-direction map's bounds are ~300 MB), or are `encoded`'s frames:
/// nothing is copied.
fn push_vectormap(
    doc: &mut ResultDoc,
    vm: Vectormap,
    encoded: Option<EncodedBounds>,
    activation_names: &[String],
) {
    let n = vm.n_dirs();
    let n_a = vm.alphas.len();
    let meta = doc.meta.as_object_mut().expect("object");
    meta.insert("alphas".into(), json!(vm.alphas));
    meta.insert("muscles".into(), json!(vm.muscles));
    let (width, frames) = match encoded {
        Some(e) => (e.width_at_max, Some(e.arrays)),
        None => (vm.width_at_max(), None),
    };
    doc.push(Field::MaxForce, vec![n], vm.max_force);
    doc.push(Field::MinForce, vec![n], vm.min_force);
    doc.push(Field::Status, vec![n], status_codes(&vm.status));
    doc.push(
        Field::AlphaStatus,
        vec![n_a, n],
        status_codes(&vm.alpha_status),
    );
    doc.push(Field::WidthAtMax, vec![n], width);
    // One array per muscle (a column of the column-major matrix), like the bounds.
    let activation = Arc::new(Vec::from(vm.activation_at_max.data));
    for (j, name) in activation_names.iter().enumerate() {
        let muscle = name.clone();
        doc.push_shared(
            Field::Activation { muscle },
            vec![n],
            &activation,
            j * n..(j + 1) * n,
        );
    }
    let field = |bound, muscle: &String| Field::Bound {
        bound,
        muscle: muscle.clone(),
    };
    let shape = vec![n_a, n];
    let bounds = [Bound::Lower, Bound::Upper];
    if let Some(frames) = frames {
        for (m, arrays) in vm.muscles.iter().zip(frames) {
            for (bound, f) in bounds.into_iter().zip(arrays) {
                doc.push_frames(field(bound, m), shape.clone(), f);
            }
        }
        return;
    }
    let (lower, upper) = (Arc::new(vm.lower), Arc::new(vm.upper));
    for (mi, m) in vm.muscles.iter().enumerate() {
        let rows = mi * n_a * n..(mi + 1) * n_a * n;
        for (bound, data) in bounds.into_iter().zip([&lower, &upper]) {
            doc.push_shared(field(bound, m), shape.clone(), data, rows.clone());
        }
    }
}
