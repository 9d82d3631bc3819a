//! JSON of stored results written member by member to an `io::Write`: numbers
//! a block at a time as frames are decoded, the parts every read serves
//! memoised in the opened result, and results stored whole in the header.

use std::io::{self, Write};
use std::ops::Range;

use serde::Serialize;
use serde_json::ser::{CompactFormatter, Formatter};
use serde_json::{Value, json};

use super::codec::{CodecError, FRAME_VALUES, StoredResult};
use super::error::RenderError;
use super::layout::Field;
use super::narrowing::Narrowing;
use super::table::{BLOCK_VALUES, blocks};
use crate::model::fields::Invalid;

/// A JSON object written member by member to `w`.
pub(crate) struct JsonObject<'w> {
    w: &'w mut dyn Write,
    empty: bool,
}

impl<'w> JsonObject<'w> {
    pub fn new(w: &'w mut dyn Write) -> io::Result<Self> {
        w.write_all(b"{")?;
        Ok(JsonObject { w, empty: true })
    }

    /// Starts member `key`; its value is written next, to `self.w`.
    pub fn key(&mut self, key: &str) -> io::Result<&mut dyn Write> {
        if !self.empty {
            self.w.write_all(b",")?;
        }
        self.empty = false;
        serde_json::to_writer(&mut *self.w, key)?;
        self.w.write_all(b":")?;
        Ok(&mut *self.w)
    }

    pub fn field(&mut self, key: &str, value: &impl Serialize) -> io::Result<()> {
        let w = self.key(key)?;
        serde_json::to_writer(w, value)?;
        Ok(())
    }

    pub fn finish(self) -> io::Result<()> {
        self.w.write_all(b"}")
    }
}

/// A number as serde_json writes it (`null` when not finite), appended to a
/// buffer: the JSON of a block of values is built in memory and written at
/// once, rather than through two dynamic `write` calls per number.
pub(crate) fn write_f64(buf: &mut Vec<u8>, x: f64) {
    if x.is_finite() {
        CompactFormatter
            .write_f64(buf, x)
            .expect("writing to a Vec cannot fail");
    } else {
        buf.extend_from_slice(b"null");
    }
}

/// Bytes of the JSON of one frame of numbers, reserved ahead (ryu writes at
/// most 24 bytes per f64, and a comma).
pub(crate) const FRAME_JSON_BYTES: usize = FRAME_VALUES * 25;

/// The values `range` of an array as a JSON array, `each` writing one value.
pub fn series(
    w: &mut dyn Write,
    r: &StoredResult,
    field: &Field,
    range: Range<usize>,
    each: fn(&mut Vec<u8>, f64),
) -> Result<(), RenderError> {
    let mut buf = Vec::with_capacity(FRAME_JSON_BYTES.min(range.len() * 25 + 2));
    buf.push(b'[');
    let start = range.start;
    for b in blocks(range, FRAME_VALUES) {
        for (i, x) in r.range(field, b.clone())?.into_iter().enumerate() {
            if b.start + i > start {
                buf.push(b',');
            }
            each(&mut buf, x);
        }
        w.write_all(&buf)?;
        buf.clear();
    }
    buf.push(b']');
    w.write_all(&buf)?;
    Ok(())
}

/// Largest fragment rendered in memory to be memoised (about 170,000 numbers);
/// larger ones are streamed each time, so a read's memory stays bounded.
pub(crate) const MEMO_FRAGMENT_BYTES: usize = 4 << 20;

/// Writes the JSON that `render` writes for `values` values, memoised in the
/// opened result under `key` ([`StoredResult::memo`]) when it is small enough.
/// For the parts of a result that every read serves whatever its narrowing
/// (directions, max force, statuses), so repeated narrowed reads render only
/// the muscles and alphas they select.
pub(crate) fn memoised(
    w: &mut dyn Write,
    r: &StoredResult,
    key: &str,
    values: usize,
    render: impl FnOnce(&mut dyn Write) -> Result<(), RenderError>,
) -> Result<(), RenderError> {
    if values.saturating_mul(25) > MEMO_FRAGMENT_BYTES {
        return render(w);
    }
    let bytes = r.memo(key, || {
        let mut buf = vec![];
        render(&mut buf)?;
        Ok::<_, RenderError>(buf)
    })?;
    Ok(w.write_all(&bytes)?)
}

/// A whole array of numbers (memoised: it does not depend on the narrowing).
pub fn numbers(w: &mut dyn Write, r: &StoredResult, field: &Field) -> Result<(), RenderError> {
    let n = r
        .len(field)
        .ok_or_else(|| CodecError::Missing(field.clone()))?;
    memoised(w, r, &format!("json:{field}"), n, |w| {
        series(w, r, field, 0..n, write_f64)
    })
}

/// The statuses `range` of a status array as names (memoised, like [`numbers`]).
pub fn statuses(
    w: &mut dyn Write,
    r: &StoredResult,
    field: &Field,
    range: Range<usize>,
) -> Result<(), RenderError> {
    let key = format!("json:{field}:{}..{}", range.start, range.end);
    memoised(w, r, &key, range.len(), |w| {
        series(w, r, field, range, write_status)
    })
}

/// A status code as its name, a JSON string (the names need no escaping).
fn write_status(buf: &mut Vec<u8>, code: f64) {
    buf.push(b'"');
    buf.extend_from_slice(status_name(code).as_bytes());
    buf.push(b'"');
}

