//! Tables of results stored whole (their JSON in the stored header, as the
//! polytope, optimum and force Monte Carlo kinds keep them): named columns
//! read from the result's number arrays, null as NaN (an empty CSV cell).

use serde_json::Value;

use crate::model::fields::Invalid;
use crate::result::narrowing::Narrowing;

/// The numbers of a JSON array, null (no number) as NaN; empty when `v` is no array.
pub(crate) fn numbers(v: &Value) -> Vec<f64> {
    v.as_array()
        .map(|a| a.iter().map(|x| x.as_f64().unwrap_or(f64::NAN)).collect())
        .unwrap_or_default()
}

/// Column `c` of an array of rows (`[[x, y, z], ...]`), null as NaN.
pub(crate) fn column_of_rows(v: &Value, c: usize) -> Vec<f64> {
    v.as_array()
        .map(|rows| {
            rows.iter()
                .map(|r| r.get(c).and_then(Value::as_f64).unwrap_or(f64::NAN))
                .collect()
        })
        .unwrap_or_default()
}

/// Columns `names[c]` = column c of the rows `v` (`x, y, z` of vectors).
pub(crate) fn vector_columns(v: &Value, names: &[&str]) -> Vec<(String, Vec<f64>)> {
    (names.iter().enumerate())
        .map(|(c, n)| (n.to_string(), column_of_rows(v, c)))
        .collect()
}

/// Refuses `?muscles=` and `?alphas=` on the table of `kind`, which has neither.
pub(crate) fn not_narrowed(kind: &str, n: &Narrowing) -> Result<(), Invalid> {
    for (key, given) in [
        ("?muscles", n.muscles.is_some()),
        ("?alphas", n.alphas.is_some()),
    ] {
        if given {
            return Err(Invalid::one(
                key,
                format!("the {kind} table has no {} to select", &key[1..]),
            ));
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    #[test]
    fn nulls_become_nan_and_rows_split_into_columns() {
        let n = numbers(&json!([1.5, null, -2]));
        assert_eq!(n[0], 1.5);
        assert!(n[1].is_nan());
        assert_eq!(n[2], -2.0);
        let rows = json!([[1, 2, 3], [4, null, 6]]);
        let cols = vector_columns(&rows, &["x", "y", "z"]);
        assert_eq!(cols[0], ("x".to_string(), vec![1.0, 4.0]));
        assert_eq!(cols[2].1, vec![3.0, 6.0]);
        assert!(cols[1].1[1].is_nan());
    }

    #[test]
    fn narrowing_a_table_without_muscles_names_the_query_field() {
        let n = Narrowing::parse(None, Some("1")).unwrap();
        let e = not_narrowed("polytope", &n).unwrap_err();
        assert_eq!(e.0[0].path, "?alphas");
        assert!(not_narrowed("polytope", &Narrowing::default()).is_ok());
    }
}
