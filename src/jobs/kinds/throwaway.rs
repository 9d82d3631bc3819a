//! A kind that exists only in test builds, to show that a kind is one module
//! and one line in [`super::KINDS`]: `strengths` stores each muscle's
//! strength F_j = max_isometric_force_j x force_scale_j times a request's
//! `scale`, and is served (JSON), tabled (CSV/NPY/NPZ), captioned, drawn and
//! listed by `/v1/kinds` with no edit anywhere else. The test at the end
//! talks to the real router over loopback HTTP.

use std::io::Write;

use super::prelude::*;
use super::request::Validate;
use crate::figures::caption::num;
use crate::figures::svg::{Anchor, Svg};
use crate::model::LimbModel;
use crate::result::json::{JsonObject, numbers, provenance, strings};

pub(crate) struct Kind;

/// Name of the kind and of its arrays' namespace.
const NAME: &str = "strengths";

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
#[schema(as = StrengthsRequest)]
pub struct Request {
    /// Model id.
    pub model: String,
    /// Factor on every strength, in (0, 10] (default 1).
    #[schema(exclusive_minimum = 0, maximum = 10, default = 1.0)]
    pub scale: Option<f64>,
}

/// Each muscle's scaled strength.
#[derive(ToSchema)]
#[serde(deny_unknown_fields)]
#[expect(
    dead_code,
    reason = "the result's schema only: the job writes its JSON"
)]
pub struct StrengthsResult {
    pub muscles: Vec<String>,
    /// N, one per muscle.
    pub force: Vec<f64>,
    pub provenance: super::results::Provenance,
}

impl Validate for Request {
    fn validate(&self, r: &mut Reader) {
        super::fields::check_name(r, &self.model, "/model");
    }
}

#[derive(Debug)]
struct Strengths {
    model: LimbModel,
    scale: f64,
}

impl Definition for Kind {
    const NAME: &'static str = NAME;
    const SUMMARY: &'static str = "Each muscle's strength, scaled (a test-only kind)";
    type Request = Request;
    type Result = StrengthsResult;
}

#[async_trait::async_trait]
impl JobKind for Kind {
    fn example(&self, model: &str, _motion: &str) -> Value {
        json!({"model": model, "scale": 2})
    }

    fn defaults(&self) -> Value {
        json!({"scale": 1.0})
    }

    async fn prepare(
        &self,
        body: &Map<String, Value>,
        inputs: &dyn Inputs,
    ) -> Result<(Value, Box<dyn Job>), Invalid> {
        let req: Request = read_request(body)?;
        let model = load_model(&req.model, "/model", inputs).await?;
        let scale = req.scale.unwrap_or(1.0);
        let canonical = Request {
            model: req.model,
            scale: Some(scale),
        };
        Ok((json!(canonical), Box::new(Strengths { model, scale })))
    }

    fn write_json(
        &self,
        r: &StoredResult,
        _n: &Narrowing,
        w: &mut dyn Write,
    ) -> Result<(), RenderError> {
        let mut o = JsonObject::new(w)?;
        o.field("muscles", &r.meta["muscles"])?;
        numbers(o.key("force")?, r, &Field::own(NAME, "force"))?;
        o.field("provenance", &provenance(r))?;
        Ok(o.finish()?)
    }

    fn table(&self) -> Option<TableForm> {
        Some(|r, _| {
            Ok(Table::from_columns(vec![(
                "force".into(),
                r.array(&Field::own(NAME, "force"))?,
            )]))
        })
    }

    fn figures(&self) -> &'static [Figure] {
        &FIGURES
    }

    fn caption(&self, params: &Value) -> Vec<String> {
        vec![format!("scale {}", num(&params["scale"]))]
    }
}

static FIGURES: [Figure; 1] = [Figure {
    name: "strength_list",
    default_size: |_, _| (600, 400),
    draw: |ctx, r, _, (w, h)| {
        let mut svg = Svg::new(w, h);
        let area = svg.heading(&ctx.heading("Muscle strengths", None));
        let force = r.array(&Field::own(NAME, "force"))?;
        let size = svg.font_size();
        for (i, (m, f)) in strings(&r.meta["muscles"]).iter().zip(force).enumerate() {
            let y = area.y + size * (i + 1) as f64 * 1.4;
            svg.text(area.x, y, size, Anchor::Start, &format!("{m}: {f} N"));
        }
        Ok(svg.finish())
    },
}];

impl Job for Strengths {
    fn kind(&self) -> &'static str {
        NAME
    }

    fn size(&self) -> JobSize {
        JobSize::default()
    }

    fn total_work(&self) -> u64 {
        1
    }

    fn run(&self, control: &Control) -> Result<ResultDoc, RunError> {
        let force: Vec<f64> = self
            .model
            .strengths()
            .iter()
            .map(|f| f * self.scale)
            .collect();
        let mut doc = ResultDoc::new(json!({"muscles": self.model.muscle_names()}));
        doc.push(Field::own(NAME, "force"), vec![force.len()], force);
        control.advance(1);
        Ok(doc)
    }
}

#[cfg(test)]
mod tests {
    use std::sync::Arc;
    use std::time::Duration;

    use serde_json::{Value, json};

    use crate::api::{self, ApiConfig, App, AppState};
    use crate::jobs::runner::{Runner, RunnerConfig, Splitting};
    use crate::jobs::split::ChunkSize;
    use crate::model::LimbModel;

