//! A fast solver with the reference as a safety net: `Fallback<P>` tries the primary
//! solver and, when it cannot certify a result (`Err`), solves the same LP with
//! clarabel, counting how often that happened for the result's provenance.

use serde_json::json;

use super::clarabel::Clarabel;
use super::{AtBounds, BoxLp, LpError, LpSolver, LpStatus};

/// Primary solver `P` with a clarabel fallback.
pub struct Fallback<P: LpSolver> {
    primary: P,
    reference: Clarabel,
    solves: u64,
    fallbacks: u64,
    last_error: Option<LpError>,
    /// Whether clarabel solved the last LP (the primary's `at_bounds` is then stale).
    last_fell_back: bool,
}

impl<P: LpSolver> Fallback<P> {
    pub fn new(primary: P) -> Self {
        Fallback {
            primary,
            reference: Clarabel::new(),
            solves: 0,
            fallbacks: 0,
            last_error: None,
            last_fell_back: false,
        }
    }

    /// LPs solved through this wrapper.
    pub fn solves(&self) -> u64 {
        self.solves
    }

    /// LPs the primary could not certify and clarabel solved instead.
    pub fn fallbacks(&self) -> u64 {
        self.fallbacks
    }

    /// The primary's most recent error, if any.
    pub fn last_error(&self) -> Option<&LpError> {
        self.last_error.as_ref()
    }

    pub fn primary(&self) -> &P {
        &self.primary
    }

    pub fn primary_mut(&mut self) -> &mut P {
        &mut self.primary
    }

    pub fn reset_counts(&mut self) {
        self.solves = 0;
        self.fallbacks = 0;
        self.last_error = None;
    }
}

impl<P: LpSolver> Fallback<P> {
    /// Counts the primary's `result` and hands uncertified LPs to clarabel.
    fn settle(
        &mut self,
        result: Result<LpStatus, LpError>,
        slot: usize,
        lp: &BoxLp<'_>,
        x: &mut [f64],
    ) -> Result<LpStatus, LpError> {
        self.solves += 1;
        self.last_fell_back = matches!(result, Err(LpError::NotConverged(_)));
        match result {
            Ok(status) => Ok(status),
            Err(e @ LpError::Dimensions(_)) => Err(e),
            Err(e) => {
                self.fallbacks += 1;
                self.last_error = Some(e);
                self.reference.solve(slot, lp, x)
            }
        }
    }
}

impl<P: LpSolver> LpSolver for Fallback<P> {
    fn solve(&mut self, slot: usize, lp: &BoxLp<'_>, x: &mut [f64]) -> Result<LpStatus, LpError> {
        let result = self.primary.solve(slot, lp, x);
        self.settle(result, slot, lp, x)
    }

    fn resolve_b(
        &mut self,
        slot: usize,
        seeds: &[usize],
        sibling: Option<usize>,
        lp: &BoxLp<'_>,
        x: &mut [f64],
    ) -> Result<LpStatus, LpError> {
        let result = self.primary.resolve_b(slot, seeds, sibling, lp, x);
        self.settle(result, slot, lp, x)
    }

    fn vertex(&self) -> bool {
        !self.last_fell_back && self.primary.vertex()
    }

    fn duals(&self, slot: usize, cost: &[f64], y: &mut [f64]) -> bool {
        !self.last_fell_back && self.primary.duals(slot, cost, y)
    }

    fn at_bounds(&self) -> Option<AtBounds> {
        if self.last_fell_back {
            None
        } else {
            self.primary.at_bounds()
        }
    }

    fn describe(&self) -> serde_json::Value {
        json!({
            "name": "fallback",
            "primary": self.primary.describe(),
            "fallback": self.reference.describe(),
            "solves": self.solves,
            "fallbacks": self.fallbacks,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::DMatrix;

    /// A primary that always fails, yet reports bounds as a simplex would from
    /// an earlier LP.
    struct Broken;
    impl LpSolver for Broken {
        fn solve(&mut self, _: usize, _: &BoxLp<'_>, _: &mut [f64]) -> Result<LpStatus, LpError> {
            Err(LpError::NotConverged("broken".into()))
        }
        fn at_bounds(&self) -> Option<AtBounds> {
            Some(AtBounds { lower: 1, upper: 0 })
        }
        fn describe(&self) -> serde_json::Value {
            json!({"name": "broken"})
        }
    }

    /// Uncertified LPs go to clarabel, counted; the primary's `at_bounds` is
    /// passed on only for the LPs it solved.
    #[test]
    fn falls_back_and_counts() {
        let a = DMatrix::from_row_slice(1, 2, &[1.0, 2.0]);
        let lp = BoxLp {
            a: &a,
            b: &[2.0],
            cost: &[-1.0, -1.0],
            lower: &[0.0; 2],
            upper: &[1.0; 2],
        };
        let mut x = [0.0; 2];
        let mut f = Fallback::new(Broken);
        let st = f.solve(0, &lp, &mut x).unwrap();
        assert!(matches!(st, LpStatus::Optimal { objective } if (objective + 1.5).abs() < 1e-8));
        assert_eq!((f.solves(), f.fallbacks()), (1, 1));
        assert_eq!(f.describe()["fallbacks"], 1);
        assert_eq!(f.at_bounds(), None);
        let mut f = Fallback::new(crate::lp::simplex::Simplex::new());
        f.solve(0, &lp, &mut x).unwrap();
        assert_eq!((f.solves(), f.fallbacks()), (1, 0));
        // x = (1, 0.5): x0 at its upper bound.
        assert_eq!(f.at_bounds(), Some(AtBounds { lower: 0, upper: 1 }));
    }
}
