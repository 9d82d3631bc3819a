//! The sphere maps both sweep kinds draw: a force map over the directions
//! (c(d), or its mean and SD across models) and each muscle's lower and upper
//! bounds at the job's alphas (the paper's Figures 2-4), with the query
//! parameters they read.

use super::result::Sweeps;
use crate::figures::colour::Scale;
use crate::figures::sphere::{MapPanel, Projection, View, wrap_deg};
use crate::figures::vector_maps;
use crate::jobs::kinds::figure::{FigureContext, FigureQuery};
use crate::model::fields::Invalid;
use crate::result::codec::{CodecError, StoredResult};
use crate::result::error::RenderError;
use crate::result::json::{floats, strings};
use crate::result::layout::{Bound, Field, Stat};

/// Default size of a single map.
pub(crate) const MAP_SIZE: (u32, u32) = (1000, 560);

/// `?muscle`, required, among `available`.
pub(crate) fn pick_muscle(q: &FigureQuery, available: &[String]) -> Result<usize, Invalid> {
    let list = available.join(",");
    let Some(m) = q.muscle.as_deref() else {
        return Err(Invalid::one(
            "?muscle",
            format!("this figure needs ?muscle=, one of {list}"),
        ));
    };
    available.iter().position(|a| a == m).ok_or_else(|| {
        Invalid::one(
            "?muscle",
            format!("no muscle {m:?} in this result; it has {list}"),
        )
    })
}

/// `?alpha` among `available` (matched to 1e-9), or every alpha when absent.
pub(crate) fn pick_alphas(q: &FigureQuery, available: &[f64]) -> Result<Vec<usize>, Invalid> {
    if available.is_empty() {
        return Err(Invalid::one(
            "?alpha",
            "this job computed no activation bounds (it was submitted without alphas)",
        ));
    }
    let Some(s) = q.alpha.as_deref() else {
        return Ok((0..available.len()).collect());
    };
    let a = s.trim().parse::<f64>().ok().filter(|a| a.is_finite());
    a.and_then(|a| available.iter().position(|b| (a - b).abs() < 1e-9))
        .map(|i| vec![i])
        .ok_or_else(|| {
            Invalid::one(
                "?alpha",
                format!("alpha {s:?} is not in this result; it has {available:?}"),
            )
        })
}

/// `?projection` (default Mollweide).
pub fn projection(q: &FigureQuery) -> Result<Projection, Invalid> {
    let s = q.projection.as_deref().unwrap_or("mollweide");
    Projection::parse(s).ok_or_else(|| {
        Invalid::one(
            "?projection",
            format!("expected mollweide or equirectangular, found {s:?}"),
        )
    })
}

/// The map's view: `?projection` and `?centre`, the longitude in degrees
/// (-180..=180) drawn in the middle, or `peak` (the default): the whole degree
/// nearest the longitude of the largest c(d) (for statistics, of the mean), as
/// the dashboard centres its maps.
pub fn view(q: &FigureQuery, r: &StoredResult) -> Result<View, RenderError> {
    let projection = projection(q)?;
    let centre_deg = match q.centre.as_deref().map(str::trim) {
        None | Some("peak") => peak_longitude(r)?,
        Some(s) => s
            .parse::<f64>()
            .ok()
            .filter(|c| (-180.0..=180.0).contains(c))
            .ok_or_else(|| {
                Invalid::one(
                    "?centre",
                    format!(
                        "expected a longitude in degrees from -180 to 180 or \"peak\", found {s:?}"
                    ),
                )
            })?,
    };
    Ok(View {
        projection,
        centre_deg,
    })
}

/// The whole degree nearest the longitude of the largest finite c(d) (the
/// mean across models for statistics); 0 when there is none.
fn peak_longitude(r: &StoredResult) -> Result<f64, CodecError> {
    let field = if r.has(&Field::MaxForce) {
        Field::MaxForce
    } else {
        Field::StatMaxForce(Stat::Mean)
    };
    let force = r.array(&field)?;
    let peak = force
        .iter()
        .enumerate()
        .filter(|(_, v)| v.is_finite())
        .fold(None, |best: Option<(usize, f64)>, (i, &v)| match best {
            Some((_, b)) if b >= v => best,
            _ => Some((i, v)),
        });
    let Some((i, _)) = peak else { return Ok(0.0) };
    let d = r.range(&Field::Directions, 3 * i..3 * i + 3)?;
    Ok(wrap_deg(d[1].atan2(d[0]).to_degrees().round()))
}