    /// The real router and one worker on a temporary SQLite file, served on a
    /// loopback port: the kind above is submitted, run, served as JSON and
    /// CSV, drawn with its caption and listed, though nothing but its module
    /// and its line in `KINDS` names it.
    #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
    async fn a_kind_in_one_module_is_served_tabled_captioned_drawn_and_listed() {
        let dir = tempfile::tempdir().unwrap();
        let url = format!("sqlite://{}", dir.path().join("t.db").display());
        let store = crate::store::open(&url, 2).await.unwrap();
        let runner = Runner::new(
            store.clone(),
            RunnerConfig {
                threads: 1,
                chunk: ChunkSize::default(),
                splitting: Splitting::Shared,
                lease: Duration::from_secs(10),
                poll: Duration::from_millis(50),
            },
        )
        .unwrap();
        let tasks = runner.start(1);
        let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await.unwrap();
        let addr = listener.local_addr().unwrap();
        let app = api::router(AppState(Arc::new(App {
            store,
            runner: runner.clone(),
            config: ApiConfig {
                max_body_bytes: 1 << 20,
                request_timeout: Duration::from_secs(30),
                max_queued_jobs: 10,
                cors_origins: vec![],
                allowed_hosts: api::HostPolicy::new(&[], addr),
                worker_lease: Duration::from_secs(10),
                max_user_bytes: 0,
            },
            access: Arc::new(api::auth::Access::new(Default::default())),
            submissions: api::submissions::Submissions::new(1),
            reads: api::reads::Reads::new(4),
        })));
        let server = tokio::spawn(async move { axum::serve(listener, app).await });
        let base = format!("http://{addr}");
        let c = reqwest::Client::new();
        let get = |path: String| {
            let c = c.clone();
            let url = format!("{base}{path}");
            async move { c.get(url).send().await.unwrap() }
        };
        let path = concat!(env!("CARGO_MANIFEST_DIR"), "/examples/demo-leg.json");
        let model_bytes = std::fs::read(path).unwrap();
        let model: Value = c
            .post(format!("{base}/v1/models"))
            .header("content-type", "application/json")
            .body(model_bytes.clone())
            .send()
            .await
            .unwrap()
            .json()
            .await
            .unwrap();
        let id = model["id"].as_str().unwrap();
        let job: Value = c
            .post(format!("{base}/v1/jobs"))
            .json(&json!({"kind": "strengths", "model": id, "scale": 2}))
            .send()
            .await
            .unwrap()
            .json()
            .await
            .unwrap();
        let job_id = job["id"].as_str().unwrap().to_string();
        assert_eq!(job["figures"], json!(["strength_list.svg"]), "{job}");
        let mut status = String::new();
        for _ in 0..100 {
            let j: Value = get(format!("/v1/jobs/{job_id}?wait=1"))
                .await
                .json()
                .await
                .unwrap();
            status = j["status"].as_str().unwrap().to_string();
            if status != "queued" && status != "running" {
                break;
            }
        }
        assert_eq!(status, "succeeded");
        // Served: 2 F_j from the model itself.
        let parsed = LimbModel::from_json_bytes(&model_bytes).unwrap();
        let expected: Vec<f64> = parsed.strengths().iter().map(|f| 2.0 * f).collect();
        let result: Value = get(format!("/v1/jobs/{job_id}/result"))
            .await
            .json()
            .await
            .unwrap();
        assert_eq!(result["force"], json!(expected), "{result}");
        assert_eq!(result["muscles"], json!(parsed.muscle_names()));
        assert_eq!(result["provenance"]["kind"], "strengths");
        // Tabled.
        let csv = get(format!("/v1/jobs/{job_id}/result?format=csv"))
            .await
            .text()
            .await
            .unwrap();
        let rows: Vec<&str> = csv.lines().collect();
        assert_eq!(rows[0], "force");
        assert_eq!(rows[1].parse::<f64>().unwrap(), expected[0]);
        assert_eq!(rows.len(), expected.len() + 1);
        // Drawn, with the kind's caption part under the title.
        let svg = get(format!("/v1/jobs/{job_id}/figures/strength_list.svg"))
            .await
            .text()
            .await
            .unwrap();
        assert!(
            svg.contains("Muscle strengths") && svg.contains("scale 2"),
            "{svg}"
        );
        assert!(svg.contains(&format!("{}: {} N", parsed.muscle_names()[0], expected[0])));
        let png = get(format!("/v1/jobs/{job_id}/figures/strength_list.png")).await;
        assert_eq!(png.status(), 200);
        assert!(png.bytes().await.unwrap().starts_with(b"\x89PNG"));
        // Listed, with its table forms and figure.
        let kinds: Value = get("/v1/kinds".into()).await.json().await.unwrap();
        let listed = kinds["kinds"]
            .as_array()
            .unwrap()
            .iter()
            .find(|k| k["name"] == "strengths")
            .expect("listed");
        assert_eq!(listed["tables"], json!(["csv", "npy", "npz"]));
        assert_eq!(listed["figures"], json!(["strength_list"]));
        // Its request is refused field by field like any kind's.
        let bad = c
            .post(format!("{base}/v1/jobs"))
            .json(&json!({"kind": "strengths", "model": id, "scale": 11}))
            .send()
            .await
            .unwrap();
        assert_eq!(bad.status(), 422);
        let p: Value = bad.json().await.unwrap();
        assert_eq!(p["errors"][0]["path"], "/scale", "{p}");
        server.abort();
        runner.stop(tasks).await;
    }
}
