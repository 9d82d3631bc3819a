//! What the service counts for `/metrics` (docs/operations.md, "Metrics"): the
//! names, the process's recorder (the `metrics` facade with the Prometheus
//! exporter, rendered on the service's own routes), and what the HTTP layer and
//! the runner record. Figures read from the database at each scrape (jobs,
//! queue, workers) are written by `api::metrics`.

use std::sync::OnceLock;
use std::time::Duration;

use metrics_exporter_prometheus::{Matcher, PrometheusBuilder, PrometheusHandle};

/// Requests answered, by method, matched route and status.
pub const HTTP_REQUESTS: &str = "musclefeas_http_requests_total";
/// Time to the response head, by method and matched route.
pub const HTTP_DURATION: &str = "musclefeas_http_request_duration_seconds";
/// Pieces of work (whole jobs and chunks) computed by this process, by kind.
pub const PIECES: &str = "musclefeas_pieces_computed_total";
/// Units of progress computed by this process, by kind (directions, Monte
/// Carlo iterations, sampler steps, frames: `Job::total_work`).
pub const WORK_UNITS: &str = "musclefeas_work_units_total";
/// LP solves computed by this process, by kind (sweeps: 1 + 2 x alphas x
/// muscles per direction and model; bounds implied at the optimum count too).
pub const LPS: &str = "musclefeas_lps_total";
/// Samples computed by this process, by kind (activation samples, Monte Carlo
/// iterations).
pub const SAMPLES: &str = "musclefeas_samples_total";

/// Latency buckets (seconds): from a status read (~1 ms) to a large result's
/// head or a request that waited for the database (5 s and more).
const LATENCY_BUCKETS: [f64; 12] = [
    0.001, 0.0025, 0.005, 0.01, 0.025, 0.05, 0.1, 0.25, 0.5, 1.0, 2.5, 5.0,
];

/// How often histograms are folded into their buckets between scrapes.
const UPKEEP_EVERY: Duration = Duration::from_secs(5);

/// What one unit of a job's progress is worth, for the throughput counters.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct PerUnit {
    pub lps: f64,
    pub samples: f64,
}

/// The process's recorder, installed on first use (inside the runtime: its
/// upkeep runs as a task). A process that already has another global recorder
/// (none here) still renders this one, empty of the facade's metrics.
pub fn handle() -> &'static PrometheusHandle {
    static HANDLE: OnceLock<PrometheusHandle> = OnceLock::new();
    HANDLE.get_or_init(|| {
        let recorder = PrometheusBuilder::new()
            .set_buckets_for_metric(Matcher::Full(HTTP_DURATION.into()), &LATENCY_BUCKETS)
            .expect("the buckets are not empty")
            .build_recorder();
        let handle = recorder.handle();
        if metrics::set_global_recorder(recorder).is_err() {
            tracing::warn!("a metrics recorder was installed already; /metrics shows only the database's figures");
        }
        describe();
        let upkeep = handle.clone();
        tokio::spawn(async move {
            loop {
                tokio::time::sleep(UPKEEP_EVERY).await;
                upkeep.run_upkeep();
            }
        });
        handle
    })
}

/// The `# HELP` lines of the facade's metrics.
fn describe() {
    metrics::describe_counter!(
        HTTP_REQUESTS,
        "Requests answered, by method, matched route and status."
    );
    metrics::describe_histogram!(
        HTTP_DURATION,
        metrics::Unit::Seconds,
        "Time to the response head, by method and matched route."
    );
    metrics::describe_counter!(
        PIECES,
        "Whole jobs and chunks computed by this process, by kind."
    );
    metrics::describe_counter!(
        WORK_UNITS,
        "Units of job progress computed by this process, by kind."
    );
    metrics::describe_counter!(LPS, "LP solves computed by this process, by kind.");
    metrics::describe_counter!(SAMPLES, "Samples computed by this process, by kind.");
}

/// One answered request: `route` is the matched path (`/v1/jobs/{id}`), never
/// the raw URL, so the label set stays bounded.
pub fn request(method: &str, route: &str, status: u16, latency: Duration) {
    let (method, route) = (method.to_string(), route.to_string());
    metrics::counter!(HTTP_REQUESTS, "method" => method.clone(), "route" => route.clone(), "status" => status.to_string())
        .increment(1);
    metrics::histogram!(HTTP_DURATION, "method" => method, "route" => route)
        .record(latency.as_secs_f64());
}

/// A piece of work of `kind` computed, `units` of progress worth `per` each.
pub fn computed(kind: &'static str, units: u64, per: PerUnit) {
    metrics::counter!(PIECES, "kind" => kind).increment(1);
    metrics::counter!(WORK_UNITS, "kind" => kind).increment(units);
    let scaled = |per: f64| (units as f64 * per).round() as u64;
    if per.lps > 0.0 {
        metrics::counter!(LPS, "kind" => kind).increment(scaled(per.lps));
    }
    if per.samples > 0.0 {
        metrics::counter!(SAMPLES, "kind" => kind).increment(scaled(per.samples));
    }
}
