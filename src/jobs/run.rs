//! Running a job spec through the engines and encoding its result for storage.

use std::time::Instant;

use serde_json::{Value, json};

use super::spec::{JobSpec, SolverChoice};
use crate::control::{Cancelled, Control};
use crate::feasibility::polytope::polytope_result;
use crate::feasibility::stats::{VectormapStats, vectormap_stats};
use crate::feasibility::{
    ForceProblem, Vectormap, feasible_force_polytope, force_monte_carlo, optimum, vectormap,
};
use crate::lp::LpSolver;
use crate::lp::clarabel::Clarabel;
use crate::sphere::Directions;
use crate::store::codec::ResultDoc;

/// A fresh solver of the chosen kind (one per worker chunk).
pub fn make_solver(choice: SolverChoice) -> Box<dyn LpSolver> {
    match choice {
        SolverChoice::Fast | SolverChoice::Reference => Box::new(Clarabel::new()),
    }
}

/// Why a job produced no result.
#[derive(Debug, thiserror::Error)]
pub enum RunError {
    #[error(transparent)]
    Cancelled(#[from] Cancelled),
    /// The engine refused or failed; the message is for the user.
    #[error("{0}")]
    Failed(String),
}

/// Maps an engine error to a job failure (cancellation stays cancellation).
fn engine_error(e: impl std::fmt::Display, cancelled: bool) -> RunError {
    if cancelled {
        RunError::Cancelled(Cancelled)
    } else {
        RunError::Failed(e.to_string())
    }
}

/// A small result stored whole as JSON in the header.
fn whole(result: Value) -> ResultDoc {
    ResultDoc::new(json!({ "result": result }))
}

/// Computes `spec`, returning the encodable result with provenance.
pub fn run(
    spec: &JobSpec,
    id: &str,
    params: &Value,
    control: &Control,
) -> Result<ResultDoc, RunError> {
    let t0 = Instant::now();
    control.set_total(spec.total_work());
    let mut doc = match spec {
        JobSpec::Vectormap {
            model_id,
            problem,
            directions,
            sweep,
            solver,
        } => {
            let choice = *solver;
            let vm = vectormap(problem, directions, sweep, &|| make_solver(choice), control)?;
            vectormap_doc(model_id, problem, choice, &vm)
        }
        JobSpec::VectormapStats {
            model_ids,
            problems,
            directions,
            alphas,
            solver,
        } => {
            let choice = *solver;
            let st = vectormap_stats(
                problems,
                directions,
                alphas,
                &|| make_solver(choice),
                control,
            )?;
            stats_doc(model_ids, choice, &st)
        }
        JobSpec::Polytope { problem, params } => {
            let make = || make_solver(SolverChoice::Fast);
            let poly = feasible_force_polytope(problem, &params.spec(), &make, control)
                .map_err(|e| engine_error(e, control.check().is_err()))?;
            whole(polytope_result(&poly, params.slice_normal.as_ref()))
        }
        JobSpec::ForceMonteCarlo { model, params } => {
            let make = || make_solver(SolverChoice::Fast);
            let mc = force_monte_carlo(
                model,
                &params.activation_limits,
                &params.directions,
                &params.spec,
                &make,
                control,
            )
            .map_err(|e| engine_error(e, control.check().is_err()))?;
            whole(mc.to_json())
        }
        JobSpec::Optimum { problem, params } => {
            let o = optimum(
                problem,
                &params.direction,
                params.alpha,
                &mut Clarabel::new(),
            )
            .map_err(|e| engine_error(e, false))?;
            control.advance(1);
            whole(o.to_json())
        }
    };
    with_provenance(&mut doc, spec, id, params, t0.elapsed().as_secs_f64());
    Ok(doc)
}

/// Adds the provenance (job, parameters, versions, timings) to a result's metadata.
pub fn with_provenance(
    doc: &mut ResultDoc,
    spec: &JobSpec,
    id: &str,
    params: &Value,
    compute_s: f64,
) {
    let meta = doc.meta.as_object_mut().expect("meta is an object");
    meta.insert(
        "provenance".into(),
        json!({
            "job": id,
            "kind": kind_name(spec),
            "params": params,
            "service_version": env!("CARGO_PKG_VERSION"),
            "engine_revision": super::spec::ENGINE_REVISION,
            "timings": {"compute_s": compute_s},
            "threads": rayon::current_num_threads(),
        }),
    );
}

/// The stored result of a `vectormap` job.
pub fn vectormap_doc(
    model_id: &str,
    problem: &ForceProblem,
    choice: SolverChoice,
    vm: &Vectormap,
) -> ResultDoc {
    let mut doc = ResultDoc::new(json!({
        "model": model_id,
        "activation_muscles": problem.muscles,
        "solver": make_solver(choice).describe(),
        "lp_count": vm.lp_count,
        "fallbacks": vm.fallbacks,
    }));
    push_directions(&mut doc, &vm.directions);
    push_vectormap(&mut doc, "", vm);
    doc
}

/// The stored result of a `vectormap_stats` job.
pub fn stats_doc(model_ids: &[String], choice: SolverChoice, st: &VectormapStats) -> ResultDoc {
    let directions = &st.directions;
    let mut doc = ResultDoc::new(json!({
        "models": model_ids,
        "shared_muscles": st.shared_muscles,
        "alphas": st.alphas,
        "solver": make_solver(choice).describe(),
        "lp_count": st.per_model.iter().map(|v| v.lp_count).sum::<u64>(),
        "fallbacks": st.per_model.iter().map(|v| v.fallbacks).sum::<u64>(),
    }));
    push_directions(&mut doc, directions);
    let n = directions.len();
    doc.push("mean_max_force", vec![n], st.mean_max_force.clone());
    doc.push("sd_max_force", vec![n], st.sd_max_force.clone());
    let shape = vec![st.shared_muscles.len(), st.alphas.len(), n];
    doc.push("mean_lower", shape.clone(), st.mean_lower.clone());
    doc.push("sd_lower", shape.clone(), st.sd_lower.clone());
    doc.push("mean_upper", shape.clone(), st.mean_upper.clone());
    doc.push("sd_upper", shape, st.sd_upper.clone());
    for (i, vm) in st.per_model.iter().enumerate() {
        doc.push(format!("model{i}/max_force"), vec![n], vm.max_force.clone());
        doc.push(format!("model{i}/status"), vec![n], status_codes(vm));
    }
    doc
}

pub fn kind_name(spec: &JobSpec) -> &'static str {
    match spec {
        JobSpec::Vectormap { .. } => "vectormap",
        JobSpec::VectormapStats { .. } => "vectormap_stats",
        JobSpec::Polytope { .. } => "polytope",
        JobSpec::ForceMonteCarlo { .. } => "force_monte_carlo",
        JobSpec::Optimum { .. } => "optimum",
    }
}

