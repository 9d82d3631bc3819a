//! The `?muscles=` / `?alphas=` narrowing of a result: which muscles' and
//! alphas' series a read serves.

use crate::model::fields::{FieldError, Invalid};

/// The `?muscles=` / `?alphas=` narrowing of a result.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Narrowing {
    pub muscles: Option<Vec<String>>,
    pub alphas: Option<Vec<f64>>,
}

impl Narrowing {
    /// Parses the query values (`sol,vl` and `0.9,1`). A value named twice is
    /// refused: a repeat would serve the same series again, so a short query
    /// could multiply a result's size by the number of repeats.
    pub fn parse(muscles: Option<&str>, alphas: Option<&str>) -> Result<Self, Invalid> {
        let split = |s: &str| -> Vec<String> {
            s.split(',')
                .map(str::trim)
                .filter(|t| !t.is_empty())
                .map(String::from)
                .collect()
        };
        let alphas = match alphas {
            None => None,
            Some(s) => Some(
                split(s)
                    .iter()
                    .map(|t| t.parse::<f64>().ok().filter(|a| a.is_finite()))
                    .collect::<Option<Vec<f64>>>()
                    .ok_or_else(|| {
                        Invalid::one(
                            "?alphas",
                            format!("expected comma-separated numbers, found {s:?}"),
                        )
                    })?,
            ),
        };
        let muscles = muscles.map(split);
        if let Some(m) = &muscles
            && let Some((i, _)) = (m.iter().enumerate()).find(|(i, a)| m[..*i].contains(a))
        {
            return Err(Invalid::one(
                "?muscles",
                format!("muscle {:?} is named more than once", m[i]),
            ));
        }
        if let Some(a) = &alphas
            && let Some((i, _)) =
                (a.iter().enumerate()).find(|(i, x)| a[..*i].iter().any(|y| (*x - y).abs() < 1e-9))
        {
            return Err(Invalid::one(
                "?alphas",
                format!("alpha {} is named more than once", a[i]),
            ));
        }
        Ok(Narrowing { muscles, alphas })
    }

    /// Indices of the selected muscles among `available` (all when not narrowed).
    pub(crate) fn muscle_indices(&self, available: &[String]) -> Result<Vec<usize>, Invalid> {
        let Some(want) = &self.muscles else {
            return Ok((0..available.len()).collect());
        };
        let mut errors = vec![];
        let idx = want
            .iter()
            .filter_map(|m| {
                let i = available.iter().position(|a| a == m);
                if i.is_none() {
                    errors.push(FieldError::new(
                        "?muscles",
                        format!(
                            "no bounds for muscle {m:?} in this result; it has {}",
                            available.join(",")
                        ),
                    ));
                }
                i
            })
            .collect();
        if errors.is_empty() {
            Ok(idx)
        } else {
            Err(Invalid(errors))
        }
    }

    /// Indices of the selected alphas among `available` (matched to 1e-9).
    pub(crate) fn alpha_indices(&self, available: &[f64]) -> Result<Vec<usize>, Invalid> {
        let Some(want) = &self.alphas else {
            return Ok((0..available.len()).collect());
        };
        want.iter()
            .map(|a| {
                available
                    .iter()
                    .position(|b| (a - b).abs() < 1e-9)
                    .ok_or_else(|| {
                        Invalid::one(
                            "?alphas",
                            format!("alpha {a} is not in this result; it has {available:?}"),
                        )
                    })
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn refused(muscles: Option<&str>, alphas: Option<&str>) -> String {
        let e = Narrowing::parse(muscles, alphas).expect_err("a repeat is refused");
        assert_eq!(e.0.len(), 1);
        e.0[0].path.clone()
    }

    #[test]
    fn repeated_values_are_refused_naming_the_parameter() {
        assert_eq!(refused(Some("sol,vl,sol"), None), "?muscles");
        assert_eq!(refused(None, Some("0.9,1,0.9")), "?alphas");
        // Equal within the 1e-9 the alphas are matched to.
        assert_eq!(refused(None, Some("0.9,0.9000000000001")), "?alphas");
        let n = Narrowing::parse(Some("sol, vl"), Some("0.9,1")).unwrap();
        assert_eq!(n.muscles.unwrap(), ["sol", "vl"]);
        assert_eq!(n.alphas.unwrap(), [0.9, 1.0]);
    }
}
