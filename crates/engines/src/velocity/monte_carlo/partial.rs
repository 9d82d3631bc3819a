//! A [`Partial`] as named f64 columns, to store between the chunks of a split run
//! and its merge. Counts are integers below 2^53 and stored as they are; the
//! 2^-48 fixed-point sums (i128) as four 32-bit limbs each, so every value comes
//! back with its exact bits.

use super::{Acc, Partial, Plan, plan_of};
use crate::velocity::{Kinematics, McConfig};

/// i128 as 4 limbs, least significant first (each exactly representable in f64).
fn limbs(x: &[i128]) -> Vec<f64> {
    x.iter()
        .flat_map(|&v| (0..4).map(move |i| ((v as u128 >> (32 * i)) as u32) as f64))
        .collect()
}

fn from_limbs(x: &[f64]) -> Vec<i128> {
    x.chunks_exact(4)
        .map(|l| {
            l.iter()
                .enumerate()
                .fold(0u128, |v, (i, &w)| v | ((w as u32 as u128) << (32 * i))) as i128
        })
        .collect()
}

fn counts<T: Copy + Into<f64>>(x: &[T]) -> Vec<f64> {
    x.iter().map(|&c| c.into()).collect()
}

impl Partial {
    /// The names of [`Partial::columns`], in order.
    pub const COLUMNS: [&'static str; 17] = [
        "min",
        "max",
        "hist",
        "wsum",
        "pl_hist",
        "ps_hist",
        "pl_min",
        "pl_max",
        "ps_min",
        "ps_max",
        "pl_sum",
        "ps_sum",
        "exceed",
        "exceed_l",
        "exceed_s",
        "conv_block",
        "conv_sum",
    ];

    /// The accumulator's fields as (name, values).
    pub fn columns(&self) -> Vec<(&'static str, Vec<f64>)> {
        let a = &self.0;
        let u64s = |x: &[u64]| x.iter().map(|&c| c as f64).collect::<Vec<_>>();
        let (blocks, block_sums): (Vec<f64>, Vec<i128>) =
            a.conv_blocks.iter().map(|&(b, s)| (b as f64, s)).unzip();
        let values = [
            a.min.clone(),
            a.max.clone(),
            counts(&a.hist),
            limbs(&a.wsum),
            u64s(&a.pl_hist),
            u64s(&a.ps_hist),
            a.pl_min.clone(),
            a.pl_max.clone(),
            a.ps_min.clone(),
            a.ps_max.clone(),
            limbs(&a.pl_sum),
            limbs(&a.ps_sum),
            u64s(&a.exceed),
            u64s(&a.exceed_l),
            u64s(&a.exceed_s),
            blocks,
            limbs(&block_sums),
        ];
        Self::COLUMNS.into_iter().zip(values).collect()
    }

    /// The partial from its columns (`column(name)`), checked against the sizes
    /// of `cfg` on `kin`; the error names the first column that does not fit.
    pub fn from_columns(
        kin: &Kinematics,
        cfg: &McConfig,
        mut column: impl FnMut(&'static str) -> Option<Vec<f64>>,
    ) -> Result<Partial, String> {
        let plan: Plan = plan_of(kin, cfg);
        let empty = Acc::new(&plan);
        let mut get = |name: &'static str, len: Option<usize>| {
            let v = column(name).ok_or_else(|| format!("no column {name}"))?;
            match len {
                Some(n) if v.len() != n => {
                    Err(format!("column {name} has {} values, not {n}", v.len()))
                }
                _ => Ok(v),
            }
        };
        let as_u64 = |v: Vec<f64>| v.into_iter().map(|c| c as u64).collect::<Vec<_>>();
        let as_u32 = |v: Vec<f64>| v.into_iter().map(|c| c as u32).collect::<Vec<_>>();
        let (cells, n, nnz) = (empty.min.len(), empty.pl_min.len(), empty.wsum.len());
        let blocks = get("conv_block", None)?;
        let sums = from_limbs(&get("conv_sum", Some(4 * blocks.len()))?);
        Ok(Partial(Acc {
            min: get("min", Some(cells))?,
            max: get("max", Some(cells))?,
            hist: as_u32(get("hist", Some(empty.hist.len()))?),
            wsum: from_limbs(&get("wsum", Some(4 * nnz))?),
            pl_hist: as_u64(get("pl_hist", Some(empty.pl_hist.len()))?),
            ps_hist: as_u64(get("ps_hist", Some(empty.ps_hist.len()))?),
            pl_min: get("pl_min", Some(n))?,
            pl_max: get("pl_max", Some(n))?,
            ps_min: get("ps_min", Some(n))?,
            ps_max: get("ps_max", Some(n))?,
            pl_sum: from_limbs(&get("pl_sum", Some(4 * n))?),
            ps_sum: from_limbs(&get("ps_sum", Some(4 * n))?),
            exceed: as_u64(get("exceed", Some(n))?),
            exceed_l: as_u64(get("exceed_l", Some(n))?),
            exceed_s: as_u64(get("exceed_s", Some(n))?),
            conv_blocks: blocks.into_iter().map(|b| b as u64).zip(sums).collect(),
        }))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fixed_point_sums_survive_their_limbs() {
        let x = [
            0i128,
            1,
            -1,
            i128::MAX,
            i128::MIN,
            123_456_789_012_345_678_901_234,
        ];
        assert_eq!(from_limbs(&limbs(&x)), x);
    }
}
