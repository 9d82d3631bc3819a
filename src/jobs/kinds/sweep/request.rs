//! Request pieces the sweep kinds share: listed alphas and the job's size in
//! LPs.

use serde::{Deserialize, Serialize};
use utoipa::openapi::RefOr;
use utoipa::openapi::schema::{ArrayBuilder, ObjectBuilder, Schema, Type};
use utoipa::{PartialSchema, ToSchema};

use crate::model::fields::Invalid;

/// Most alphas in one request.
pub(crate) const MAX_ALPHAS: usize = 101;
/// Most LPs one job may need (directions x (1 + 2 x alphas x muscles)); 100,000
/// directions with all 31 cat muscles at 6 alphas is 37.3 million.
pub(crate) const MAX_LPS_PER_JOB: u64 = 50_000_000;

/// Listed alphas: fractions of the maximal force, each in (0, 1], at most
/// `MAX_ALPHAS` (repeats and order do not matter: [`AlphaList::sorted`]).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(transparent)]
pub struct AlphaList(pub Vec<f64>);

impl AlphaList {
    /// The alphas ascending without repeats.
    pub fn sorted(&self) -> Vec<f64> {
        let mut alphas = self.0.clone();
        alphas.sort_by(f64::total_cmp);
        alphas.dedup();
        alphas
    }
}

impl PartialSchema for AlphaList {
    fn schema() -> RefOr<Schema> {
        let item = ObjectBuilder::new()
            .schema_type(Type::Number)
            .exclusive_minimum(Some(0.0))
            .maximum(Some(1.0));
        ArrayBuilder::new()
            .items(item)
            .max_items(Some(MAX_ALPHAS))
            .description(Some(
                "Fractions alpha of the maximal force, each in (0, 1], at most 101",
            ))
            .into()
    }
}

impl ToSchema for AlphaList {}

/// The LPs of a sweep within `MAX_LPS_PER_JOB`.
pub(crate) fn check_size(
    dirs: usize,
    alphas: usize,
    muscles: usize,
    models: usize,
) -> Result<(), Invalid> {
    let lps = (dirs as u64) * (1 + 2 * alphas as u64 * muscles as u64) * models as u64;
    if lps > MAX_LPS_PER_JOB {
        return Err(Invalid::one(
            "/directions",
            format!(
                "job too large: {lps} LPs (directions x (1 + 2 x alphas x muscles) x models); the limit is {MAX_LPS_PER_JOB}"
            ),
        ));
    }
    Ok(())
}
