//! Rendering stored results on demand: JSON (API.md shapes), CSV and NPY tables
//! (one row per direction, or per interval for fibre velocities), narrowed by
//! `?muscles=` and `?alphas=`.

use std::io::Write;

use serde::Serialize;
use serde_json::{Value, json};

use crate::model::fields::{FieldError, Invalid};
use crate::store::codec::{CodecError, StoredResult};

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

/// A JSON object written field by field (large arrays are serialised straight
/// into the buffer, never through `serde_json::Value`).
struct JsonObject {
    buf: Vec<u8>,
    empty: bool,
}

impl JsonObject {
    fn new() -> Self {
        JsonObject {
            buf: b"{".to_vec(),
            empty: true,
        }
    }

    fn field(&mut self, key: &str, value: &impl Serialize) {
        if !self.empty {
            self.buf.push(b',');
        }
        self.empty = false;
        serde_json::to_writer(&mut self.buf, key).expect("write to Vec");
        self.buf.push(b':');
        serde_json::to_writer(&mut self.buf, value).expect("write to Vec");
    }

    fn finish(mut self) -> Vec<u8> {
        self.buf.push(b'}');
        self.buf
    }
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

fn rows(data: &[f64], cols: usize) -> Vec<&[f64]> {
    if cols == 0 {
        vec![]
    } else {
        data.chunks(cols).collect()
    }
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

/// JSON for a stored result of `kind`.
pub fn to_json(kind: &str, r: &StoredResult, n: &Narrowing) -> Result<Vec<u8>, RenderError> {
    match kind {
        "vectormap" => vectormap_json(r, n),
        "vectormap_stats" => stats_json(r, n),
        super::kinds::activation_samples::KIND => super::kinds::activation_samples::to_json(r, n),
        // Small results are stored whole in the header.
        _ => Ok(serde_json::to_vec(&whole_json(kind, r, n)?).expect("value serialises")),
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

fn vectormap_json(r: &StoredResult, n: &Narrowing) -> Result<Vec<u8>, RenderError> {
    let muscles = strings(&r.meta["muscles"]);
    let alphas = floats(&r.meta["alphas"]);
    let mi = n.muscle_indices(&muscles)?;
    let ai = n.alpha_indices(&alphas)?;
    let act_names = strings(&r.meta["activation_muscles"]);
    let mut o = JsonObject::new();
    o.field("model", &r.meta["model"]);
    o.field("directions", &rows(&r.array("directions")?, 3));
    o.field("lat_deg", &r.array("lat_deg")?);
    o.field("lon_deg", &r.array("lon_deg")?);
    o.field("max_force", &r.array("max_force")?);
    // Results computed before c_min and per-alpha statuses have neither.
    if r.has("min_force") {
        o.field("min_force", &r.array("min_force")?);
    }
    // Narrowed: only the selected muscles' columns, named in `activation_muscles`.
    let act_cols: Vec<usize> = match &n.muscles {
        None => (0..act_names.len()).collect(),
        Some(want) => want
            .iter()
            .filter_map(|m| act_names.iter().position(|a| a == m))
            .collect(),
    };
    let columns: Vec<Vec<f64>> = act_cols
        .iter()
        .map(|&j| r.array(&format!("activation/{}", act_names[j])))
        .collect::<Result<_, _>>()?;
    let n_dirs = r.shape("max_force").map_or(0, |s| s[0]);
    let act_rows: Vec<Vec<f64>> = (0..n_dirs)
        .map(|k| columns.iter().map(|c| c[k]).collect())
        .collect();
    o.field(
        "activation_muscles",
        &act_cols.iter().map(|&j| &act_names[j]).collect::<Vec<_>>(),
    );
    o.field("activation_at_max", &act_rows);
    o.field("width_at_max", &r.array("width_at_max")?);
    o.field("status", &status_names(&r.array("status")?));
    o.field("alphas", &ai.iter().map(|&i| alphas[i]).collect::<Vec<_>>());
    if r.has("alpha_status") {
        let alpha_status = r.array("alpha_status")?;
        let series: Vec<Vec<&str>> = ai
            .iter()
            .map(|&a| status_names(&alpha_status[a * n_dirs..(a + 1) * n_dirs]))
            .collect();
        o.field("alpha_status", &series);
    }
    let mut bounds = JsonObject::new();
    for &m in &mi {
        let name = &muscles[m];
        let lower = r.array(&format!("lower/{name}"))?;
        let upper = r.array(&format!("upper/{name}"))?;
        let nd = lower.len() / alphas.len().max(1);
        let pick = |v: &[f64]| -> Vec<Vec<f64>> {
            ai.iter()
                .map(|&a| v[a * nd..(a + 1) * nd].to_vec())
                .collect()
        };
        let mut b = JsonObject::new();
        b.field("lower", &pick(&lower));
        b.field("upper", &pick(&upper));
        for key in ["lower", "upper"] {
            if r.has(&format!("curve/{key}/{name}")) {
                b.field(&format!("{key}_curve"), &curves(r, key, name)?);
            }
        }
        bounds.field(name, &RawJson(b.finish()));
    }
    o.field("bounds", &RawJson(bounds.finish()));
    for key in ["alpha_min", "curve_failures"] {
        if let Some(v) = r.meta.get(key) {
            o.field(key, v);
        }
    }
    o.field("provenance", &provenance(r));
    Ok(o.finish())
}

/// One muscle's exact curves: per direction, its breakpoints [[alpha, value], ...].
fn curves(r: &StoredResult, key: &str, name: &str) -> Result<Vec<Vec<[f64; 2]>>, RenderError> {
    let points = r.array(&format!("curve/{key}/{name}"))?;
    let offsets = r.array(&format!("curve/{key}_offsets/{name}"))?;
    Ok(offsets
        .windows(2)
        .map(|w| {
            let (from, to) = (w[0] as usize, w[1] as usize);
            (from..to)
                .map(|i| [points[2 * i], points[2 * i + 1]])
                .collect()
        })
        .collect())
}

fn stats_json(r: &StoredResult, n: &Narrowing) -> Result<Vec<u8>, RenderError> {
    let muscles = strings(&r.meta["shared_muscles"]);
    let alphas = floats(&r.meta["alphas"]);
    let mi = n.muscle_indices(&muscles)?;
    let ai = n.alpha_indices(&alphas)?;
    let models = strings(&r.meta["models"]);
    let mut o = JsonObject::new();
    o.field("models", &models);
    o.field("directions", &rows(&r.array("directions")?, 3));
    o.field("lat_deg", &r.array("lat_deg")?);
    o.field("lon_deg", &r.array("lon_deg")?);
    o.field("mean_max_force", &r.array("mean_max_force")?);
    o.field("sd_max_force", &r.array("sd_max_force")?);
    let per_model: Vec<Value> = (0..models.len())
        .map(|i| {
            Ok(
                json!({"model": models[i], "max_force": r.array(&format!("model{i}/max_force"))?,
                      "status": status_names(&r.array(&format!("model{i}/status"))?)}),
            )
        })
        .collect::<Result<_, CodecError>>()?;
    o.field("per_model", &per_model);
    // Every muscle with bound statistics, even when `?muscles=` narrows `bounds`,
    // so a client can offer them without downloading any bounds.
    o.field("shared_muscles", &muscles);
    o.field("alphas", &ai.iter().map(|&i| alphas[i]).collect::<Vec<_>>());
    let nd = r.array("lat_deg")?.len();
    let mut bounds = JsonObject::new();
    let arrays = ["mean_lower", "sd_lower", "mean_upper", "sd_upper"].map(|k| r.array(k));
    let arrays: Vec<Vec<f64>> = arrays.into_iter().collect::<Result<_, _>>()?;
    for &m in &mi {
        let mut b = JsonObject::new();
        for (k, key) in ["mean_lower", "sd_lower", "mean_upper", "sd_upper"]
            .iter()
            .enumerate()
        {
            let series: Vec<&[f64]> = ai
                .iter()
                .map(|&a| {
                    let start = (m * alphas.len() + a) * nd;
                    &arrays[k][start..start + nd]
                })
                .collect();
            b.field(key, &series);
        }
        bounds.field(&muscles[m], &RawJson(b.finish()));
    }
    o.field("bounds", &RawJson(bounds.finish()));
    o.field("provenance", &provenance(r));
    Ok(o.finish())
}

fn status_names(codes: &[f64]) -> Vec<&'static str> {
    codes
        .iter()
        .map(|c| match *c as u8 {
            0 => "ok",
            1 => "infeasible",
            2 => "unbounded",
            _ => "failed",
        })
        .collect()
}

/// Already-serialised JSON, written verbatim.
struct RawJson(Vec<u8>);

impl Serialize for RawJson {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        let raw: &serde_json::value::RawValue =
            serde_json::from_slice(&self.0).map_err(serde::ser::Error::custom)?;
        raw.serialize(s)
    }
}

/// A result as a table: named columns of equal length (one row per direction or interval).
pub fn to_table(
    kind: &str,
    r: &StoredResult,
    n: &Narrowing,
) -> Result<Vec<(String, Vec<f64>)>, RenderError> {
    if kind == super::kinds::activation_samples::KIND {
        return super::kinds::activation_samples::to_table(r, n);
    }
    let mut cols: Vec<(String, Vec<f64>)> = vec![];
    match kind {
        "vectormap" | "vectormap_stats" => {
            let xyz = r.array("directions")?;
            for (c, name) in ["x", "y", "z"].iter().enumerate() {
                cols.push((
                    name.to_string(),
                    xyz.iter().skip(c).step_by(3).copied().collect(),
                ));
            }
            cols.push(("lat_deg".into(), r.array("lat_deg")?));
            cols.push(("lon_deg".into(), r.array("lon_deg")?));
            let (mkey, lo, hi) = if kind == "vectormap" {
                cols.push(("max_force".into(), r.array("max_force")?));
                ("muscles", "lower", "upper")
            } else {
                cols.push(("mean_max_force".into(), r.array("mean_max_force")?));
                cols.push(("sd_max_force".into(), r.array("sd_max_force")?));
                ("shared_muscles", "mean_lower", "mean_upper")
            };
            let muscles = strings(&r.meta[mkey]);
            let alphas = floats(&r.meta["alphas"]);
            let nd = cols[0].1.len();
            for m in n.muscle_indices(&muscles)? {
                for a in n.alpha_indices(&alphas)? {
                    for key in [lo, hi] {
                        let data = if kind == "vectormap" {
                            let v = r.array(&format!("{key}/{}", muscles[m]))?;
                            v[a * nd..(a + 1) * nd].to_vec()
                        } else {
                            let v = r.array(key)?;
                            let start = (m * alphas.len() + a) * nd;
                            v[start..start + nd].to_vec()
                        };
                        cols.push((format!("{key}_{}_{}", muscles[m], alphas[a]), data));
                    }
                }
            }
        }
        "fiber_velocity" => cols = fiber_velocity_table(&whole_json(kind, r, n)?),
        _ => {
            return Err(Invalid::one(
                "?format",
                format!("kind {kind} has no table form; use JSON"),
            )
            .into());
        }
    }
    Ok(cols)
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
pub fn to_csv(cols: &[(String, Vec<f64>)]) -> Vec<u8> {
    let mut out = Vec::new();
    let names: Vec<&str> = cols.iter().map(|c| c.0.as_str()).collect();
    writeln!(out, "{}", names.join(",")).expect("Vec write");
    let rows = cols.first().map_or(0, |c| c.1.len());
    for k in 0..rows {
        for (i, c) in cols.iter().enumerate() {
            if i > 0 {
                out.push(b',');
            }
            let x = c.1[k];
            if x.is_finite() {
                // Display for f64 is the shortest string that round-trips.
                write!(out, "{x}").expect("Vec write");
            }
        }
        out.push(b'\n');
    }
    out
}

/// NPY v1.0: a C-order float64 array of shape (rows, columns).
pub fn to_npy(cols: &[(String, Vec<f64>)]) -> Vec<u8> {
    let rows = cols.first().map_or(0, |c| c.1.len());
    let mut data = Vec::with_capacity(rows * cols.len() * 8);
    for k in 0..rows {
        for c in cols {
            data.extend_from_slice(&c.1[k].to_le_bytes());
        }
    }
    npy("<f8", &format!("({rows}, {})", cols.len()), &data)
}

/// An NPY v1.0 file: magic, header dict (`descr`, C order, `shape`) padded with
/// spaces to a multiple of 64 bytes and ending in a newline, then `data`.
fn npy(descr: &str, shape: &str, data: &[u8]) -> Vec<u8> {
    let mut header = format!("{{'descr': '{descr}', 'fortran_order': False, 'shape': {shape}, }}");
    let total = 10 + header.len() + 1;
    header.push_str(&" ".repeat((64 - total % 64) % 64));
    header.push('\n');
    let mut out = Vec::with_capacity(10 + header.len() + data.len());
    out.extend_from_slice(b"\x93NUMPY\x01\x00");
    out.extend_from_slice(&(header.len() as u16).to_le_bytes());
    out.extend_from_slice(header.as_bytes());
    out.extend_from_slice(data);
    out
}

/// The column names as an NPY array of fixed-width Unicode strings (`<U{len}`:
/// UTF-32LE code points, zero-padded to the longest name).
fn names_npy(cols: &[(String, Vec<f64>)]) -> Vec<u8> {
    let width = cols
        .iter()
        .map(|c| c.0.chars().count())
        .max()
        .unwrap_or(0)
        .max(1);
    let mut data = Vec::with_capacity(cols.len() * width * 4);
    for (name, _) in cols {
        let chars: Vec<char> = name.chars().collect();
        for i in 0..width {
            let c = chars.get(i).map_or(0, |&c| c as u32);
            data.extend_from_slice(&c.to_le_bytes());
        }
    }
    npy(&format!("<U{width}"), &format!("({},)", cols.len()), &data)
}

/// Largest NPZ archive written (ZIP without its 64-bit extension): 4 GiB - 1.
/// Job limits keep tables far below it (at most 50 million LPs, ~400 MB).
const MAX_NPZ_BYTES: usize = u32::MAX as usize;

/// NPZ (what `numpy.savez` writes, read by `numpy.load`): a ZIP archive of
/// stored (uncompressed) members `data.npy`, the float64 table as `to_npy`, and
/// `columns.npy`, its column names, so the names travel in the body.
pub fn to_npz(cols: &[(String, Vec<f64>)]) -> Result<Vec<u8>, Invalid> {
    let members = [("data.npy", to_npy(cols)), ("columns.npy", names_npy(cols))];
    let size: usize = members
        .iter()
        .map(|(n, d)| 76 + 2 * n.len() + d.len())
        .sum::<usize>()
        + 22;
    if size > MAX_NPZ_BYTES {
        return Err(Invalid::one(
            "?format",
            format!(
                "the NPZ archive would exceed {MAX_NPZ_BYTES} bytes; narrow it with ?muscles= or ?alphas="
            ),
        ));
    }
    // ZIP (APPNOTE 6.3): local header + data per member, central directory, end record.
    // DOS time 00:00, date 1980-01-01: archives of equal tables are equal bytes.
    let (time, date) = (0u16, (1 << 5) | 1);
    let mut out = Vec::with_capacity(size);
    let mut central = Vec::new();
    for (name, data) in &members {
        let (offset, crc, len) = (out.len() as u32, crc32fast::hash(data), data.len() as u32);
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
        out.extend(fixed(0x0403_4b50, false));
        out.extend_from_slice(name.as_bytes());
        out.extend_from_slice(data);
        central.extend(fixed(0x0201_4b50, true));
        // Comment length, disk, internal and external attributes, local offset.
        for v in [0u16, 0, 0] {
            central.extend_from_slice(&v.to_le_bytes());
        }
        central.extend_from_slice(&0u32.to_le_bytes());
        central.extend_from_slice(&offset.to_le_bytes());
        central.extend_from_slice(name.as_bytes());
    }
    let (cd_offset, cd_len) = (out.len() as u32, central.len() as u32);
    out.extend(central);
    out.extend_from_slice(&0x0605_4b50u32.to_le_bytes());
    let n = members.len() as u16;
    for v in [0u16, 0, n, n] {
        out.extend_from_slice(&v.to_le_bytes());
    }
    out.extend_from_slice(&cd_len.to_le_bytes());
    out.extend_from_slice(&cd_offset.to_le_bytes());
    out.extend_from_slice(&0u16.to_le_bytes()); // comment length
    Ok(out)
}
