//! Compact result encoding: a JSON header (metadata, provenance, small fields) and
//! named f64 arrays (their names are `result::layout::Field` keys), each compressed
//! as zstd frames of at most `FRAME_VALUES` values, so a narrowed read
//! (`?muscles=sol`) decompresses only the arrays it needs and a streamed read
//! holds one frame of an array at a time.
//!
//! Layout: b"MFR2" | u32 LE header length | u32 LE CRC-32 (IEEE) of the header
//! length and of everything after these 12 bytes | header JSON | frames. The checksum is verified on
//! every open, so a stored result damaged on disk (one flipped bit changes a
//! number silently inside a zstd literal) is refused, never served. Results
//! written before the checksum (b"MFR1" | u32 LE header length | header JSON |
//! frames) still open, unchecked.
//! Header: {"meta": ..., "arrays": [{"name", "shape", "offset", "len", "frames"}]},
//! offsets relative to the first frame; `frames` lists the compressed lengths of
//! an array's consecutive frames when it has more than one (an array's bytes are
//! always a valid sequence of zstd frames, so readers that ignore `frames` still
//! decode it whole).

use std::collections::HashMap;
use std::ops::Range;
use std::sync::{Arc, Mutex};

use serde::{Deserialize, Serialize};
use serde_json::Value;

use crate::result::layout::Field;

/// zstd level: 1 compresses the all-0/all-1 bound maps well at ~500 MB/s.
const LEVEL: i32 = 1;
const MAGIC: &[u8; 4] = b"MFR2";
/// The layout without a checksum.
const MAGIC_UNCHECKED: &[u8; 4] = b"MFR1";
/// Values per frame: 64 KiB decoded, small enough to hold one per column of a
/// streamed table, large enough to compress the bound maps well.
pub(crate) const FRAME_VALUES: usize = 8192;

#[derive(Debug, thiserror::Error)]
pub enum CodecError {
    #[error("stored result is corrupt: {0}")]
    Corrupt(String),
    #[error("stored result has no array {0}")]
    Missing(Field),
}

/// A result to be stored: metadata plus named numeric arrays.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ResultDoc {
    pub meta: Value,
    pub arrays: Vec<Array>,
}

#[derive(Debug, Clone)]
pub struct Array {
    pub field: Field,
    pub shape: Vec<usize>,
    values: Values,
}

#[derive(Debug, Clone)]
enum Values {
    /// `buffer[range]`: a buffer may hold several arrays' values (a
    /// vectormap's bound series, one array per muscle), shared rather than
    /// copied.
    Shared {
        buffer: Arc<Vec<f64>>,
        range: Range<usize>,
    },
    /// Already compressed, as `encode` would have compressed them.
    Frames(Frames),
}

/// An array's values compressed into frames of `FRAME_VALUES` (`FrameCoder`).
#[derive(Debug, Clone)]
pub struct Frames {
    len: usize,
    frames: Vec<Vec<u8>>,
}

/// Compresses arrays into frames; one per thread, reused for its frames
/// (creating a zstd context per 64 KiB frame cost about as much as
/// compressing it).
pub(crate) struct FrameCoder(zstd::bulk::Compressor<'static>);

impl FrameCoder {
    pub fn new() -> Self {
        FrameCoder(zstd::bulk::Compressor::new(LEVEL).expect("zstd context"))
    }

    /// One frame of at most [`FRAME_VALUES`] values.
    fn frame(&mut self, values: &[f64]) -> Vec<u8> {
        self.0.compress(&le_bytes(values)).expect("in-memory zstd")
    }

    /// All the frames of `values` (an empty array is one empty frame).
    pub fn frames(&mut self, values: &[f64]) -> Frames {
        Frames {
            len: values.len(),
            frames: frame_slices(values).map(|c| self.frame(c)).collect(),
        }
    }
}

impl Default for FrameCoder {
    fn default() -> Self {
        Self::new()
    }
}

/// The values of each frame of an array: chunks of [`FRAME_VALUES`], or one
/// empty frame for an empty array.
fn frame_slices(values: &[f64]) -> impl Iterator<Item = &[f64]> {
    let empty = values.is_empty().then_some(values);
    empty.into_iter().chain(values.chunks(FRAME_VALUES))
}

impl Array {
    /// The values (decoded, for an array stored as frames).
    pub fn values(&self) -> std::borrow::Cow<'_, [f64]> {
        match &self.values {
            Values::Shared { buffer, range } => std::borrow::Cow::Borrowed(&buffer[range.clone()]),
            Values::Frames(f) => {
                let mut out = vec![0.0; f.len];
                for (frame, dst) in f.frames.iter().zip(out.chunks_mut(FRAME_VALUES)) {
                    decompress(frame, dst).expect("frames this process compressed");
                }
                std::borrow::Cow::Owned(out)
            }
        }
    }
}

