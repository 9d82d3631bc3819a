//! Rendering stored results on demand: JSON (API.md shapes), CSV and NPY tables,
//! narrowed by `?muscles=` and `?alphas=`.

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

/// The provenance block, with the narrowing applied noted.
fn provenance(r: &StoredResult) -> Value {
    let mut p = r.meta.get("provenance").cloned().unwrap_or(json!({}));
    for key in ["solver", "lp_count", "fallbacks"] {
        if let Some(v) = r.meta.get(key) {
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
        super::activation_samples::KIND => super::activation_samples::to_json(r, n),
        // Small results are stored whole in the header.
        _ => Ok(serde_json::to_vec(&whole_json(kind, r, n)?).expect("value serialises")),
    }
}

/// A result stored whole, narrowed where its kind allows (`fiber_velocity` by muscles).
fn whole_json(kind: &str, r: &StoredResult, n: &Narrowing) -> Result<Value, RenderError> {
    let result = &r.meta["result"];
    if n.alphas.is_some() {
        return Err(Invalid::one("?alphas", format!("{kind} results have no alphas")).into());
    }
    match (&n.muscles, kind) {
        (None, _) => Ok(result.clone()),
        (Some(m), "fiber_velocity") => crate::velocity::narrow_json(result, m)
            .map_err(|e| Invalid::one("?muscles", e.to_string()).into()),
        (Some(_), _) => Err(Invalid::one(
            "?muscles",
            format!("{kind} results cannot be narrowed by muscle"),
        )
        .into()),
    }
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
    if kind == super::activation_samples::KIND {
        return super::activation_samples::to_table(r, n);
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
    let mut header = format!(
        "{{'descr': '<f8', 'fortran_order': False, 'shape': ({rows}, {}), }}",
        cols.len()
    );
    // Pad so that magic + version + len + header is a multiple of 64, ending in \n.
    let total = 10 + header.len() + 1;
    header.push_str(&" ".repeat((64 - total % 64) % 64));
    header.push('\n');
    let mut out = Vec::with_capacity(10 + header.len() + rows * cols.len() * 8);
    out.extend_from_slice(b"\x93NUMPY\x01\x00");
    out.extend_from_slice(&(header.len() as u16).to_le_bytes());
    out.extend_from_slice(header.as_bytes());
    for k in 0..rows {
        for c in cols {
            out.extend_from_slice(&c.1[k].to_le_bytes());
        }
    }
    out
}
