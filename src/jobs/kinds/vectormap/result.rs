//! The `vectormap` result: its JSON, written member by member as the stored
//! frames are decoded (`?muscles=` and `?alphas=` narrow the bounds and
//! activation columns), its exact bound curves, and its schema.

use std::io::Write;

use utoipa::ToSchema;

use crate::feasibility::curves::Curve;
use crate::jobs::kinds::sweep::result::{direction_count, per_alpha};
use crate::result::codec::{CodecError, StoredResult};
use crate::result::error::RenderError;
use crate::result::json::{
    JsonObject, column_rows, directions, floats, numbers, provenance, statuses, strings, write_row,
};
use crate::result::layout::{Bound, Field};
use crate::result::narrowing::Narrowing;
use crate::result::table::blocks;

pub fn write_json(r: &StoredResult, n: &Narrowing, w: &mut dyn Write) -> Result<(), RenderError> {
    let muscles = strings(&r.meta["muscles"]);
    let alphas = floats(&r.meta["alphas"]);
    let mi = n.muscle_indices(&muscles)?;
    let ai = n.alpha_indices(&alphas)?;
    let act_names = strings(&r.meta["activation_muscles"]);
    let nd = direction_count(r);
    let mut o = JsonObject::new(w)?;
    o.field("model", &r.meta["model"])?;
    directions(o.key("directions")?, r)?;
    for (key, field) in [
        ("lat_deg", Field::LatDeg),
        ("lon_deg", Field::LonDeg),
        ("max_force", Field::MaxForce),
    ] {
        numbers(o.key(key)?, r, &field)?;
    }
    // Results computed before c_min and per-alpha statuses have neither.
    if r.has(&Field::MinForce) {
        numbers(o.key("min_force")?, r, &Field::MinForce)?;
    }
    // Narrowed: only the selected muscles' columns, named in `activation_muscles`.
    let act_cols: Vec<usize> = match &n.muscles {
        None => (0..act_names.len()).collect(),
        Some(want) => want
            .iter()
            .filter_map(|m| act_names.iter().position(|a| a == m))
            .collect(),
    };
    o.field(
        "activation_muscles",
        &act_cols.iter().map(|&j| &act_names[j]).collect::<Vec<_>>(),
    )?;
    let columns: Vec<Field> = act_cols
        .iter()
        .map(|&j| Field::Activation {
            muscle: act_names[j].clone(),
        })
        .collect();
    column_rows(o.key("activation_at_max")?, r, &columns, nd)?;
    numbers(o.key("width_at_max")?, r, &Field::WidthAtMax)?;
    statuses(o.key("status")?, r, &Field::Status, 0..nd)?;
    o.field("alphas", &ai.iter().map(|&i| alphas[i]).collect::<Vec<_>>())?;
    if r.has(&Field::AlphaStatus) {
        let w = o.key("alpha_status")?;
        w.write_all(b"[")?;
        for (k, &a) in ai.iter().enumerate() {
            if k > 0 {
                w.write_all(b",")?;
            }
            statuses(w, r, &Field::AlphaStatus, a * nd..(a + 1) * nd)?;
        }
        w.write_all(b"]")?;
    }
    let mut bounds = JsonObject::new(o.key("bounds")?)?;
    for &m in &mi {
        let name = &muscles[m];
        let mut b = JsonObject::new(bounds.key(name)?)?;
        for bound in Bound::BOTH {
            let muscle = name.clone();
            let field = Field::Bound { bound, muscle };
            per_alpha(b.key(bound.name())?, r, &field, &ai, 0, nd)?;
        }
        for bound in Bound::BOTH {
            let muscle = name.clone();
            let points = Field::CurvePoints { bound, muscle };
            if r.has(&points) {
                let w = b.key(&format!("{}_curve", bound.name()))?;
                curves_json(w, r, bound, name)?;
            }
        }
        b.finish()?;
    }
    bounds.finish()?;
    for key in ["alpha_min", "curve_failures"] {
        if let Some(v) = r.meta.get(key) {
            o.field(key, v)?;
        }
    }
    o.field("provenance", &provenance(r))?;
    o.finish()?;
    Ok(())
}

/// Where each direction's breakpoints start in a muscle's curve points.
fn curve_offsets(r: &StoredResult, bound: Bound, muscle: &str) -> Result<Vec<usize>, CodecError> {
    let muscle = muscle.to_string();
    let offsets = r.array(&Field::CurveOffsets { bound, muscle })?;
    Ok(offsets.into_iter().map(|x| x as usize).collect())
}