impl PartialEq for Array {
    fn eq(&self, other: &Self) -> bool {
        self.field == other.field && self.shape == other.shape && self.values() == other.values()
    }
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
    /// Compressed length of each frame, when there are several.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    frames: Vec<usize>,
}

impl ResultDoc {
    pub fn new(meta: Value) -> Self {
        ResultDoc {
            meta,
            arrays: vec![],
        }
    }

    /// A small result stored whole as JSON in the header, with the solver
    /// that computed it (`null` for analyses without LPs) for its provenance.
    pub fn whole(result: Value, solver: Value) -> Self {
        ResultDoc::new(serde_json::json!({ "result": result, "solver": solver }))
    }

    pub fn push(&mut self, field: Field, shape: Vec<usize>, data: Vec<f64>) {
        let range = 0..data.len();
        self.push_shared(field, shape, &Arc::new(data), range);
    }

    /// An array whose values are `buffer[range]`, without copying them.
    pub(crate) fn push_shared(
        &mut self,
        field: Field,
        shape: Vec<usize>,
        buffer: &Arc<Vec<f64>>,
        range: Range<usize>,
    ) {
        debug_assert_eq!(shape.iter().product::<usize>(), range.len());
        let buffer = buffer.clone();
        let values = Values::Shared { buffer, range };
        self.arrays.push(Array {
            field,
            shape,
            values,
        });
    }

    /// An array already compressed into its frames.
    pub(crate) fn push_frames(&mut self, field: Field, shape: Vec<usize>, frames: Frames) {
        debug_assert_eq!(shape.iter().product::<usize>(), frames.len);
        self.arrays.push(Array {
            field,
            shape,
            values: Values::Frames(frames),
        });
    }

    /// Encodes; the frames of arrays in memory are compressed in parallel.
    pub fn encode(&self) -> Vec<u8> {
        use rayon::prelude::*;
        let pieces: Vec<(usize, &[f64])> = self
            .arrays
            .iter()
            .enumerate()
            .filter_map(|(i, a)| match &a.values {
                Values::Shared { buffer, range } => Some((i, &buffer[range.clone()])),
                Values::Frames(_) => None,
            })
            .flat_map(|(i, values)| frame_slices(values).map(move |c| (i, c)))
            .collect();
        let compressed: Vec<(usize, Vec<u8>)> = pieces
            .par_iter()
            .map_init(FrameCoder::new, |coder, &(i, values)| {
                (i, coder.frame(values))
            })
            .collect();
        // Each array's frames, in order.
        let mut frames: Vec<Vec<&[u8]>> = self
            .arrays
            .iter()
            .map(|a| match &a.values {
                Values::Frames(f) => f.frames.iter().map(Vec::as_slice).collect(),
                Values::Shared { .. } => vec![],
            })
            .collect();
        for (i, f) in &compressed {
            frames[*i].push(f);
        }
        let mut offset = 0;
        let entries = self
            .arrays
            .iter()
            .zip(&frames)
            .map(|(a, frames)| {
                let lens: Vec<usize> = frames.iter().map(|f| f.len()).collect();
                let len = lens.iter().sum();
                let e = Entry {
                    name: a.field.key(),
                    shape: a.shape.clone(),
                    offset,
                    len,
                    frames: if lens.len() > 1 { lens } else { vec![] },
                };
                offset += len;
                e
            })
            .collect();
        let header = serde_json::to_vec(&Header {
            meta: self.meta.clone(),
            arrays: entries,
        })
        .expect("header serialises");
        let mut out = Vec::with_capacity(12 + header.len() + offset);
        out.extend_from_slice(MAGIC);
        out.extend_from_slice(&(header.len() as u32).to_le_bytes());
        out.extend_from_slice(&[0; 4]);
        out.extend_from_slice(&header);
        for f in frames.iter().flatten() {
            out.extend_from_slice(f);
        }
        let crc = checksum(&out);
        out[8..12].copy_from_slice(&crc.to_le_bytes());
        out
    }
}

