//! Rendering stored results on demand: JSON (API.md shapes), CSV, NPY and NPZ
//! tables (one row per direction, or per interval for fibre velocities),
//! narrowed by `?muscles=` and `?alphas=`.
//!
//! Everything is written to an `io::Write` as the stored frames are decoded: a
//! render holds at most [`BLOCK_VALUES`] decoded values (8 MiB) at a time, plus
//! the results stored whole as JSON (small kinds), whatever the result's size.
//! Invalid narrowing is reported before the first byte is written.

use std::io::{self, Write};
use std::ops::Range;

use serde::Serialize;
use serde_json::ser::{CompactFormatter, Formatter};
use serde_json::{Value, json};

use super::layout::{Bound, Field, Stat};
use crate::feasibility::curves::Curve;
use crate::model::fields::{FieldError, Invalid};
use crate::store::codec::{CodecError, FRAME_VALUES, StoredResult};

/// Most decoded values a render holds at once (a table's block of rows, or
/// the activation columns of a block of directions).
pub const BLOCK_VALUES: usize = 1 << 20;

/// The `?muscles=` / `?alphas=` narrowing of a result.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Narrowing {
    pub muscles: Option<Vec<String>>,
    pub alphas: Option<Vec<f64>>,
}

#[derive(Debug, thiserror::Error)]
pub enum RenderError {
    #[error(transparent)]
    Invalid(#[from] Invalid),
    #[error(transparent)]
    Codec(#[from] CodecError),
    /// The output failed (the client went away).
    #[error("writing the result: {0}")]
    Io(#[from] io::Error),
}

impl Narrowing {
    /// Parses the query values (`sol,vl` and `0.9,1`).
    pub fn parse(muscles: Option<&str>, alphas: Option<&str>) -> Result<Self, Invalid> {
        let split = |s: &str| -> Vec<String> {
            s.split(',')
                .map(str::trim)
                .filter(|t| !t.is_empty())
                .map(String::from)
                .collect()
        };
        let alphas = match alphas {
            None => None,
            Some(s) => Some(
                split(s)
                    .iter()
                    .map(|t| t.parse::<f64>().ok().filter(|a| a.is_finite()))
                    .collect::<Option<Vec<f64>>>()
                    .ok_or_else(|| {
                        Invalid::one(
                            "?alphas",
                            format!("expected comma-separated numbers, found {s:?}"),
                        )
                    })?,
            ),
        };
        Ok(Narrowing {
            muscles: muscles.map(split),
            alphas,
        })
    }

    /// Indices of the selected muscles among `available` (all when not narrowed).
    fn muscle_indices(&self, available: &[String]) -> Result<Vec<usize>, Invalid> {
        let Some(want) = &self.muscles else {
            return Ok((0..available.len()).collect());
        };
        let mut errors = vec![];
        let idx = want
            .iter()
            .filter_map(|m| {
                let i = available.iter().position(|a| a == m);
                if i.is_none() {
                    errors.push(FieldError::new(
                        "?muscles",
                        format!(
                            "no bounds for muscle {m:?} in this result; it has {}",
                            available.join(",")
                        ),
                    ));
                }
                i
            })
            .collect();
        if errors.is_empty() {
            Ok(idx)
        } else {
            Err(Invalid(errors))
        }
    }

    /// Indices of the selected alphas among `available` (matched to 1e-9).
    fn alpha_indices(&self, available: &[f64]) -> Result<Vec<usize>, Invalid> {
        let Some(want) = &self.alphas else {
            return Ok((0..available.len()).collect());
        };
        want.iter()
            .map(|a| {
                available
                    .iter()
                    .position(|b| (a - b).abs() < 1e-9)
                    .ok_or_else(|| {
                        Invalid::one(
                            "?alphas",
                            format!("alpha {a} is not in this result; it has {available:?}"),
                        )
                    })
            })
            .collect()
    }
}

/// A JSON object written member by member to `w`.
struct JsonObject<'w> {
    w: &'w mut dyn Write,
    empty: bool,
}

impl<'w> JsonObject<'w> {
    fn new(w: &'w mut dyn Write) -> io::Result<Self> {
        w.write_all(b"{")?;
        Ok(JsonObject { w, empty: true })
    }

    /// Starts member `key`; its value is written next, to `self.w`.
    fn key(&mut self, key: &str) -> io::Result<&mut dyn Write> {
        if !self.empty {
            self.w.write_all(b",")?;
        }
        self.empty = false;
        serde_json::to_writer(&mut *self.w, key)?;
        self.w.write_all(b":")?;
        Ok(&mut *self.w)
    }

    fn field(&mut self, key: &str, value: &impl Serialize) -> io::Result<()> {
        let w = self.key(key)?;
        serde_json::to_writer(w, value)?;
        Ok(())
    }

    fn finish(self) -> io::Result<()> {
        self.w.write_all(b"}")
    }
}

/// A number as serde_json writes it (`null` when not finite), appended to a
/// buffer: the JSON of a block of values is built in memory and written at
/// once, rather than through two dynamic `write` calls per number.
fn write_f64(buf: &mut Vec<u8>, x: f64) {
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
const FRAME_JSON_BYTES: usize = FRAME_VALUES * 25;

/// Blocks of at most `block` positions covering `range`, aligned to `block`.
fn blocks(range: Range<usize>, block: usize) -> impl Iterator<Item = Range<usize>> {
    let mut k = range.start;
    std::iter::from_fn(move || {
        (k < range.end).then(|| {
            let e = ((k / block + 1) * block).min(range.end);
            let r = k..e;
            k = e;
            r
        })
    })
}

/// The values `range` of an array as a JSON array, `each` writing one value.
fn series(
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
pub const MEMO_FRAGMENT_BYTES: usize = 4 << 20;

/// Writes the JSON that `render` writes for `values` values, memoised in the
/// opened result under `key` ([`StoredResult::memo`]) when it is small enough.
/// For the parts of a result that every read serves whatever its narrowing
/// (directions, max force, statuses), so repeated narrowed reads render only
/// the muscles and alphas they select.
fn memoised(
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
fn numbers(w: &mut dyn Write, r: &StoredResult, field: &Field) -> Result<(), RenderError> {
    let n = r
        .len(field)
        .ok_or_else(|| CodecError::Missing(field.clone()))?;
    memoised(w, r, &format!("json:{field}"), n, |w| {
        series(w, r, field, 0..n, write_f64)
    })
}

/// The statuses `range` of a status array as names (memoised, like [`numbers`]).
fn statuses(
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
fn matrix_rows(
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
fn directions(w: &mut dyn Write, r: &StoredResult) -> Result<(), RenderError> {
    let field = Field::Directions;
    let n = r.len(&field).unwrap_or(0);
    memoised(w, r, "json:directions", n, |w| matrix_rows(w, r, &field, 3))
}

fn write_row(buf: &mut Vec<u8>, row: &[f64]) {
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
fn column_rows(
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

fn strings(v: &Value) -> Vec<String> {
    v.as_array()
        .map(|a| {
            a.iter()
                .filter_map(|s| s.as_str().map(String::from))
                .collect()
        })
        .unwrap_or_default()
}

fn floats(v: &Value) -> Vec<f64> {
    v.as_array()
        .map(|a| a.iter().filter_map(Value::as_f64).collect())
        .unwrap_or_default()
}

/// The provenance block: the job's provenance with the solver and its counts.
fn provenance(r: &StoredResult) -> Value {
    let mut p = r.meta.get("provenance").cloned().unwrap_or(json!({}));
    for key in ["solver", "lp_count", "implied_bounds", "fallbacks"] {
        if let Some(v) = r.meta.get(key).filter(|v| !v.is_null()) {
            p[key] = v.clone();
        }
    }
    p
}

/// JSON for a stored result of `kind`, in memory (see [`write_json`]).
pub fn to_json(kind: &str, r: &StoredResult, n: &Narrowing) -> Result<Vec<u8>, RenderError> {
    let mut out = vec![];
    write_json(kind, r, n, &mut out)?;
    Ok(out)
}

/// Writes the JSON of a stored result of `kind` to `w`.
pub fn write_json(
    kind: &str,
    r: &StoredResult,
    n: &Narrowing,
    w: &mut dyn Write,
) -> Result<(), RenderError> {
    match kind {
        "vectormap" => vectormap_json(r, n, w),
        "vectormap_stats" => stats_json(r, n, w),
        super::kinds::activation_samples::KIND => {
            Ok(w.write_all(&super::kinds::activation_samples::to_json(r, n)?)?)
        }
        // Small results are stored whole in the header.
        _ => Ok(serde_json::to_writer(w, &whole_json(kind, r, n)?).map_err(io::Error::from)?),
    }
}

/// A result stored whole, narrowed where its kind allows (`fiber_velocity` by
/// muscles), with its provenance like every other result.
fn whole_json(kind: &str, r: &StoredResult, n: &Narrowing) -> Result<Value, RenderError> {
    let result = &r.meta["result"];
    if n.alphas.is_some() {
        return Err(Invalid::one("?alphas", format!("{kind} results have no alphas")).into());
    }
    let mut out = match (&n.muscles, kind) {
        (None, _) => result.clone(),
        (Some(m), "fiber_velocity") => crate::velocity::narrow_json(result, m)
            .map_err(|e| Invalid::one("?muscles", e.to_string()))?,
        (Some(_), _) => {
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

/// Number of directions of a sweep result.
fn direction_count(r: &StoredResult) -> usize {
    r.shape(&Field::LatDeg).map_or(0, |s| s[0])
}

fn vectormap_json(r: &StoredResult, n: &Narrowing, w: &mut dyn Write) -> Result<(), RenderError> {
    let muscles = strings(&r.meta["muscles"]);
    let alphas = floats(&r.meta["alphas"]);
    let mi = n.muscle_indices(&muscles)?;
    let ai = n.alpha_indices(&alphas)?;
    let act_names = strings(&r.meta["activation_muscles"]);
    let nd = direction_count(r);
    let mut o = JsonObject::new(w)?;
    o.field("model", &r.meta["model"])?;
    directions(o.key("directions")?, r)?;
    for (key, field) in [
        ("lat_deg", Field::LatDeg),
        ("lon_deg", Field::LonDeg),
        ("max_force", Field::MaxForce),
    ] {
        numbers(o.key(key)?, r, &field)?;
    }
    // Results computed before c_min and per-alpha statuses have neither.
    if r.has(&Field::MinForce) {
        numbers(o.key("min_force")?, r, &Field::MinForce)?;
    }
    // Narrowed: only the selected muscles' columns, named in `activation_muscles`.
    let act_cols: Vec<usize> = match &n.muscles {
        None => (0..act_names.len()).collect(),
        Some(want) => want
            .iter()
            .filter_map(|m| act_names.iter().position(|a| a == m))
            .collect(),
    };
    o.field(
        "activation_muscles",
        &act_cols.iter().map(|&j| &act_names[j]).collect::<Vec<_>>(),
    )?;
    let columns: Vec<Field> = act_cols
        .iter()
        .map(|&j| Field::Activation {
            muscle: act_names[j].clone(),
        })
        .collect();
    column_rows(o.key("activation_at_max")?, r, &columns, nd)?;
    numbers(o.key("width_at_max")?, r, &Field::WidthAtMax)?;
    statuses(o.key("status")?, r, &Field::Status, 0..nd)?;
    o.field("alphas", &ai.iter().map(|&i| alphas[i]).collect::<Vec<_>>())?;
    if r.has(&Field::AlphaStatus) {
        let w = o.key("alpha_status")?;
        w.write_all(b"[")?;
        for (k, &a) in ai.iter().enumerate() {
            if k > 0 {
                w.write_all(b",")?;
            }
            statuses(w, r, &Field::AlphaStatus, a * nd..(a + 1) * nd)?;
        }
        w.write_all(b"]")?;
    }
    let mut bounds = JsonObject::new(o.key("bounds")?)?;
    for &m in &mi {
        let name = &muscles[m];
        let mut b = JsonObject::new(bounds.key(name)?)?;
        for bound in Bound::BOTH {
            let muscle = name.clone();
            let field = Field::Bound { bound, muscle };
            per_alpha(b.key(bound.name())?, r, &field, &ai, 0, nd)?;
        }
        for bound in Bound::BOTH {
            let muscle = name.clone();
            let points = Field::CurvePoints { bound, muscle };
            if r.has(&points) {
                let w = b.key(&format!("{}_curve", bound.name()))?;
                curves_json(w, r, bound, name)?;
            }
        }
        b.finish()?;
    }
    bounds.finish()?;
    for key in ["alpha_min", "curve_failures"] {
        if let Some(v) = r.meta.get(key) {
            o.field(key, v)?;
        }
    }
    o.field("provenance", &provenance(r))?;
    o.finish()?;
    Ok(())
}

/// The series of alphas `ai` of an array laid out `[(base + alpha) * nd + k]`.
fn per_alpha(
    w: &mut dyn Write,
    r: &StoredResult,
    field: &Field,
    ai: &[usize],
    base: usize,
    nd: usize,
) -> Result<(), RenderError> {
    w.write_all(b"[")?;
    for (k, &a) in ai.iter().enumerate() {
        if k > 0 {
            w.write_all(b",")?;
        }
        let start = (base + a) * nd;
        series(w, r, field, start..start + nd, write_f64)?;
    }
    w.write_all(b"]")?;
    Ok(())
}

/// Where each direction's breakpoints start in a muscle's curve points.
fn curve_offsets(r: &StoredResult, bound: Bound, muscle: &str) -> Result<Vec<usize>, CodecError> {
    let muscle = muscle.to_string();
    let offsets = r.array(&Field::CurveOffsets { bound, muscle })?;
    Ok(offsets.into_iter().map(|x| x as usize).collect())
}

/// One muscle's exact curves as JSON: per direction, `[[alpha, value], ...]`,
/// a block of directions at a time.
fn curves_json(
    w: &mut dyn Write,
    r: &StoredResult,
    bound: Bound,
    muscle: &str,
) -> Result<(), RenderError> {
    let offsets = curve_offsets(r, bound, muscle)?;
    let points = Field::CurvePoints {
        bound,
        muscle: muscle.to_string(),
    };
    let dirs = offsets.len().saturating_sub(1);
    let mut buf = vec![b'['];
    for b in blocks(0..dirs, 1024) {
        let (p0, p1) = (offsets[b.start], offsets[b.end]);
        let values = r.range(&points, 2 * p0..2 * p1)?;
        for k in b.clone() {
            if k > 0 {
                buf.push(b',');
            }
            let curve = &values[2 * (offsets[k] - p0)..2 * (offsets[k + 1] - p0)];
            buf.push(b'[');
            for (i, p) in curve.chunks_exact(2).enumerate() {
                if i > 0 {
                    buf.push(b',');
                }
                write_row(&mut buf, p);
            }
            buf.push(b']');
        }
        w.write_all(&buf)?;
        buf.clear();
    }
    buf.push(b']');
    w.write_all(&buf)?;
    Ok(())
}

/// One muscle's exact curves of `bound`, when the job computed them: per
/// direction, its breakpoints (alpha, value).
pub fn curves(
    r: &StoredResult,
    bound: Bound,
    muscle: &str,
) -> Result<Option<Vec<Curve>>, CodecError> {
    let points = Field::CurvePoints {
        bound,
        muscle: muscle.to_string(),
    };
    if !r.has(&points) {
        return Ok(None);
    }
    let points = r.array(&points)?;
    let offsets = curve_offsets(r, bound, muscle)?;
    Ok(Some(
        offsets
            .windows(2)
            .map(|w| {
                (w[0]..w[1])
                    .map(|i| (points[2 * i], points[2 * i + 1]))
                    .collect()
            })
            .collect(),
    ))
}

fn stats_json(r: &StoredResult, n: &Narrowing, w: &mut dyn Write) -> Result<(), RenderError> {
    let muscles = strings(&r.meta["shared_muscles"]);
    let alphas = floats(&r.meta["alphas"]);
    let mi = n.muscle_indices(&muscles)?;
    let ai = n.alpha_indices(&alphas)?;
    let models = strings(&r.meta["models"]);
    let nd = direction_count(r);
    let mut o = JsonObject::new(w)?;
    o.field("models", &models)?;
    directions(o.key("directions")?, r)?;
    numbers(o.key("lat_deg")?, r, &Field::LatDeg)?;
    numbers(o.key("lon_deg")?, r, &Field::LonDeg)?;
    for s in Stat::BOTH {
        let field = Field::StatMaxForce(s);
        numbers(o.key(&field.key())?, r, &field)?;
    }
    let w = o.key("per_model")?;
    w.write_all(b"[")?;
    for (i, model) in models.iter().enumerate() {
        if i > 0 {
            w.write_all(b",")?;
        }
        let mut m = JsonObject::new(&mut *w)?;
        m.field("model", model)?;
        numbers(m.key("max_force")?, r, &Field::ModelMaxForce(i))?;
        statuses(m.key("status")?, r, &Field::ModelStatus(i), 0..nd)?;
        m.finish()?;
    }
    w.write_all(b"]")?;
    // Every muscle with bound statistics, even when `?muscles=` narrows `bounds`,
    // so a client can offer them without downloading any bounds.
    o.field("shared_muscles", &muscles)?;
    o.field("alphas", &ai.iter().map(|&i| alphas[i]).collect::<Vec<_>>())?;
    let mut bounds = JsonObject::new(o.key("bounds")?)?;
    for &m in &mi {
        let mut b = JsonObject::new(bounds.key(&muscles[m])?)?;
        for bound in Bound::BOTH {
            for stat in Stat::BOTH {
                let field = Field::StatBound(stat, bound);
                let base = m * alphas.len();
                per_alpha(b.key(&field.key())?, r, &field, &ai, base, nd)?;
            }
        }
        b.finish()?;
    }
    bounds.finish()?;
    o.field("provenance", &provenance(r))?;
    o.finish()?;
    Ok(())
}

fn status_name(code: f64) -> &'static str {
    match code as u8 {
        0 => "ok",
        1 => "infeasible",
        2 => "unbounded",
        _ => "failed",
    }
}

/// Where a table column's values come from.
#[derive(Debug, Clone)]
enum Source {
    /// Value k is `field[start + k * stride]` of the stored array.
    Stored {
        field: Field,
        start: usize,
        stride: usize,
    },
    /// Values held in memory (results stored whole, samples).
    Values(Vec<f64>),
}

/// A result as a table: named columns of `rows` values each (one row per
/// direction or interval), read a block of rows at a time.
#[derive(Debug, Clone)]
pub struct Table {
    names: Vec<String>,
    sources: Vec<Source>,
    rows: usize,
}

impl Table {
    fn new(rows: usize) -> Self {
        Table {
            names: vec![],
            sources: vec![],
            rows,
        }
    }

    /// A table of columns held in memory (all of one length).
    pub fn from_columns(cols: Vec<(String, Vec<f64>)>) -> Self {
        let mut t = Table::new(cols.first().map_or(0, |c| c.1.len()));
        for (name, values) in cols {
            t.names.push(name);
            t.sources.push(Source::Values(values));
        }
        t
    }

    fn stored(&mut self, name: String, field: Field, start: usize, stride: usize) {
        self.names.push(name);
        self.sources.push(Source::Stored {
            field,
            start,
            stride,
        });
    }

    pub fn names(&self) -> &[String] {
        &self.names
    }

    pub fn rows(&self) -> usize {
        self.rows
    }

    /// Rows per block: [`BLOCK_VALUES`] values in all.
    fn block_rows(&self) -> usize {
        (BLOCK_VALUES / self.names.len().max(1)).clamp(1, FRAME_VALUES)
    }

    /// Rows `rows` of every column.
    fn block(&self, r: &StoredResult, rows: Range<usize>) -> Result<Vec<Vec<f64>>, CodecError> {
        self.sources
            .iter()
            .map(|s| match s {
                Source::Values(v) => Ok(v[rows.clone()].to_vec()),
                Source::Stored {
                    field,
                    start,
                    stride,
                } => {
                    if rows.is_empty() {
                        return Ok(vec![]);
                    }
                    let from = start + rows.start * stride;
                    let to = start + (rows.end - 1) * stride + 1;
                    let v = r.range(field, from..to)?;
                    Ok(v.into_iter().step_by(*stride).collect())
                }
            })
            .collect()
    }

    /// Calls `each` with every row, in order.
    fn for_each_row(
        &self,
        r: &StoredResult,
        mut each: impl FnMut(&[f64]) -> io::Result<()>,
    ) -> Result<(), RenderError> {
        let mut row = Vec::with_capacity(self.names.len());
        for b in blocks(0..self.rows, self.block_rows()) {
            let cols = self.block(r, b.clone())?;
            for i in 0..b.len() {
                row.clear();
                row.extend(cols.iter().map(|c| c[i]));
                each(&row)?;
            }
        }
        Ok(())
    }
}

/// A result as a table (see [`Table`]), narrowed.
pub fn to_table(kind: &str, r: &StoredResult, n: &Narrowing) -> Result<Table, RenderError> {
    if kind == super::kinds::activation_samples::KIND {
        return Ok(Table::from_columns(
            super::kinds::activation_samples::to_table(r, n)?,
        ));
    }
    match kind {
        "vectormap" | "vectormap_stats" => {
            let nd = direction_count(r);
            let stats = kind == "vectormap_stats";
            let muscles = strings(&r.meta[if stats { "shared_muscles" } else { "muscles" }]);
            let alphas = floats(&r.meta["alphas"]);
            let (mi, ai) = (n.muscle_indices(&muscles)?, n.alpha_indices(&alphas)?);
            let mut t = Table::new(nd);
            for (c, name) in ["x", "y", "z"].iter().enumerate() {
                t.stored(name.to_string(), Field::Directions, c, 3);
            }
            t.stored("lat_deg".into(), Field::LatDeg, 0, 1);
            t.stored("lon_deg".into(), Field::LonDeg, 0, 1);
            if stats {
                for s in Stat::BOTH {
                    let f = Field::StatMaxForce(s);
                    t.stored(f.key(), f, 0, 1);
                }
            } else {
                t.stored("max_force".into(), Field::MaxForce, 0, 1);
            }
            for m in mi {
                for &a in &ai {
                    for bound in Bound::BOTH {
                        let (field, start) = if stats {
                            let f = Field::StatBound(Stat::Mean, bound);
                            (f, (m * alphas.len() + a) * nd)
                        } else {
                            let muscle = muscles[m].clone();
                            (Field::Bound { bound, muscle }, a * nd)
                        };
                        let key = if stats {
                            field.key()
                        } else {
                            bound.name().into()
                        };
                        let name = format!("{key}_{}_{}", muscles[m], alphas[a]);
                        t.stored(name, field, start, 1);
                    }
                }
            }
            Ok(t)
        }
        "fiber_velocity" => Ok(Table::from_columns(fiber_velocity_table(&whole_json(
            kind, r, n,
        )?))),
        _ => Err(Invalid::one(
            "?format",
            format!("kind {kind} has no table form; use JSON"),
        )
        .into()),
    }
}

/// Per-interval statistics of a fibre-velocity Monte Carlo, as table columns.
const VELOCITY_MC_STATS: [&str; 8] = [
    "min",
    "max",
    "mean",
    "p05",
    "p95",
    "percentile_error_bound",
    "analytic_min",
    "analytic_max",
];

/// A (narrowed) `fiber_velocity` result JSON as a table, one row per interval:
/// `interval`, `time_s` (its midpoint), then per muscle `nominal_<muscle>` and,
/// with a Monte Carlo, `mc_<stat>_<muscle>` for each of [`VELOCITY_MC_STATS`]
/// (fibre lengths per second).
fn fiber_velocity_table(result: &Value) -> Vec<(String, Vec<f64>)> {
    let time = floats(&result["time_s"]);
    let mut cols = vec![
        (
            "interval".to_string(),
            (0..time.len()).map(|k| k as f64).collect(),
        ),
        ("time_s".to_string(), time),
    ];
    let muscles = strings(&result["muscles"]);
    for m in &muscles {
        cols.push((format!("nominal_{m}"), floats(&result["nominal"][m])));
    }
    for m in &muscles {
        let Some(mc) = result["monte_carlo"].get(m) else {
            continue;
        };
        for stat in VELOCITY_MC_STATS {
            cols.push((format!("mc_{stat}_{m}"), floats(&mc[stat])));
        }
    }
    cols
}

/// CSV with a header row; NaN as an empty cell.
pub fn write_csv(t: &Table, r: &StoredResult, w: &mut dyn Write) -> Result<(), RenderError> {
    writeln!(w, "{}", t.names.join(","))?;
    t.for_each_row(r, |row| {
        for (i, &x) in row.iter().enumerate() {
            if i > 0 {
                w.write_all(b",")?;
            }
            if x.is_finite() {
                // Display for f64 is the shortest string that round-trips.
                write!(w, "{x}")?;
            }
        }
        w.write_all(b"\n")
    })
}

/// The NPY v1.0 header of the float64 table (rows, columns).
fn table_npy_header(t: &Table) -> Vec<u8> {
    npy_header("<f8", &format!("({}, {})", t.rows, t.names.len()))
}

/// NPY v1.0: a C-order float64 array of shape (rows, columns).
pub fn write_npy(t: &Table, r: &StoredResult, w: &mut dyn Write) -> Result<(), RenderError> {
    w.write_all(&table_npy_header(t))?;
    let mut buf = Vec::with_capacity(t.names.len() * 8);
    t.for_each_row(r, |row| {
        buf.clear();
        for x in row {
            buf.extend_from_slice(&x.to_le_bytes());
        }
        w.write_all(&buf)
    })
}

/// An NPY v1.0 header: magic, header dict (`descr`, C order, `shape`) padded
/// with spaces to a multiple of 64 bytes and ending in a newline; the data follows.
fn npy_header(descr: &str, shape: &str) -> Vec<u8> {
    let mut header = format!("{{'descr': '{descr}', 'fortran_order': False, 'shape': {shape}, }}");
    let total = 10 + header.len() + 1;
    header.push_str(&" ".repeat((64 - total % 64) % 64));
    header.push('\n');
    let mut out = Vec::with_capacity(10 + header.len());
    out.extend_from_slice(b"\x93NUMPY\x01\x00");
    out.extend_from_slice(&(header.len() as u16).to_le_bytes());
    out.extend_from_slice(header.as_bytes());
    out
}

/// An NPY file held in memory.
fn npy(descr: &str, shape: &str, data: &[u8]) -> Vec<u8> {
    let mut out = npy_header(descr, shape);
    out.extend_from_slice(data);
    out
}

/// The column names as an NPY array of fixed-width Unicode strings (`<U{len}`:
/// UTF-32LE code points, zero-padded to the longest name).
fn names_npy(names: &[String]) -> Vec<u8> {
    let width = names
        .iter()
        .map(|c| c.chars().count())
        .max()
        .unwrap_or(0)
        .max(1);
    let mut data = Vec::with_capacity(names.len() * width * 4);
    for name in names {
        let chars: Vec<char> = name.chars().collect();
        for i in 0..width {
            let c = chars.get(i).map_or(0, |&c| c as u32);
            data.extend_from_slice(&c.to_le_bytes());
        }
    }
    npy(&format!("<U{width}"), &format!("({},)", names.len()), &data)
}

/// Largest NPZ archive written (ZIP without its 64-bit extension): 4 GiB - 1.
/// Job limits keep tables far below it (at most 50 million LPs, ~400 MB).
const MAX_NPZ_BYTES: usize = u32::MAX as usize;

/// A writer that only counts and checksums what passes through it.
struct Crc {
    hasher: crc32fast::Hasher,
    len: usize,
}

impl Write for Crc {
    fn write(&mut self, buf: &[u8]) -> io::Result<usize> {
        self.hasher.update(buf);
        self.len += buf.len();
        Ok(buf.len())
    }

    fn flush(&mut self) -> io::Result<()> {
        Ok(())
    }
}

/// NPZ (what `numpy.savez` writes, read by `numpy.load`): a ZIP archive of
/// stored (uncompressed) members `data.npy`, the float64 table as `write_npy`,
/// and `columns.npy`, its column names, so the names travel in the body. The
/// table is rendered twice, first for its CRC-32 (the local header precedes
/// the data), so the archive is streamed in bounded memory.
pub fn write_npz(t: &Table, r: &StoredResult, w: &mut dyn Write) -> Result<(), RenderError> {
    let data_len = table_npy_header(t).len() + t.rows * t.names.len() * 8;
    let names = names_npy(&t.names);
    let size = [("data.npy", data_len), ("columns.npy", names.len())]
        .iter()
        .map(|(n, len)| 76 + 2 * n.len() + len)
        .sum::<usize>()
        + 22;
    if size > MAX_NPZ_BYTES {
        return Err(Invalid::one(
            "?format",
            format!(
                "the NPZ archive would exceed {MAX_NPZ_BYTES} bytes; narrow it with ?muscles= or ?alphas="
            ),
        )
        .into());
    }
    let mut crc = Crc {
        hasher: crc32fast::Hasher::new(),
        len: 0,
    };
    write_npy(t, r, &mut crc)?;
    let data_crc = (crc.hasher.finalize(), crc.len as u32);
    let members: [(&str, (u32, u32)); 2] = [
        ("data.npy", data_crc),
        ("columns.npy", (crc32fast::hash(&names), names.len() as u32)),
    ];
    // ZIP (APPNOTE 6.3): local header + data per member, central directory, end record.
    // DOS time 00:00, date 1980-01-01: archives of equal tables are equal bytes.
    let (time, date) = (0u16, (1 << 5) | 1);
    let mut written = 0usize;
    let mut central = Vec::new();
    for (name, (crc, len)) in members {
        let offset = written as u32;
        let fixed = |sig: u32, central: bool| {
            let mut h = Vec::with_capacity(46);
            h.extend_from_slice(&sig.to_le_bytes());
            if central {
                h.extend_from_slice(&20u16.to_le_bytes()); // version made by
            }
            for v in [20u16, 0, 0, time, date] {
                h.extend_from_slice(&v.to_le_bytes()); // needed, flags, stored, time, date
            }
            for v in [crc, len, len] {
                h.extend_from_slice(&v.to_le_bytes());
            }
            h.extend_from_slice(&(name.len() as u16).to_le_bytes());
            h.extend_from_slice(&0u16.to_le_bytes()); // extra field length
            h
        };
        let local = fixed(0x0403_4b50, false);
        w.write_all(&local)?;
        w.write_all(name.as_bytes())?;
        if name == "data.npy" {
            write_npy(t, r, w)?;
        } else {
            w.write_all(&names)?;
        }
        written += local.len() + name.len() + len as usize;
        central.extend(fixed(0x0201_4b50, true));
        // Comment length, disk, internal and external attributes, local offset.
        for v in [0u16, 0, 0] {
            central.extend_from_slice(&v.to_le_bytes());
        }
        central.extend_from_slice(&0u32.to_le_bytes());
        central.extend_from_slice(&offset.to_le_bytes());
        central.extend_from_slice(name.as_bytes());
    }
    let (cd_offset, cd_len) = (written as u32, central.len() as u32);
    w.write_all(&central)?;
    let mut end = Vec::with_capacity(22);
    end.extend_from_slice(&0x0605_4b50u32.to_le_bytes());
    let n = members.len() as u16;
    for v in [0u16, 0, n, n] {
        end.extend_from_slice(&v.to_le_bytes());
    }
    end.extend_from_slice(&cd_len.to_le_bytes());
    end.extend_from_slice(&cd_offset.to_le_bytes());
    end.extend_from_slice(&0u16.to_le_bytes()); // comment length
    w.write_all(&end)?;
    Ok(())
}
