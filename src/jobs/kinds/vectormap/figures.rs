//! The `vectormap` figures: sphere maps of c(d), of one muscle's activation
//! at maximal force and of the widest alpha = 1 range, each muscle's bounds at
//! the job's alphas, and one direction's exact bound curves over alpha.

use super::result::curves;
use crate::figures::bound_curves as draw_curves;
use crate::figures::colour::Scale;
use crate::figures::curves::BoundCurves;
use crate::figures::sphere::{Hatch, MapPanel};
use crate::jobs::kinds::figure::{Figure, FigureContext, FigureQuery};
use crate::jobs::kinds::sweep::figures::{
    MAP_SIZE, bounds, bounds_size, force_map, pick_muscle, single_map,
};
use crate::jobs::kinds::sweep::result::{Sweeps, direction_count};
use crate::model::fields::Invalid;
use crate::result::codec::StoredResult;
use crate::result::error::RenderError;
use crate::result::json::{floats, strings};
use crate::result::layout::{Bound, Field};

pub(crate) static FIGURES: [Figure; 5] = [
    Figure {
        name: "max_force",
        default_size: |_, _| MAP_SIZE,
        draw: |ctx, r, q, size| {
            force_map(
                ctx,
                r,
                q,
                size,
                Field::MaxForce,
                "Maximal endpoint force c(d)",
                "max force (N)",
            )
        },
    },
    Figure {
        name: "activation_at_max",
        default_size: |_, _| MAP_SIZE,
        draw: activation_at_max,
    },
    Figure {
        name: "width_at_max",
        default_size: |_, _| MAP_SIZE,
        draw: |ctx, r, q, size| {
            let v = r.array(&Field::WidthAtMax)?;
            let muscles = strings(&r.meta["muscles"]).join(", ");
            single_map(
                ctx,
                r,
                q,
                size,
                &format!("Widest α = 1 activation range at maximal force over {muscles}"),
                MapPanel::plain("", &v),
                Scale::activation("activation range"),
            )
        },
    },
    Figure {
        name: "bounds",
        default_size: |r, q| bounds_size(r, q, Sweeps::One),
        draw: |ctx, r, q, size| bounds(ctx, r, q, size, Sweeps::One),
    },
    Figure {
        name: "bound_curves",
        default_size: |_, _| (900, 520),
        draw: bound_curves,
    },
];

/// Hatching tolerance when `?hatch_tol` is absent (the dashboard's default).
const HATCH_TOL: f64 = 0.05;

/// `?muscle`'s activation in the pattern found at maximal force, hatched where
/// it is not unique: where the muscle's alpha = 1 range, upper - lower, exceeds
/// `?hatch_tol` (as the dashboard hatches it), with the hatched share.
fn activation_at_max(
    ctx: &FigureContext,
    r: &StoredResult,
    q: &FigureQuery,
    size: (u32, u32),
) -> Result<String, RenderError> {
    let muscles = strings(&r.meta["activation_muscles"]);
    let m = pick_muscle(q, &muscles)?;
    let name = &muscles[m];
    let tol = hatch_tol(q)?;
    let v = r.array(&Field::Activation {
        muscle: name.clone(),
    })?;
    let flags = not_unique(r, name, tol)?;
    let legend = match &flags {
        Some(f) => {
            let k = f.iter().filter(|&&x| x).count();
            format!(
                "hatched where its α = 1 range exceeds {tol}: not unique ({:.0} %, {k} of {} directions)",
                100.0 * k as f64 / f.len().max(1) as f64,
                f.len()
            )
        }
        None => format!("uniqueness unknown: the job has no α = 1 bounds of {name}"),
    };
    let panel = MapPanel {
        title: String::new(),
        values: &v,
        hatch: Some(Hatch {
            flags: flags.as_deref(),
            legend,
        }),
    };
    single_map(
        ctx,
        r,
        q,
        size,
        &format!("One maximising activation of {name} at maximal force"),
        panel,
        Scale::activation("activation"),
    )
}

/// `?hatch_tol`, in 0..=1.
fn hatch_tol(q: &FigureQuery) -> Result<f64, Invalid> {
    let Some(s) = q.hatch_tol.as_deref() else {
        return Ok(HATCH_TOL);
    };
    s.trim()
        .parse::<f64>()
        .ok()
        .filter(|t| (0.0..=1.0).contains(t))
        .ok_or_else(|| {
            Invalid::one(
                "?hatch_tol",
                format!("expected an activation range from 0 to 1, found {s:?}"),
            )
        })
}

/// Per direction, whether `muscle`'s alpha = 1 range (upper - lower) exceeds
/// `tol`; `None` when the job has no alpha = 1 bounds of it.
fn not_unique(r: &StoredResult, muscle: &str, tol: f64) -> Result<Option<Vec<bool>>, RenderError> {
    let alphas = floats(&r.meta["alphas"]);
    let Some(k) = alphas.iter().position(|a| (a - 1.0).abs() < 1e-9) else {
        return Ok(None);
    };
    if !strings(&r.meta["muscles"]).iter().any(|m| m == muscle) {
        return Ok(None);
    }
    let nd = direction_count(r);
    let at_one = |bound: Bound| {
        let muscle = muscle.to_string();
        r.range(&Field::Bound { bound, muscle }, k * nd..(k + 1) * nd)
    };
    let (lower, upper) = (at_one(Bound::Lower)?, at_one(Bound::Upper)?);
    Ok(Some(
        lower.iter().zip(&upper).map(|(l, u)| u - l > tol).collect(),
    ))
}

/// One direction's (`?direction`) exact bound curves of `?muscle` over alpha.
fn bound_curves(
    ctx: &FigureContext,
    r: &StoredResult,
    q: &FigureQuery,
    size: (u32, u32),
) -> Result<String, RenderError> {
    let muscles = strings(&r.meta["muscles"]);
    let m = pick_muscle(q, &muscles)?;
    let name = &muscles[m];
    let (Some(lower), Some(upper)) = (
        curves(r, Bound::Lower, name)?,
        curves(r, Bound::Upper, name)?,
    ) else {
        return Err(Invalid::one(
            "figure",
            "figure bound_curves needs a vectormap job submitted with \"alphas\": \"exact\"",
        )
        .into());
    };
    let directions = r.array(&Field::Directions)?;
    let n = directions.len() / 3;
    let k = match q.direction.as_deref() {
        None => 0,
        Some(s) => s
            .trim()
            .parse::<usize>()
            .ok()
            .filter(|&k| k < n)
            .ok_or_else(|| {
                Invalid::one(
                    "?direction",
                    format!(
                        "expected a direction index from 0 to {}, found {s:?}",
                        n.saturating_sub(1)
                    ),
                )
            })?,
    };
    let finite = |c: &[(f64, f64)]| -> Vec<(f64, f64)> {
        c.iter()
            .copied()
            .filter(|(a, v)| a.is_finite() && v.is_finite())
            .collect()
    };
    let curves = BoundCurves {
        lower: lower.get(k).map(|c| finite(c)).unwrap_or_default(),
        upper: upper.get(k).map(|c| finite(c)).unwrap_or_default(),
        alpha_min: r.meta["alpha_min"].as_f64().unwrap_or(0.5),
    };
    let d: Vec<String> = directions[3 * k..3 * k + 3]
        .iter()
        .map(|x| format!("{x:.3}"))
        .collect();
    let title = format!(
        "Exact activation bounds of {name} over α, direction ({})",
        d.join(", ")
    );
    Ok(draw_curves(&ctx.heading(title, None), &curves, size))
}