/// The result's unit directions.
fn directions(r: &StoredResult) -> Result<Vec<[f64; 3]>, CodecError> {
    Ok(r.array(&Field::Directions)?
        .chunks_exact(3)
        .map(|c| [c[0], c[1], c[2]])
        .collect())
}

/// One map (`panel`) over the result's directions.
pub(crate) fn single_map(
    ctx: &FigureContext,
    r: &StoredResult,
    q: &FigureQuery,
    size: (u32, u32),
    title: &str,
    panel: MapPanel,
    scale: Scale,
) -> Result<String, RenderError> {
    let dirs = directions(r)?;
    Ok(vector_maps(
        &ctx.heading(title, None),
        &dirs,
        &[panel],
        1,
        &scale,
        view(q, r)?,
        size,
    ))
}

/// A map of forces (N) stored in `field`, its scale from zero.
pub(crate) fn force_map(
    ctx: &FigureContext,
    r: &StoredResult,
    q: &FigureQuery,
    size: (u32, u32),
    field: Field,
    title: &str,
    label: &str,
) -> Result<String, RenderError> {
    let v = r.array(&field)?;
    let scale = Scale::from_zero(&v, label);
    single_map(ctx, r, q, size, title, MapPanel::plain("", &v), scale)
}

/// The muscles with bounds and the alphas of a sweep result.
fn bound_axes(r: &StoredResult, of: Sweeps) -> (Vec<String>, Vec<f64>) {
    let key = match of {
        Sweeps::One => "muscles",
        Sweeps::Stats => "shared_muscles",
    };
    (strings(&r.meta[key]), floats(&r.meta["alphas"]))
}

/// The default size of the bounds figure: one column per selected alpha.
pub(crate) fn bounds_size(r: &StoredResult, q: &FigureQuery, of: Sweeps) -> (u32, u32) {
    let (_, alphas) = bound_axes(r, of);
    let cols = pick_alphas(q, &alphas).map_or(alphas.len(), |a| a.len());
    if cols == 1 {
        (1100, 380)
    } else {
        ((260 * cols + 120).min(4000) as u32, 420)
    }
}

/// `?muscle`'s lower (top row) and upper (bottom row) bounds, one column per
/// alpha (`?alpha`: one): the paper's Figure 4; for statistics, the means.
pub fn bounds(
    ctx: &FigureContext,
    r: &StoredResult,
    q: &FigureQuery,
    size: (u32, u32),
    of: Sweeps,
) -> Result<String, RenderError> {
    let (muscles, alphas) = bound_axes(r, of);
    let m = pick_muscle(q, &muscles)?;
    let ai = pick_alphas(q, &alphas)?;
    let dirs = directions(r)?;
    let nd = dirs.len();
    let series = |bound: Bound| -> Result<Vec<Vec<f64>>, RenderError> {
        let (data, base) = match of {
            Sweeps::Stats => (
                r.array(&Field::StatBound(Stat::Mean, bound))?,
                m * alphas.len(),
            ),
            Sweeps::One => {
                let muscle = muscles[m].clone();
                (r.array(&Field::Bound { bound, muscle })?, 0)
            }
        };
        ai.iter()
            .map(|&a| {
                let start = (base + a) * nd;
                data.get(start..start + nd)
                    .map(<[f64]>::to_vec)
                    .ok_or_else(|| {
                        let bound = bound.name();
                        CodecError::Corrupt(format!("stored {bound} bounds are short")).into()
                    })
            })
            .collect()
    };
    let (lower, upper) = (series(Bound::Lower)?, series(Bound::Upper)?);
    let mut panels = Vec::new();
    for (label, data) in [("lower", &lower), ("upper", &upper)] {
        for (k, &a) in ai.iter().enumerate() {
            panels.push(MapPanel::plain(
                format!("{label}, α = {}", alphas[a]),
                &data[k],
            ));
        }
    }
    let mean = if of == Sweeps::Stats { "mean " } else { "" };
    let title = format!(
        "Feasible activation bounds of {}: {mean}lower and upper",
        muscles[m]
    );
    Ok(vector_maps(
        &ctx.heading(title, None),
        &dirs,
        &panels,
        ai.len(),
        &Scale::activation("activation"),
        view(q, r)?,
        size,
    ))
}
