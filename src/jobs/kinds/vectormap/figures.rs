//! The `vectormap` figures: sphere maps of c(d), of one muscle's activation
//! at maximal force and of the widest alpha = 1 range, each muscle's bounds at
//! the job's alphas, and one direction's exact bound curves over alpha.

use super::result::curves;
use crate::figures::bound_curves as draw_curves;
use crate::figures::colour::Scale;
use crate::figures::curves::BoundCurves;
use crate::jobs::kinds::figure::{Figure, FigureContext, FigureQuery};
use crate::jobs::kinds::sweep::figures::{
    MAP_SIZE, bounds, bounds_size, force_map, pick_muscle, single_map,
};
use crate::jobs::kinds::sweep::result::Sweeps;
use crate::model::fields::Invalid;
use crate::result::codec::StoredResult;
use crate::result::error::RenderError;
use crate::result::json::strings;
use crate::result::layout::{Bound, Field};

pub static FIGURES: [Figure; 5] = [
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
            single_map(
                ctx,
                r,
                q,
                size,
                "Widest activation range at maximal force",
                v,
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

/// `?muscle`'s activation in the pattern found at maximal force.
fn activation_at_max(
    ctx: &FigureContext,
    r: &StoredResult,
    q: &FigureQuery,
    size: (u32, u32),
) -> Result<String, RenderError> {
    let muscles = strings(&r.meta["activation_muscles"]);
    let m = pick_muscle(q, &muscles)?;
    let v = r.array(&Field::Activation {
        muscle: muscles[m].clone(),
    })?;
    single_map(
        ctx,
        r,
        q,
        size,
        &format!("Activation of {} at maximal force", muscles[m]),
        v,
        Scale::activation("activation"),
    )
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
