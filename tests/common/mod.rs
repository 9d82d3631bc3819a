//! Shared test helpers: the published models in ../shared/models (override with
//! MUSCLEFEAS_MODELS), and a real server on a loopback port with a real SQLite file.
#![allow(dead_code)]

use std::path::PathBuf;

use musclefeas::model::LimbModel;

/// Directory of the published models.
pub fn models_dir() -> PathBuf {
    std::env::var_os("MUSCLEFEAS_MODELS")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../shared/models"))
}

pub fn model_bytes(file: &str) -> Vec<u8> {
    let path = models_dir().join(file);
    std::fs::read(&path).unwrap_or_else(|e| panic!("reading {}: {e}", path.display()))
}

pub fn load_model(file: &str) -> LimbModel {
    LimbModel::from_json_bytes(&model_bytes(file)).expect("published model is valid")
}

pub const CATS: [&str; 3] = ["cat-birdy.json", "cat-nikey.json", "cat-russl.json"];