/// One muscle's exact curves as JSON: per direction, `[[alpha, value], ...]`,
/// a block of directions at a time.
fn curves_json(
    w: &mut dyn Write,
    r: &StoredResult,
    bound: Bound,
    muscle: &str,
) -> Result<(), RenderError> {
    let offsets = curve_offsets(r, bound, muscle)?;
    let points = Field::CurvePoints {
        bound,
        muscle: muscle.to_string(),
    };
    let dirs = offsets.len().saturating_sub(1);
    let mut buf = vec![b'['];
    for b in blocks(0..dirs, 1024) {
        let (p0, p1) = (offsets[b.start], offsets[b.end]);
        let values = r.range(&points, 2 * p0..2 * p1)?;
        for k in b.clone() {
            if k > 0 {
                buf.push(b',');
            }
            let curve = &values[2 * (offsets[k] - p0)..2 * (offsets[k + 1] - p0)];
            buf.push(b'[');
            for (i, p) in curve.chunks_exact(2).enumerate() {
                if i > 0 {
                    buf.push(b',');
                }
                write_row(&mut buf, p);
            }
            buf.push(b']');
        }
        w.write_all(&buf)?;
        buf.clear();
    }
    buf.push(b']');
    w.write_all(&buf)?;
    Ok(())
}

/// One muscle's exact curves of `bound`, when the job computed them: per
/// direction, its breakpoints (alpha, value).
pub fn curves(
    r: &StoredResult,
    bound: Bound,
    muscle: &str,
) -> Result<Option<Vec<Curve>>, CodecError> {
    let points = Field::CurvePoints {
        bound,
        muscle: muscle.to_string(),
    };
    if !r.has(&points) {
        return Ok(None);
    }
    let points = r.array(&points)?;
    let offsets = curve_offsets(r, bound, muscle)?;
    Ok(Some(
        offsets
            .windows(2)
            .map(|w| {
                (w[0]..w[1])
                    .map(|i| (points[2 * i], points[2 * i + 1]))
                    .collect()
            })
            .collect(),
    ))
}

/// A `vectormap` result (`GET /v1/jobs/{id}/result`). Shapes: n directions,
/// a alphas and m muscles with bounds; `?alphas=` narrows a to those listed,
/// `?muscles=` narrows `bounds` and `activation_muscles` to those listed.
#[derive(ToSchema)]
#[serde(deny_unknown_fields)]
pub struct VectormapResult {
    /// Model id.
    pub model: String,
    /// Unit directions d, (n, 3).
    #[schema(value_type = Vec<crate::jobs::kinds::fields::Vec3>)]
    pub directions: Vec<[f64; 3]>,
    /// Latitude of each direction, degrees, (n).
    pub lat_deg: Vec<f64>,
    /// Longitude of each direction, degrees, (n).
    pub lon_deg: Vec<f64>,
    /// c(d), the largest static endpoint force along d, N, (n); null where the
    /// direction's status is not `ok`.
    pub max_force: Vec<Option<f64>>,
    /// c_min(d), the least force along d the activation floors impose, N (0
    /// without floors), (n).
    pub min_force: Vec<Option<f64>>,
    /// The muscles of `activation_at_max`'s columns: all of the model's, or
    /// those of `?muscles=`.
    pub activation_muscles: Vec<String>,
    /// One activation pattern achieving c(d), (n, activation_muscles), in [0, 1].
    pub activation_at_max: Vec<Vec<Option<f64>>>,
    /// Widest alpha = 1 range (upper - lower) over the muscles with bounds, (n):
    /// how far the activation at maximal force is from unique; null without
    /// alpha 1 among the job's alphas.
    pub width_at_max: Vec<Option<f64>>,
    /// Each direction's status, (n).
    pub status: Vec<crate::feasibility::vectormap::DirectionStatus>,
    /// The alphas of `bounds` (fractions of c(d)), ascending, (a).
    pub alphas: Vec<f64>,
    /// Status per alpha and direction, (a, n).
    pub alpha_status: Vec<Vec<crate::feasibility::vectormap::DirectionStatus>>,
    /// Per muscle (by name), its feasible activation bounds.
    pub bounds: std::collections::BTreeMap<String, MuscleBounds>,
    /// With `"alphas": "exact"`: the curves' lower end.
    pub alpha_min: Option<f64>,
    /// With `"alphas": "exact"`: directions whose curves failed (left empty).
    pub curve_failures: Option<u64>,
    pub provenance: crate::jobs::kinds::results::Provenance,
}

/// One muscle's feasible activation range at each alpha: the least and greatest
/// activation a_j over {a in limits : R F a = J^T alpha c(d) d}.
#[derive(ToSchema)]
#[serde(deny_unknown_fields)]
pub struct MuscleBounds {
    /// Least activation, (a, n); null where the alpha is infeasible or failed.
    pub lower: Vec<Vec<Option<f64>>>,
    /// Greatest activation, (a, n).
    pub upper: Vec<Vec<Option<f64>>>,
    /// With `"alphas": "exact"`: per direction, the breakpoints
    /// `[alpha, activation]` of the least activation over [alpha_min, 1]
    /// (linear between them), (n, points, 2).
    #[schema(value_type = Option<Vec<Vec<crate::jobs::kinds::results::Vec2>>>)]
    pub lower_curve: Option<Vec<Vec<[f64; 2]>>>,
    /// As `lower_curve`, for the greatest activation.
    #[schema(value_type = Option<Vec<Vec<crate::jobs::kinds::results::Vec2>>>)]
    pub upper_curve: Option<Vec<Vec<[f64; 2]>>>,
}
