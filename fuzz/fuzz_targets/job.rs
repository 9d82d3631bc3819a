//! Job-parameter parsing: `prepare` on any JSON body, against the demo model and
//! motion held in memory under their content ids (as the command line does).
//! Accepted bodies' canonical parameters must prepare again to the same id.
#![no_main]

use std::sync::OnceLock;

use libfuzzer_sys::fuzz_target;
use musclefeas::jobs::spec::prepare;
use musclefeas::jobs::inputs::MemoryInputs;
use musclefeas::model::{LimbModel, Motion, content_id};

struct World {
    rt: tokio::runtime::Runtime,
    inputs: MemoryInputs,
}

fn world() -> &'static World {
    static W: OnceLock<World> = OnceLock::new();
    W.get_or_init(|| {
        let mut inputs = MemoryInputs::default();
        let model = LimbModel::from_json_bytes(include_bytes!("../../examples/demo-leg.json"))
            .expect("demo model");
        let c = model.to_canonical_json();
        inputs.0.insert(content_id("m_", &c), serde_json::to_vec(&c).expect("json"));
        let motion = Motion::from_bytes(include_bytes!("../../examples/demo-motion.json"))
            .expect("demo motion");
        let c = motion.to_canonical_json();
        inputs.0.insert(content_id("mo_", &c), serde_json::to_vec(&c).expect("json"));
        let rt = tokio::runtime::Builder::new_current_thread()
            .build()
            .expect("runtime");
        World { rt, inputs }
    })
}

fuzz_target!(|data: &[u8]| {
    let Ok(body) = serde_json::from_slice::<serde_json::Value>(data) else {
        return;
    };
    let w = world();
    w.rt.block_on(async {
        if let Ok(p) = prepare(&body, &w.inputs).await {
            let again = prepare(&p.params, &w.inputs)
                .await
                .expect("canonical parameters are a valid request");
            assert_eq!(again.id, p.id);
            assert_eq!(again.params, p.params);
        }
    });
});
