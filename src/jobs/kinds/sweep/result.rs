//! What the sweep kinds' results share: their direction count, series per
//! alpha, the table (one row per direction: the direction, the maximal force
//! or its statistics, then each selected bound series) and the caption.

use std::io::Write;

use serde_json::Value;

use crate::figures::caption::{direction_count as listed_directions, list, num};
use crate::result::codec::StoredResult;
use crate::result::error::RenderError;
use crate::result::json::{floats, series, strings, write_f64};
use crate::result::layout::{Bound, Field, Stat};
use crate::result::narrowing::Narrowing;
use crate::result::table::Table;

/// Number of directions of a sweep result.
pub(crate) fn direction_count(r: &StoredResult) -> usize {
    r.shape(&Field::LatDeg).map_or(0, |s| s[0])
}

/// The series of alphas `ai` of an array laid out `[(base + alpha) * nd + k]`.
pub(crate) fn per_alpha(
    w: &mut dyn Write,
    r: &StoredResult,
    field: &Field,
    ai: &[usize],
    base: usize,
    nd: usize,
) -> Result<(), RenderError> {
    w.write_all(b"[")?;
    for (k, &a) in ai.iter().enumerate() {
        if k > 0 {
            w.write_all(b",")?;
        }
        let start = (base + a) * nd;
        series(w, r, field, start..start + nd, write_f64)?;
    }
    w.write_all(b"]")?;
    Ok(())
}

/// Which sweep a table is of: one model's vectormap, or the statistics
/// across models (whose bounds are the means).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Sweeps {
    One,
    Stats,
}

/// A sweep result as a table, narrowed: `x, y, z, lat_deg, lon_deg`, the
/// maximal force (or its mean and SD), then per selected muscle and alpha
/// the lower and upper bound (`lower_<muscle>_<alpha>`, or the means
/// `mean_lower_<muscle>_<alpha>`).
pub fn table(r: &StoredResult, n: &Narrowing, of: Sweeps) -> Result<Table, RenderError> {
    let nd = direction_count(r);
    let stats = of == Sweeps::Stats;
    let muscles = strings(&r.meta[if stats { "shared_muscles" } else { "muscles" }]);
    let alphas = floats(&r.meta["alphas"]);
    let (mi, ai) = (n.muscle_indices(&muscles)?, n.alpha_indices(&alphas)?);
    let mut t = Table::new(nd);
    for (c, name) in ["x", "y", "z"].iter().enumerate() {
        t.stored(name.to_string(), Field::Directions, c, 3);
    }
    t.stored("lat_deg".into(), Field::LatDeg, 0, 1);
    t.stored("lon_deg".into(), Field::LonDeg, 0, 1);
    if stats {
        for s in Stat::BOTH {
            let f = Field::StatMaxForce(s);
            t.stored(f.key(), f, 0, 1);
        }
    } else {
        t.stored("max_force".into(), Field::MaxForce, 0, 1);
    }
    for m in mi {
        for &a in &ai {
            for bound in Bound::BOTH {
                let (field, start) = if stats {
                    let f = Field::StatBound(Stat::Mean, bound);
                    (f, (m * alphas.len() + a) * nd)
                } else {
                    let muscle = muscles[m].clone();
                    (Field::Bound { bound, muscle }, a * nd)
                };
                let key = if stats {
                    field.key()
                } else {
                    bound.name().into()
                };
                let name = format!("{key}_{}_{}", muscles[m], alphas[a]);
                t.stored(name, field, start, 1);
            }
        }
    }
    Ok(t)
}

/// The caption parts of a sweep: N directions, its alphas (or exact curves)
/// and its solver.
pub fn caption(params: &Value) -> Vec<String> {
    let mut parts = vec![format!(
        "N = {} directions",
        listed_directions(&params["directions"])
    )];
    match &params["alphas"] {
        Value::String(_) => parts.push(format!(
            "exact curves from α = {}",
            num(&params["alpha_min"])
        )),
        Value::Array(a) if !a.is_empty() => parts.push(format!("α {}", list(a))),
        _ => {}
    }
    if let Some(s) = params["solver"].as_str() {
        parts.push(format!("solver {s}"));
    }
    parts
}
