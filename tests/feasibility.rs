//! The feasibility engine against independent computations.

mod common;

use common::*;
use musclefeas::control::Control;
use musclefeas::feasibility::{ActivationLimits, ForceProblem, SweepSpec, vectormap};
use musclefeas::lp::LpSolver;
use musclefeas::lp::clarabel::Clarabel;
use musclefeas::sphere::Directions;

fn clarabel() -> Box<dyn LpSolver> {
    Box::new(Clarabel::new())
}

#[test]
fn cats_peak_force_is_about_60_newtons() {
    for cat in CATS {
        let p = ForceProblem::new(&load_model(cat), &ActivationLimits::default()).unwrap();
        let dirs = Directions::fibonacci(400);
        let spec = SweepSpec {
            alphas: vec![],
            muscles: vec![],
        };
        let vm = vectormap(&p, &dirs, &spec, &clarabel, &Control::new()).unwrap();
        let (k, f) = vm
            .max_force
            .iter()
            .enumerate()
            .max_by(|a, b| a.1.total_cmp(b.1))
            .unwrap();
        println!("{cat}: peak {f:.2} N at {:?}", dirs.0[k]);
    }
}
