//! The `vectormap_stats` result: its JSON, written member by member as the
//! stored frames are decoded (`?muscles=` and `?alphas=` narrow the bound
//! statistics), and its schema.

use std::io::Write;

use utoipa::ToSchema;

use crate::jobs::kinds::sweep::doc::model_bound;
use crate::jobs::kinds::sweep::result::{direction_count, per_alpha};
use crate::result::codec::StoredResult;
use crate::result::error::RenderError;
use crate::result::json::{JsonObject, directions, floats, numbers, provenance, statuses, strings};
use crate::result::layout::{Bound, Field, Stat};
use crate::result::narrowing::Narrowing;

pub fn write_json(r: &StoredResult, n: &Narrowing, w: &mut dyn Write) -> Result<(), RenderError> {
    let muscles = strings(&r.meta["shared_muscles"]);
    let alphas = floats(&r.meta["alphas"]);
    let mi = n.muscle_indices(&muscles)?;
    let ai = n.alpha_indices(&alphas)?;
    let models = strings(&r.meta["models"]);
    let nd = direction_count(r);
    let mut o = JsonObject::new(w)?;
    o.field("models", &models)?;
    directions(o.key("directions")?, r)?;
    numbers(o.key("lat_deg")?, r, &Field::LatDeg)?;
    numbers(o.key("lon_deg")?, r, &Field::LonDeg)?;
    for s in Stat::BOTH {
        let field = Field::StatMaxForce(s);
        numbers(o.key(&field.key())?, r, &field)?;
    }
    let w = o.key("per_model")?;
    w.write_all(b"[")?;
    for (i, model) in models.iter().enumerate() {
        if i > 0 {
            w.write_all(b",")?;
        }
        let mut m = JsonObject::new(&mut *w)?;
        m.field("model", model)?;
        numbers(m.key("max_force")?, r, &Field::ModelMaxForce(i))?;
        statuses(m.key("status")?, r, &Field::ModelStatus(i), 0..nd)?;
        m.finish()?;
    }
    w.write_all(b"]")?;
    // Every muscle with bound statistics, even when `?muscles=` narrows `bounds`,
    // so a client can offer them without downloading any bounds.
    o.field("shared_muscles", &muscles)?;
    o.field("alphas", &ai.iter().map(|&i| alphas[i]).collect::<Vec<_>>())?;
    let mut bounds = JsonObject::new(o.key("bounds")?)?;
    for &m in &mi {
        let mut b = JsonObject::new(bounds.key(&muscles[m])?)?;
        for bound in Bound::BOTH {
            for stat in Stat::BOTH {
                let field = Field::StatBound(stat, bound);
                let base = m * alphas.len();
                per_alpha(b.key(&field.key())?, r, &field, &ai, base, nd)?;
            }
        }
        b.finish()?;
    }
    bounds.finish()?;
    // Each individual's bounds, narrowed alike (none in results stored without them).
    if r.has(&model_bound(0, Bound::Lower)) {
        let mut each = JsonObject::new(o.key("model_bounds")?)?;
        for &m in &mi {
            let mut b = JsonObject::new(each.key(&muscles[m])?)?;
            for bound in Bound::BOTH {
                let w = b.key(bound.name())?;
                w.write_all(b"[")?;
                for i in 0..models.len() {
                    if i > 0 {
                        w.write_all(b",")?;
                    }
                    per_alpha(
                        &mut *w,
                        r,
                        &model_bound(i, bound),
                        &ai,
                        m * alphas.len(),
                        nd,
                    )?;
                }
                w.write_all(b"]")?;
            }
            b.finish()?;
        }
        each.finish()?;
    }
    o.field("provenance", &provenance(r))?;
    o.finish()?;
    Ok(())
}

/// A `vectormap_stats` result. Shapes: n directions, k models, a alphas and
/// the shared muscles' bounds; `?alphas=` narrows a, `?muscles=` narrows
/// `bounds` (an empty `?muscles=` leaves them out).
#[derive(ToSchema)]
#[serde(deny_unknown_fields)]
pub struct VectormapStatsResult {
    /// Model ids, each once, (k).
    pub models: Vec<String>,
    /// Unit directions d, (n, 3).
    #[schema(value_type = Vec<crate::jobs::kinds::fields::Vec3>)]
    pub directions: Vec<[f64; 3]>,
    /// Latitude of each direction, degrees, (n).
    pub lat_deg: Vec<f64>,
    /// Longitude of each direction, degrees, (n).
    pub lon_deg: Vec<f64>,
    /// Mean over the models of c(d), N, (n).
    pub mean_max_force: Vec<Option<f64>>,
    /// Sample standard deviation (n - 1) over the models of c(d), N, (n).
    pub sd_max_force: Vec<Option<f64>>,
    /// Each model's c(d) and statuses, (k).
    pub per_model: Vec<ModelMaxForce>,
    /// Muscles every model has (by name), whose bound statistics are computed;
    /// all of them even when `?muscles=` narrows `bounds`.
    pub shared_muscles: Vec<String>,
    /// The alphas of `bounds`, ascending, (a); empty: max force only.
    pub alphas: Vec<f64>,
    /// Per shared muscle, mean and SD over the models of its bounds.
    pub bounds: std::collections::BTreeMap<String, StatBounds>,
    /// Per shared muscle (narrowed as `bounds`), each model's bounds, the
    /// values the means and SDs are taken over; absent from results stored
    /// before they were kept.
    pub model_bounds: Option<std::collections::BTreeMap<String, ModelBounds>>,
    pub provenance: crate::jobs::kinds::results::Provenance,
}

/// One model's maximum force per direction.
#[derive(ToSchema)]
#[serde(deny_unknown_fields)]
pub struct ModelMaxForce {
    /// Model id.
    pub model: String,
    /// c(d), N, (n).
    pub max_force: Vec<Option<f64>>,
    /// Each direction's status, (n).
    pub status: Vec<crate::feasibility::vectormap::DirectionStatus>,
}

/// Each model's bounds of one muscle, each (k, a, n); null where a model has
/// no bound there.
#[derive(ToSchema)]
#[serde(deny_unknown_fields)]
pub struct ModelBounds {
    pub lower: Vec<Vec<Vec<Option<f64>>>>,
    pub upper: Vec<Vec<Vec<Option<f64>>>>,
}

/// Mean and SD over the models of one muscle's bounds, each (a, n); null where
/// a model has no bound there.
#[derive(ToSchema)]
#[serde(deny_unknown_fields)]
pub struct StatBounds {
    pub mean_lower: Vec<Vec<Option<f64>>>,
    pub sd_lower: Vec<Vec<Option<f64>>>,
    pub mean_upper: Vec<Vec<Option<f64>>>,
    pub sd_upper: Vec<Vec<Option<f64>>>,
}