/// The CRC-32 of an encoded result's header length and of all it holds after
/// the checksum (`bytes` at least 12 long).
fn checksum(bytes: &[u8]) -> u32 {
    let mut h = crc32fast::Hasher::new();
    h.update(&bytes[4..8]);
    h.update(&bytes[12..]);
    h.finalize()
}

/// The little-endian bytes of `values`: borrowed where that is the native order.
fn le_bytes(values: &[f64]) -> std::borrow::Cow<'_, [u8]> {
    if cfg!(target_endian = "little") {
        std::borrow::Cow::Borrowed(bytemuck::cast_slice(values))
    } else {
        values.iter().flat_map(|x| x.to_le_bytes()).collect()
    }
}

/// Decompresses `bytes` (whole frames of little-endian doubles) straight into
/// `out`, which they must fill exactly.
fn decompress(bytes: &[u8], out: &mut [f64]) -> Result<(), String> {
    let written = zstd::bulk::decompress_to_buffer(bytes, bytemuck::cast_slice_mut(out))
        .map_err(|e| e.to_string())?;
    if written != out.len() * 8 {
        return Err("wrong length".into());
    }
    if cfg!(target_endian = "big") {
        for x in out.iter_mut() {
            *x = f64::from_bits(u64::from_le(x.to_bits()));
        }
    }
    Ok(())
}

/// Most bytes of rendered fragments one opened result keeps ([`StoredResult::memo`]).
pub(crate) const MEMO_BYTES: usize = 16 << 20;

/// A stored result opened for reading; arrays are decoded on demand, each from
/// its own frame, so a narrowed read decompresses only what it renders.
pub struct StoredResult {
    pub meta: Value,
    entries: HashMap<Field, Entry>,
    bytes: Vec<u8>,
    /// Where the first frame starts in `bytes`.
    base: usize,
    /// Rendered fragments that every read of this result serves, by key.
    memo: Mutex<Memo>,
}

#[derive(Default)]
struct Memo {
    fragments: HashMap<String, Arc<[u8]>>,
    bytes: usize,
}

impl StoredResult {
    pub fn open(bytes: Vec<u8>) -> Result<Self, CodecError> {
        let bad = |m: &str| CodecError::Corrupt(m.to_string());
        let start = match bytes.get(..4) {
            Some(m) if m == MAGIC && bytes.len() >= 12 => {
                let stored = u32::from_le_bytes(bytes[8..12].try_into().expect("4 bytes"));
                let actual = checksum(&bytes);
                if stored != actual {
                    return Err(CodecError::Corrupt(format!(
                        "checksum mismatch (stored {stored:08x}, computed {actual:08x} over {} bytes)",
                        bytes.len() - 12
                    )));
                }
                12
            }
            Some(m) if m == MAGIC_UNCHECKED && bytes.len() >= 8 => 8,
            _ => return Err(bad("bad magic")),
        };
        let hlen = u32::from_le_bytes(bytes[4..8].try_into().expect("4 bytes")) as usize;
        let header: Header = serde_json::from_slice(
            bytes
                .get(start..start + hlen)
                .ok_or_else(|| bad("short header"))?,
        )
        .map_err(|e| CodecError::Corrupt(e.to_string()))?;
        let entries = header
            .arrays
            .into_iter()
            .map(|e| match Field::parse(&e.name) {
                Some(f) => Ok((f, e)),
                None => Err(CodecError::Corrupt(format!("unknown array {:?}", e.name))),
            })
            .collect::<Result<_, _>>()?;
        Ok(StoredResult {
            meta: header.meta,
            entries,
            bytes,
            base: start + hlen,
            memo: Mutex::new(Memo::default()),
        })
    }

