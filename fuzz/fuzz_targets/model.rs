//! Model parsing: any bytes either parse into a model whose canonical JSON
//! parses back to the same content id, or give field errors; never a panic.
#![no_main]

use libfuzzer_sys::fuzz_target;
use musclefeas::model::{LimbModel, content_id};

fuzz_target!(|data: &[u8]| {
    if let Ok(model) = LimbModel::from_json_bytes(data) {
        let canonical = model.to_canonical_json();
        let id = content_id("m_", &canonical);
        let again = LimbModel::from_value(&canonical).expect("canonical JSON of a model is valid");
        assert_eq!(content_id("m_", &again.to_canonical_json()), id);
    }
});