fn push_directions(doc: &mut ResultDoc, dirs: &Directions) {
    let n = dirs.len();
    let xyz: Vec<f64> = dirs.0.iter().flat_map(|d| [d.x, d.y, d.z]).collect();
    let (lat, lon) = dirs.lat_lon_deg();
    doc.push("directions", vec![n, 3], xyz);
    doc.push("lat_deg", vec![n], lat);
    doc.push("lon_deg", vec![n], lon);
}

/// Direction status as numbers: 0 ok, 1 infeasible, 2 unbounded, 3 failed.
pub(crate) fn status_codes(vm: &Vectormap) -> Vec<f64> {
    vm.status.iter().map(|s| s.code()).collect()
}

/// Stores a vectormap: one array per muscle and bound, so narrowing by muscle
/// reads only that muscle's frames.
fn push_vectormap(doc: &mut ResultDoc, prefix: &str, vm: &Vectormap) {
    let n = vm.n_dirs();
    let n_a = vm.alphas.len();
    let meta = doc.meta.as_object_mut().expect("object");
    meta.insert("alphas".into(), json!(vm.alphas));
    meta.insert("muscles".into(), json!(vm.muscles));
    doc.push(format!("{prefix}max_force"), vec![n], vm.max_force.clone());
    doc.push(format!("{prefix}status"), vec![n], status_codes(vm));
    doc.push(format!("{prefix}width_at_max"), vec![n], vm.width_at_max());
    let cols = vm.activation_at_max.ncols();
    // Row-major [direction][muscle].
    let act: Vec<f64> = (0..n)
        .flat_map(|k| (0..cols).map(move |j| (k, j)))
        .map(|(k, j)| vm.activation_at_max[(k, j)])
        .collect();
    doc.push(format!("{prefix}activation_at_max"), vec![n, cols], act);
    for (mi, m) in vm.muscles.iter().enumerate() {
        let start = mi * n_a * n;
        let end = start + n_a * n;
        doc.push(
            format!("{prefix}lower/{m}"),
            vec![n_a, n],
            vm.lower[start..end].to_vec(),
        );
        doc.push(
            format!("{prefix}upper/{m}"),
            vec![n_a, n],
            vm.upper[start..end].to_vec(),
        );
    }
}