    /// Bytes this opened result holds: the stored (compressed) result and its
    /// memoised fragments.
    pub(crate) fn stored_bytes(&self) -> usize {
        self.bytes.len() + self.memo_lock().bytes
    }

    fn memo_lock(&self) -> std::sync::MutexGuard<'_, Memo> {
        // A panic while holding the lock leaves at worst a fragment missing.
        self.memo.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// The fragment `key` rendered by `render`, kept for later reads of this
    /// result while the kept fragments total at most `MEMO_BYTES` (beyond
    /// that it is rendered each time). For the parts of a rendering that do
    /// not depend on the narrowing, so each read renders only what it selects.
    pub fn memo<E>(
        &self,
        key: &str,
        render: impl FnOnce() -> Result<Vec<u8>, E>,
    ) -> Result<Arc<[u8]>, E> {
        if let Some(hit) = self.memo_lock().fragments.get(key) {
            return Ok(hit.clone());
        }
        let rendered: Arc<[u8]> = render()?.into();
        let mut memo = self.memo_lock();
        if memo.bytes + rendered.len() <= MEMO_BYTES && !memo.fragments.contains_key(key) {
            memo.bytes += rendered.len();
            memo.fragments.insert(key.to_string(), rendered.clone());
        }
        Ok(rendered)
    }

    pub fn has(&self, field: &Field) -> bool {
        self.entries.contains_key(field)
    }

    pub fn shape(&self, field: &Field) -> Option<&[usize]> {
        self.entries.get(field).map(|e| e.shape.as_slice())
    }

    /// The number of values of an array (the product of its shape).
    pub fn len(&self, field: &Field) -> Option<usize> {
        self.shape(field).map(|s| s.iter().product())
    }

    fn entry(&self, field: &Field) -> Result<&Entry, CodecError> {
        self.entries
            .get(field)
            .ok_or_else(|| CodecError::Missing(field.clone()))
    }

    /// Decodes `n` values from `bytes` (one or more whole frames), straight
    /// into the values' memory.
    fn decode(field: &Field, bytes: &[u8], n: usize) -> Result<Vec<f64>, CodecError> {
        let mut values = vec![];
        Self::decode_into(field, bytes, n, &mut values)?;
        Ok(values)
    }

    /// `decode` into `values` (resized to `n`), reusing its memory.
    fn decode_into(
        field: &Field,
        bytes: &[u8],
        n: usize,
        values: &mut Vec<f64>,
    ) -> Result<(), CodecError> {
        values.resize(n, 0.0);
        decompress(bytes, values).map_err(|e| CodecError::Corrupt(format!("array {field}: {e}")))
    }

    fn bytes_of(&self, field: &Field, from: usize, len: usize) -> Result<&[u8], CodecError> {
        self.bytes
            .get(self.base + from..self.base + from + len)
            .ok_or_else(|| CodecError::Corrupt(format!("frame {field} out of range")))
    }

    /// Decodes one array.
    pub fn array(&self, field: &Field) -> Result<Vec<f64>, CodecError> {
        let e = self.entry(field)?;
        let n: usize = e.shape.iter().product();
        Self::decode(field, self.bytes_of(field, e.offset, e.len)?, n)
    }

    /// Values `range` of an array in its C order, decoding only the frames
    /// that hold them (arrays stored in one frame are decoded whole).
    pub fn range(&self, field: &Field, range: Range<usize>) -> Result<Vec<f64>, CodecError> {
        let mut buf = vec![];
        Ok(self.range_into(field, range, &mut buf)?.to_vec())
    }

