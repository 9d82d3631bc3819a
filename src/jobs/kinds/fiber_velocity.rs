//! The `fiber_velocity` kind: normalised fibre velocities of a model's muscles
//! along a motion, their exceedances of a threshold and, optionally, a Monte
//! Carlo over moment arms and fibre lengths.

use std::io::Write;

use super::fields::label_fit_errors;
use super::prelude::*;
use crate::model::{LimbModel, Motion};
use crate::result::json::write_whole;
use crate::velocity::{
    ConvergenceQuantity, DEFAULT_ITERATIONS, DEFAULT_MOMENT_ARM_SPREAD, DEFAULT_THRESHOLD,
    MonteCarloParams, VelocityError, VelocityParams,
};

mod chunks;
mod request;
mod result;

pub use request::{MonteCarloRequest, Request};
pub use result::FiberVelocityResult;

pub(crate) struct Kind;

/// The engine's parameters of a checked request, defaults filled in.
pub fn velocity_params(req: &Request) -> VelocityParams {
    VelocityParams {
        monte_carlo: req.monte_carlo.as_ref().map(|m| MonteCarloParams {
            iterations: m.iterations.unwrap_or(DEFAULT_ITERATIONS),
            moment_arm_spread: m.moment_arm_spread.unwrap_or(DEFAULT_MOMENT_ARM_SPREAD),
            fiber_length_spread: m.fiber_length_spread.unwrap_or(0.0),
            seed: m.seed.unwrap_or(0),
        }),
        threshold: req.threshold.unwrap_or(DEFAULT_THRESHOLD),
        convergence_muscle: req.convergence_muscle.clone(),
        convergence_quantity: req.convergence_quantity.unwrap_or_default(),
    }
}

#[derive(Debug)]
struct FiberVelocity {
    model: LimbModel,
    motion: Motion,
    params: VelocityParams,
}

impl Definition for Kind {
    const NAME: &'static str = "fiber_velocity";
    const SUMMARY: &'static str = "Normalised muscle fibre velocities along a motion, their threshold exceedances and a Monte Carlo";
    type Request = Request;
    type Result = FiberVelocityResult;
}

#[async_trait::async_trait]
impl JobKind for Kind {
    fn example(&self, model: &str, motion: &str) -> Value {
        json!({"model": model, "motion": motion, "threshold": 5,
               "monte_carlo": {"iterations": 1000, "moment_arm_spread": 0.25}})
    }

    fn defaults(&self) -> Value {
        json!({
            "threshold": DEFAULT_THRESHOLD,
            "convergence_quantity": ConvergenceQuantity::default(),
            "monte_carlo": null,
        })
    }

    /// Narrowed by `?muscles=` to those muscles' series.
    fn write_json(
        &self,
        r: &StoredResult,
        n: &Narrowing,
        w: &mut dyn Write,
    ) -> Result<(), RenderError> {
        write_whole(Kind::NAME, r, n, Some(result::narrow), w)
    }

    fn table(&self) -> Option<TableForm> {
        Some(result::table)
    }

    fn figures(&self) -> &'static [Figure] {
        &result::FIGURES
    }

    fn caption(&self, params: &Value) -> Vec<String> {
        result::caption(params)
    }

    /// Its Monte Carlo, in chunks of iterations (`chunks.rs` next to this file).
    fn chunked(&self) -> bool {
        true
    }

    async fn prepare(
        &self,
        body: &Map<String, Value>,
        inputs: &dyn Inputs,
    ) -> Result<(Value, Box<dyn Job>), Invalid> {
        let req: Request = read_request(body)?;
        let params = velocity_params(&req);
        let model = load_model(&req.model, "/model", inputs).await?;
        let motion = load_motion(&req.motion, "/motion", inputs).await?;
        // Fit check now, so a mismatch is a 422 and not a failed job: the nominal
        // analysis (and a one-iteration Monte Carlo) is microseconds.
        let mut probe = params.clone();
        if let Some(mc) = &mut probe.monte_carlo {
            mc.iterations = 1;
        }
        match crate::velocity::analyse(&model, &motion, &probe, &Control::new()) {
            Ok(_) => {}
            Err(VelocityError::Invalid(e)) => return Err(label_fit_errors(e)),
            Err(VelocityError::Cancelled(_)) => unreachable!("never cancelled"),
        }
        let canonical = Request {
            model: req.model,
            motion: req.motion,
            monte_carlo: params.monte_carlo.as_ref().map(|m| MonteCarloRequest {
                iterations: Some(m.iterations),
                moment_arm_spread: Some(m.moment_arm_spread),
                fiber_length_spread: Some(m.fiber_length_spread),
                seed: Some(m.seed),
            }),
            threshold: Some(params.threshold),
            convergence_muscle: params.convergence_muscle.clone(),
            convergence_quantity: Some(params.convergence_quantity),
        };
        let job = FiberVelocity {
            model,
            motion,
            params,
        };
        Ok((json!(canonical), Box::new(job)))
    }
}

impl Job for FiberVelocity {
    fn kind(&self) -> &'static str {
        Kind::NAME
    }

    fn size(&self) -> JobSize {
        let iterations = self.params.monte_carlo.as_ref().map_or(0, |m| m.iterations);
        JobSize {
            iterations: (iterations, "/monte_carlo/iterations"),
            ..JobSize::default()
        }
    }

    /// The engine sets its own total (its Monte Carlo iterations).
    fn total_work(&self) -> u64 {
        0
    }

    fn run(&self, control: &Control) -> Result<ResultDoc, RunError> {
        let result = crate::velocity::analyse(&self.model, &self.motion, &self.params, control)
            .map_err(failed)?;
        let json = result
            .to_json(None)
            .map_err(|e| RunError::Failed(e.to_string()))?;
        Ok(ResultDoc::whole(json, Value::Null))
    }

    fn split(&self) -> Option<&dyn Split> {
        self.params
            .monte_carlo
            .is_some()
            .then_some(self as &dyn Split)
    }
}

fn failed(e: VelocityError) -> RunError {
    match e {
        VelocityError::Cancelled(c) => RunError::Cancelled(c),
        VelocityError::Invalid(i) => RunError::Failed(i.to_string()),
    }
}
