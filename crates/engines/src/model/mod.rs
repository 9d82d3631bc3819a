//! Limb models, motions and tasks: parsing, validation with field paths, content ids.

pub mod conversion;
pub mod fields;
pub mod limb;
pub mod limits;
pub mod motion;
pub mod storage;
pub mod synthetic;
pub mod task;

pub use fields::{FieldError, Invalid};
pub use limb::{DofKind, LimbModel, Muscle};
pub use limits::{MAX_DOFS, MAX_MUSCLES};
pub use motion::Motion;
pub use task::Task;

use serde_json::Value;
use sha2::{Digest, Sha256};

/// Canonical bytes of a JSON value: object keys sorted, no whitespace, numbers in
/// serde_json's shortest round-trip form, with `-0` written as `0` (equal
/// numbers, one spelling). Two documents that differ only in key order,
/// whitespace or number spelling (`1`, `1.0`, `1e0`, `-0`) give the same bytes.
pub fn canonical_bytes(v: &Value) -> Vec<u8> {
    fn write(v: &Value, out: &mut Vec<u8>) {
        match v {
            Value::Object(m) => {
                let mut keys: Vec<&String> = m.keys().collect();
                keys.sort();
                out.push(b'{');
                for (i, k) in keys.iter().enumerate() {
                    if i > 0 {
                        out.push(b',');
                    }
                    out.extend(serde_json::to_vec(k).expect("string serialises"));
                    out.push(b':');
                    write(&m[*k], out);
                }
                out.push(b'}');
            }
            Value::Array(a) => {
                out.push(b'[');
                for (i, x) in a.iter().enumerate() {
                    if i > 0 {
                        out.push(b',');
                    }
                    write(x, out);
                }
                out.push(b']');
            }
            Value::Number(n) => match n.as_f64() {
                // Integers and floats with the same value spell the same.
                // `+ 0.0` turns -0.0 into 0.0 and leaves every other value alone.
                Some(x) => out.extend(serde_json::to_vec(&(x + 0.0)).expect("finite")),
                None => out.extend(n.to_string().bytes()),
            },
            other => out.extend(serde_json::to_vec(other).expect("scalar serialises")),
        }
    }
    let mut out = Vec::new();
    write(v, &mut out);
    out
}

/// Hex SHA-256 of the canonical bytes of `v`.
pub fn content_hash(v: &Value) -> String {
    hex::encode(Sha256::digest(canonical_bytes(v)))
}

/// A short content-derived id: `prefix` + the first 24 hex digits (96 bits) of the hash.
pub fn content_id(prefix: &str, v: &Value) -> String {
    format!("{prefix}{}", &content_hash(v)[..24])
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    #[test]
    fn canonical_ignores_order_whitespace_and_number_spelling() {
        let a: Value =
            serde_json::from_str(r#"{"b": [1, 2.50], "a": {"y": 1e0, "x": null}}"#).unwrap();
        let b: Value = serde_json::from_str(r#"{"a":{"x":null,"y":1.0},"b":[1.0,2.5]}"#).unwrap();
        assert_eq!(canonical_bytes(&a), canonical_bytes(&b));
        assert_eq!(
            canonical_bytes(&json!([-0.0])),
            canonical_bytes(&json!([0]))
        );
        assert_ne!(content_hash(&a), content_hash(&json!({"a": 1})));
    }
}