    /// `range`, decoded into `buf` (reused across calls): the values are the
    /// returned slice of it.
    pub(crate) fn range_into<'b>(
        &self,
        field: &Field,
        range: Range<usize>,
        buf: &'b mut Vec<f64>,
    ) -> Result<&'b [f64], CodecError> {
        let e = self.entry(field)?;
        let n: usize = e.shape.iter().product();
        if range.start > range.end || range.end > n {
            return Err(CodecError::Corrupt(format!(
                "values {range:?} of array {field} with {n}"
            )));
        }
        if e.frames.is_empty() {
            Self::decode_into(field, self.bytes_of(field, e.offset, e.len)?, n, buf)?;
            return Ok(&buf[range]);
        }
        if range.is_empty() {
            return Ok(&[]);
        }
        let (first, last) = (range.start / FRAME_VALUES, (range.end - 1) / FRAME_VALUES);
        let from = e.offset + e.frames[..first].iter().sum::<usize>();
        let len = e.frames.get(first..=last).map(|f| f.iter().sum());
        let len = len.ok_or_else(|| CodecError::Corrupt(format!("frames of {field}")))?;
        let count = ((last + 1) * FRAME_VALUES).min(n) - first * FRAME_VALUES;
        Self::decode_into(field, self.bytes_of(field, from, len)?, count, buf)?;
        let skip = range.start - first * FRAME_VALUES;
        Ok(&buf[skip..skip + range.len()])
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn any_flipped_bit_is_refused_and_unchecked_results_still_open() {
        let mut doc = ResultDoc::new(serde_json::json!({"k": 0.5452986873}));
        let values: Vec<f64> = (0..3 * FRAME_VALUES).map(|i| (i as f64).sin()).collect();
        doc.push(Field::MaxForce, vec![values.len()], values.clone());
        let bytes = doc.encode();
        assert!(StoredResult::open(bytes.clone()).is_ok());
        // Every byte of a smaller result, one bit each; a stride through this one.
        let mut small = ResultDoc::new(serde_json::json!({"k": 1}));
        small.push(Field::MaxForce, vec![3], vec![1.0, 2.0, 3.0]);
        let small = small.encode();
        for (b, step) in [(&small, 1), (&bytes, 97)] {
            for i in (0..b.len()).step_by(step) {
                let mut bad = b.clone();
                bad[i] ^= 1 << (i % 8);
                assert!(
                    matches!(StoredResult::open(bad), Err(CodecError::Corrupt(_))),
                    "byte {i} of {} flipped was accepted",
                    b.len()
                );
            }
        }
        // The unchecked layout: the same without the 4 checksum bytes.
        let mut old = bytes[..8].to_vec();
        old[..4].copy_from_slice(MAGIC_UNCHECKED);
        old.extend_from_slice(&bytes[12..]);
        let r = StoredResult::open(old).unwrap();
        assert_eq!(r.array(&Field::MaxForce).unwrap(), values);
        assert_eq!(r.meta["k"], 0.5452986873);
    }

    #[test]
    fn round_trips_bits_including_nan() {
        let mut doc = ResultDoc::new(serde_json::json!({"k": 1}));
        doc.push(
            Field::MaxForce,
            vec![2, 2],
            vec![1.0, -0.0, f64::NAN, 1e-300],
        );
        doc.push(Field::Samples(1), vec![1], vec![42.0]);
        let r = StoredResult::open(doc.encode()).unwrap();
        assert_eq!(r.meta["k"], 1);
        let a = r.array(&Field::MaxForce).unwrap();
        let bits: Vec<u64> = a.iter().map(|x| x.to_bits()).collect();
        let want: Vec<u64> = doc.arrays[0].values().iter().map(|x| x.to_bits()).collect();
        assert_eq!(bits, want);
        assert_eq!(r.array(&Field::Samples(1)).unwrap(), vec![42.0]);
        assert!(r.array(&Field::Status).is_err());
    }

    /// Arrays compressed ahead (`push_frames`) are stored as `encode` stores
    /// arrays in memory: the same bytes, whatever their length in frames.
    #[test]
    fn arrays_compressed_ahead_encode_to_the_same_bytes() {
        let mut coder = FrameCoder::new();
        for n in [0, 1, FRAME_VALUES, 2 * FRAME_VALUES + 5] {
            let data: Vec<f64> = (0..n).map(|i| (i as f64).ln()).collect();
            let [mut ahead, mut inline] = [0, 1].map(|_| ResultDoc::new(serde_json::json!({})));
            ahead.push(Field::Samples(0), vec![1], vec![f64::NAN]);
            inline.push(Field::Samples(0), vec![1], vec![f64::NAN]);
            ahead.push_frames(Field::LatDeg, vec![n], coder.frames(&data));
            inline.push(Field::LatDeg, vec![n], data.clone());
            ahead.push(Field::LonDeg, vec![2], vec![1.0, 2.0]);
            inline.push(Field::LonDeg, vec![2], vec![1.0, 2.0]);
            assert_eq!(ahead.encode(), inline.encode(), "{n} values");
            assert_eq!(
                ahead.arrays[1].values(),
                data.as_slice(),
                "{n} values decoded"
            );
            let r = StoredResult::open(ahead.encode()).unwrap();
            assert_eq!(r.array(&Field::LatDeg).unwrap(), data);
        }
    }

    #[test]
    fn memo_keeps_fragments_up_to_its_budget_and_counts_them() {
        let r = StoredResult::open(ResultDoc::new(serde_json::json!({})).encode()).unwrap();
        let base = r.stored_bytes();
        let calls = std::cell::Cell::new(0);
        let render = |n: usize| {
            calls.set(calls.get() + 1);
            Ok::<_, ()>(vec![7u8; n])
        };
        let a = r.memo("a", || render(10)).unwrap();
        let again = r.memo("a", || render(99)).unwrap();
        assert_eq!(
            (&*a, &*again, calls.get()),
            (&[7u8; 10][..], &[7u8; 10][..], 1)
        );
        assert_eq!(r.stored_bytes(), base + 10);
        // Past the budget a fragment is rendered every time, and not kept.
        let big = r.memo("big", || render(MEMO_BYTES)).unwrap();
        assert_eq!(big.len(), MEMO_BYTES);
        r.memo("big", || render(MEMO_BYTES)).unwrap();
        assert_eq!((calls.get(), r.stored_bytes()), (3, base + 10));
        assert_eq!(r.memo("e", || Err::<Vec<u8>, _>("no")), Err("no"));
    }

    #[test]
    fn ranges_across_frames_equal_slices_of_the_whole_array() {
        let n = 3 * FRAME_VALUES + 17;
        let data: Vec<f64> = (0..n).map(|i| (i as f64).sqrt()).collect();
        let mut doc = ResultDoc::new(serde_json::json!({}));
        doc.push(Field::LatDeg, vec![n], data.clone());
        doc.push(Field::LonDeg, vec![0], vec![]);
        let r = StoredResult::open(doc.encode()).unwrap();
        assert_eq!(r.array(&Field::LatDeg).unwrap(), data);
        for (a, b) in [
            (0, 0),
            (0, 1),
            (5, FRAME_VALUES + 3),
            (FRAME_VALUES, 2 * FRAME_VALUES),
            (n - 20, n),
            (0, n),
        ] {
            assert_eq!(
                r.range(&Field::LatDeg, a..b).unwrap(),
                data[a..b],
                "{a}..{b}"
            );
        }
        // Into one buffer, reused from larger reads to smaller and back.
        let mut buf = vec![f64::NAN; 5];
        for (a, b) in [
            (0, n),
            (FRAME_VALUES + 1, FRAME_VALUES + 2),
            (n - 20, n),
            (3, 2 * FRAME_VALUES),
        ] {
            let got = r.range_into(&Field::LatDeg, a..b, &mut buf).unwrap();
            assert_eq!(got, &data[a..b], "{a}..{b} into a reused buffer");
        }
        assert!(r.range(&Field::LatDeg, 0..n + 1).is_err());
        assert_eq!(r.array(&Field::LonDeg).unwrap(), Vec::<f64>::new());
        assert_eq!(r.range(&Field::LonDeg, 0..0).unwrap(), Vec::<f64>::new());
    }
}
