//! Compact result encoding: a JSON header (metadata, provenance, small fields) and
//! named f64 arrays, each compressed as its own zstd frame so a narrowed read
//! (`?muscles=sol`) decompresses only the arrays it needs.
//!
//! Layout: b"MFR1" | u32 LE header length | header JSON | frames.
//! Header: {"meta": ..., "arrays": [{"name", "shape", "offset", "len"}]}, offsets
//! relative to the first frame.

use serde::{Deserialize, Serialize};
use serde_json::Value;

/// zstd level: 1 compresses the all-0/all-1 bound maps well at ~500 MB/s.
const LEVEL: i32 = 1;
const MAGIC: &[u8; 4] = b"MFR1";

#[derive(Debug, thiserror::Error)]
pub enum CodecError {
    #[error("stored result is corrupt: {0}")]
    Corrupt(String),
    #[error("stored result has no array {0:?}")]
    Missing(String),
}

/// A result to be stored: metadata plus named numeric arrays.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ResultDoc {
    pub meta: Value,
    pub arrays: Vec<Array>,
}

#[derive(Debug, Clone, PartialEq)]
pub struct Array {
    pub name: String,
    pub shape: Vec<usize>,
    pub data: Vec<f64>,
}

#[derive(Serialize, Deserialize)]
struct Header {
    meta: Value,
    arrays: Vec<Entry>,
}

#[derive(Serialize, Deserialize, Clone)]
struct Entry {
    name: String,
    shape: Vec<usize>,
    offset: usize,
    len: usize,
}

impl ResultDoc {
    pub fn new(meta: Value) -> Self {
        ResultDoc {
            meta,
            arrays: vec![],
        }
    }

    pub fn push(&mut self, name: impl Into<String>, shape: Vec<usize>, data: Vec<f64>) {
        debug_assert_eq!(shape.iter().product::<usize>(), data.len());
        self.arrays.push(Array {
            name: name.into(),
            shape,
            data,
        });
    }

    /// Encodes; arrays are compressed in parallel.
    pub fn encode(&self) -> Vec<u8> {
        use rayon::prelude::*;
        let frames: Vec<Vec<u8>> = self
            .arrays
            .par_iter()
            .map(|a| {
                let mut raw = Vec::with_capacity(a.data.len() * 8);
                for x in &a.data {
                    raw.extend_from_slice(&x.to_le_bytes());
                }
                zstd::bulk::compress(&raw, LEVEL).expect("in-memory zstd")
            })
            .collect();
        let mut offset = 0;
        let entries = self
            .arrays
            .iter()
            .zip(&frames)
            .map(|(a, f)| {
                let e = Entry {
                    name: a.name.clone(),
                    shape: a.shape.clone(),
                    offset,
                    len: f.len(),
                };
                offset += f.len();
                e
            })
            .collect();
        let header = serde_json::to_vec(&Header {
            meta: self.meta.clone(),
            arrays: entries,
        })
        .expect("header serialises");
        let mut out = Vec::with_capacity(8 + header.len() + offset);
        out.extend_from_slice(MAGIC);
        out.extend_from_slice(&(header.len() as u32).to_le_bytes());
        out.extend_from_slice(&header);
        for f in frames {
            out.extend_from_slice(&f);
        }
        out
    }
}

/// A stored result opened for reading; arrays are decoded on demand.
pub struct StoredResult {
    pub meta: Value,
    entries: Vec<Entry>,
    frames: Vec<u8>,
}

impl StoredResult {
    pub fn open(bytes: Vec<u8>) -> Result<Self, CodecError> {
        let bad = |m: &str| CodecError::Corrupt(m.to_string());
        if bytes.len() < 8 || &bytes[..4] != MAGIC {
            return Err(bad("bad magic"));
        }
        let hlen = u32::from_le_bytes(bytes[4..8].try_into().expect("4 bytes")) as usize;
        let header: Header =
            serde_json::from_slice(bytes.get(8..8 + hlen).ok_or_else(|| bad("short header"))?)
                .map_err(|e| CodecError::Corrupt(e.to_string()))?;
        Ok(StoredResult {
            meta: header.meta,
            entries: header.arrays,
            frames: bytes[8 + hlen..].to_vec(),
        })
    }

    pub fn has(&self, name: &str) -> bool {
        self.entries.iter().any(|e| e.name == name)
    }

    pub fn shape(&self, name: &str) -> Option<&[usize]> {
        self.entries
            .iter()
            .find(|e| e.name == name)
            .map(|e| e.shape.as_slice())
    }

    /// Decodes one array.
    pub fn array(&self, name: &str) -> Result<Vec<f64>, CodecError> {
        let e = self
            .entries
            .iter()
            .find(|e| e.name == name)
            .ok_or_else(|| CodecError::Missing(name.to_string()))?;
        let frame = self
            .frames
            .get(e.offset..e.offset + e.len)
            .ok_or_else(|| CodecError::Corrupt(format!("frame {name} out of range")))?;
        let n: usize = e.shape.iter().product();
        let raw = zstd::bulk::decompress(frame, n * 8)
            .map_err(|err| CodecError::Corrupt(err.to_string()))?;
        if raw.len() != n * 8 {
            return Err(CodecError::Corrupt(format!(
                "array {name} has wrong length"
            )));
        }
        Ok(raw
            .chunks_exact(8)
            .map(|c| f64::from_le_bytes(c.try_into().expect("8 bytes")))
            .collect())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trips_bits_including_nan() {
        let mut doc = ResultDoc::new(serde_json::json!({"k": 1}));
        doc.push("a", vec![2, 2], vec![1.0, -0.0, f64::NAN, 1e-300]);
        doc.push("b", vec![1], vec![42.0]);
        let r = StoredResult::open(doc.encode()).unwrap();
        assert_eq!(r.meta["k"], 1);
        let a = r.array("a").unwrap();
        let bits: Vec<u64> = a.iter().map(|x| x.to_bits()).collect();
        let want: Vec<u64> = doc.arrays[0].data.iter().map(|x| x.to_bits()).collect();
        assert_eq!(bits, want);
        assert_eq!(r.array("b").unwrap(), vec![42.0]);
        assert!(r.array("c").is_err());
    }
}