/// A (rows, width) array as a JSON array of rows.
pub(crate) fn matrix_rows(
    w: &mut dyn Write,
    r: &StoredResult,
    field: &Field,
    width: usize,
) -> Result<(), RenderError> {
    let n = r
        .len(field)
        .ok_or_else(|| CodecError::Missing(field.clone()))?;
    let rows = n.checked_div(width).unwrap_or(0);
    let mut buf = Vec::with_capacity(FRAME_JSON_BYTES);
    buf.push(b'[');
    for b in blocks(0..rows, (FRAME_VALUES / width.max(1)).max(1)) {
        let values = r.range(field, b.start * width..b.end * width)?;
        for (i, row) in values.chunks(width.max(1)).enumerate() {
            if b.start + i > 0 {
                buf.push(b',');
            }
            write_row(&mut buf, row);
        }
        w.write_all(&buf)?;
        buf.clear();
    }
    buf.push(b']');
    w.write_all(&buf)?;
    Ok(())
}

/// The directions as rows [x, y, z] (memoised, like [`numbers`]).
pub fn directions(w: &mut dyn Write, r: &StoredResult) -> Result<(), RenderError> {
    let field = Field::Directions;
    let n = r.len(&field).unwrap_or(0);
    memoised(w, r, "json:directions", n, |w| matrix_rows(w, r, &field, 3))
}

pub(crate) fn write_row(buf: &mut Vec<u8>, row: &[f64]) {
    buf.push(b'[');
    for (j, &x) in row.iter().enumerate() {
        if j > 0 {
            buf.push(b',');
        }
        write_f64(buf, x);
    }
    buf.push(b']');
}

/// Rows `0..rows` of columns stored as separate arrays, as a JSON array of
/// rows, a block of rows at a time.
pub(crate) fn column_rows(
    w: &mut dyn Write,
    r: &StoredResult,
    columns: &[Field],
    rows: usize,
) -> Result<(), RenderError> {
    let mut buf = vec![b'['];
    let block = (BLOCK_VALUES / columns.len().max(1)).clamp(1, FRAME_VALUES);
    let mut row = Vec::with_capacity(columns.len());
    for b in blocks(0..rows, block) {
        let cols: Vec<Vec<f64>> = columns
            .iter()
            .map(|c| r.range(c, b.clone()))
            .collect::<Result<_, _>>()?;
        for i in 0..b.len() {
            if b.start + i > 0 {
                buf.push(b',');
            }
            row.clear();
            row.extend(cols.iter().map(|c| c[i]));
            write_row(&mut buf, &row);
            if buf.len() >= FRAME_JSON_BYTES {
                w.write_all(&buf)?;
                buf.clear();
            }
        }
    }
    buf.push(b']');
    w.write_all(&buf)?;
    Ok(())
}

pub fn strings(v: &Value) -> Vec<String> {
    v.as_array()
        .map(|a| {
            a.iter()
                .filter_map(|s| s.as_str().map(String::from))
                .collect()
        })
        .unwrap_or_default()
}

pub fn floats(v: &Value) -> Vec<f64> {
    v.as_array()
        .map(|a| a.iter().filter_map(Value::as_f64).collect())
        .unwrap_or_default()
}

/// The provenance block: the job's provenance with the solver (and its
/// counts) or the sampler that computed the result.
pub fn provenance(r: &StoredResult) -> Value {
    let mut p = r.meta.get("provenance").cloned().unwrap_or(json!({}));
    for key in [
        "solver",
        "sampler",
        "lp_count",
        "implied_bounds",
        "fallbacks",
    ] {
        if let Some(v) = r.meta.get(key).filter(|v| !v.is_null()) {
            p[key] = v.clone();
        }
    }
    p
}

pub(crate) fn status_name(code: f64) -> &'static str {
    match code as u8 {
        0 => "ok",
        1 => "infeasible",
        2 => "unbounded",
        _ => "failed",
    }
}

/// How a kind narrows its result stored whole by `?muscles=`: the result
/// restricted to the named muscles (or an error naming the fault).
pub(crate) type NarrowMuscles = fn(&Value, &[String]) -> Result<Value, Invalid>;

/// A result stored whole in the header (small kinds) with its provenance,
/// like every other result. `by_muscle` narrows it by `?muscles=` where the
/// kind allows; no such result has alphas.
pub fn whole(
    kind: &str,
    r: &StoredResult,
    n: &Narrowing,
    by_muscle: Option<NarrowMuscles>,
) -> Result<Value, RenderError> {
    let result = &r.meta["result"];
    if n.alphas.is_some() {
        return Err(Invalid::one("?alphas", format!("{kind} results have no alphas")).into());
    }
    let mut out = match (&n.muscles, by_muscle) {
        (None, _) => result.clone(),
        (Some(m), Some(narrow)) => narrow(result, m)?,
        (Some(_), None) => {
            return Err(Invalid::one(
                "?muscles",
                format!("{kind} results cannot be narrowed by muscle"),
            )
            .into());
        }
    };
    if let Some(o) = out.as_object_mut() {
        o.insert("provenance".into(), provenance(r));
    }
    Ok(out)
}

/// Writes [`whole`] to `w`.
pub(crate) fn write_whole(
    kind: &str,
    r: &StoredResult,
    n: &Narrowing,
    by_muscle: Option<NarrowMuscles>,
    w: &mut dyn Write,
) -> Result<(), RenderError> {
    let out = whole(kind, r, n, by_muscle)?;
    Ok(serde_json::to_writer(w, &out).map_err(io::Error::from)?)
}
