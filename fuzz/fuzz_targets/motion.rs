//! Motion parsing, JSON and OpenSim .mot/.sto: any bytes either parse into a
//! valid motion (whose canonical JSON parses again) or give field errors.
#![no_main]

use libfuzzer_sys::fuzz_target;
use musclefeas::model::Motion;

fuzz_target!(|data: &[u8]| {
    if let Ok(m) = Motion::from_bytes(data) {
        m.validate().expect("a parsed motion is valid");
        Motion::from_value(&m.to_canonical_json()).expect("canonical JSON of a motion is valid");
    }
    // The OpenSim parser directly, also for text that starts with `{`.
    if let Ok(text) = std::str::from_utf8(data)
        && let Ok(m) = Motion::from_opensim(text)
    {
        m.validate().expect("a parsed OpenSim motion is valid");
    }
});
