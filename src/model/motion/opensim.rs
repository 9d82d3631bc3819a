//! OpenSim `.mot`/`.sto` text files: a header up to `endheader`, a line of
//! column labels containing `time`, one row of numbers per frame. Read here
//! for motions (every non-time column a dof), for MuscleAnalysis moment-arm
//! files and, through [`read_table`], for inverse-dynamics tasks. Errors name
//! the line and column (path `line L` or `line L, column NAME`, lines counted
//! from 1).

use nalgebra::DMatrix;

use super::super::fields::{Invalid, Reader, check_unique, name_problem};
use super::super::limb::MAX_DOFS;
use super::{
    AngleUnit, MAX_MOMENT_ARM_VALUES, MAX_OPENSIM_BYTES, MAX_POSTURES, Motion, MuscleColumns,
    Timing, check_increasing,
};

/// The text of an uploaded OpenSim file: at most [`MAX_OPENSIM_BYTES`], UTF-8.
pub(crate) fn text_of(bytes: &[u8]) -> Result<&str, Invalid> {
    if bytes.len() > MAX_OPENSIM_BYTES {
        return Err(Invalid::one(
            "",
            format!("file larger than {MAX_OPENSIM_BYTES} bytes"),
        ));
    }
    std::str::from_utf8(bytes).map_err(|e| {
        Invalid::one(
            "",
            format!(
                "neither JSON nor UTF-8 text (invalid byte at offset {})",
                e.valid_up_to()
            ),
        )
    })
}

/// What a reader of an OpenSim table requires of it.
pub(crate) struct Spec {
    /// What the non-time columns hold, for messages ("joint-angle").
    pub what: &'static str,
    /// Most non-time columns.
    pub max_columns: usize,
    /// Fewest rows, what a row is and why so many (for the message).
    pub min_rows: usize,
    pub row_noun: &'static str,
    pub min_rows_why: &'static str,
    /// Whether the header must say `inDegrees=yes|no`.
    pub require_in_degrees: bool,
}

/// An OpenSim table as read.
pub(crate) struct Table {
    /// The header's first line without `=`.
    pub name: Option<String>,
    pub in_degrees: Option<bool>,
    /// The non-time columns: (error path of the label, label), in file order.
    pub columns: Vec<(String, String)>,
    /// One time per row (s), strictly increasing.
    pub times: Vec<f64>,
    /// One value per non-time column per row.
    pub rows: Vec<Vec<f64>>,
}

/// Reads an OpenSim table: header (`nRows`/`nColumns` checked when present),
/// labels, rows of finite numbers (tab- or space-separated) at strictly
/// increasing times.
pub(crate) fn read_table(text: &str, spec: &Spec) -> Result<Table, Invalid> {
    let mut r = Reader::new();
    let lines: Vec<&str> = text.lines().collect();
    let Some(end) = lines
        .iter()
        .position(|l| l.trim().eq_ignore_ascii_case("endheader"))
    else {
        return Err(Invalid::one(
            "line 1",
            "no `endheader` line: an OpenSim .mot/.sto file starts with a header ending in `endheader`",
        ));
    };
    let OpensimHeader {
        name,
        in_degrees,
        n_rows,
        n_cols,
    } = read_opensim_header(&mut r, &lines[..end]);
    if in_degrees.is_none() && spec.require_in_degrees {
        r.error(
            format!("line {}", end + 1),
            "the header has no inDegrees=yes|no line; add one so the angle unit is unambiguous",
        );
    }
    // Column labels: first non-blank line after endheader.
    let mut idx = end + 1;
    while idx < lines.len() && lines[idx].trim().is_empty() {
        idx += 1;
    }
    let Some(label_line) = lines.get(idx) else {
        r.error(
            format!("line {}", end + 1),
            "no column labels after endheader",
        );
        return Err(r.finish(()).unwrap_err());
    };
    let label_no = idx + 1;
    let labels = opensim_labels(label_line);
    let Some(time_col) = labels.iter().position(|l| l.eq_ignore_ascii_case("time")) else {
        r.error(
            format!("line {label_no}"),
            format!("no `time` column among the labels {labels:?}"),
        );
        return Err(r.finish(()).unwrap_err());
    };
    let columns = check_opensim_columns(&mut r, &labels, time_col, label_no, n_cols, spec);
    if r.has_errors() {
        return Err(r.finish(()).unwrap_err());
    }

    let (times, rows, time_lines) = read_opensim_rows(&mut r, &lines, idx + 1, &labels, time_col);
    if let Some((nr, at)) = n_rows
        && nr != times.len()
        && !r.has_errors()
    {
        r.error(
            format!("line {at}"),
            format!("nRows={nr} but the file has {} data rows", times.len()),
        );
    }
    if times.len() < spec.min_rows && !r.has_errors() {
        r.error(
            format!("line {}", label_no + 1),
            format!(
                "expected at least {} {} ({}), found {}",
                spec.min_rows,
                spec.row_noun,
                spec.min_rows_why,
                times.len()
            ),
        );
    }
    let labels_time = labels[time_col].clone();
    if !r.has_errors() {
        check_increasing(&mut r, &times, |k| {
            format!("line {}, column {labels_time}", time_lines[k])
        });
    }
    r.finish(Table {
        name,
        in_degrees,
        columns,
        times,
        rows,
    })
}

impl Motion {
    /// Parses an OpenSim motion/storage file (`.mot`, `.sto`) with
    /// `inDegrees=yes|no` in its header and at least 2 rows: every non-time
    /// column becomes a dof.
    pub fn from_opensim(text: &str) -> Result<Self, Invalid> {
        let t = read_table(
            text,
            &Spec {
                what: "joint-angle",
                max_columns: MAX_DOFS,
                min_rows: 2,
                row_noun: "postures",
                min_rows_why: "velocities need an interval",
                require_in_degrees: true,
            },
        )?;
        Ok(Motion {
            name: t.name.unwrap_or_else(|| "opensim-motion".to_string()),
            source: Some("OpenSim motion file".to_string()),
            dofs: t.columns.into_iter().map(|(_, n)| n).collect(),
            timing: Timing::Times(t.times),
            unit: if t.in_degrees == Some(false) {
                AngleUnit::Radians
            } else {
                AngleUnit::Degrees
            },
            angles: t.rows,
            muscles: None,
            endpoint_jacobians: None,
            conversion: None,
        })
    }

    /// Attaches posture-dependent moment arms from OpenSim MuscleAnalysis output:
    /// one `.sto` per coordinate (`<name>_MomentArm_<coordinate>.sto`), given as
    /// (coordinate, file text), with a `time` column and one column per muscle
    /// (metres; values are used as written). Every dof of the motion needs a file;
    /// all files must list the same muscles and the motion's times (to 1e-9 s).
    /// Errors name `moment_arm_files/<coordinate>` and the file's line/column.
    pub fn attach_opensim_moment_arms(
        &mut self,
        files: &[(String, String)],
    ) -> Result<(), Invalid> {
        let mut r = Reader::new();
        let p = self.n_postures();
        let mut tables: Vec<Option<Motion>> = vec![None; self.dofs.len()];
        for (coord, text) in files {
            let at = format!("moment_arm_files/{coord}");
            let Some(i) = self.dofs.iter().position(|d| d == coord) else {
                r.error(
                    &at,
                    format!(
                        "coordinate {coord:?} is not a dof of the motion ({})",
                        self.dofs.join(", ")
                    ),
                );
                continue;
            };
            match Motion::from_opensim(text) {
                Err(Invalid(errs)) => {
                    for e in errs {
                        r.error(format!("{at}: {}", e.path), e.message);
                    }
                }
                Ok(t) if t.n_postures() != p => r.error(
                    &at,
                    format!(
                        "expected {p} rows (the motion's postures), found {}",
                        t.n_postures()
                    ),
                ),
                Ok(t) => {
                    if let Some(k) = (0..p).find(|&k| {
                        (t.time(k) - self.time(k)).abs() > 1e-9 * self.time(k).abs().max(1.0)
                    }) {
                        r.error(
                            &at,
                            format!(
                                "row {} has time {} but the motion's posture {k} is at {}",
                                k + 1,
                                t.time(k),
                                self.time(k)
                            ),
                        );
                    } else if tables[i].is_some() {
                        r.error(&at, "a second file for this coordinate");
                    } else {
                        tables[i] = Some(t);
                    }
                }
            }
        }
        for (i, t) in tables.iter().enumerate() {
            if t.is_none() && !r.has_errors() {
                r.error(
                    format!("moment_arm_files/{}", self.dofs[i]),
                    "missing: every dof of the motion needs a moment-arm file",
                );
            }
        }
        if r.has_errors() {
            return Err(r.finish(()).unwrap_err());
        }
        let tables: Vec<Motion> = tables.into_iter().flatten().collect();
        let muscles = tables[0].dofs.clone();
        let cols: Vec<Vec<usize>> = tables
            .iter()
            .map(|t| {
                muscles
                    .iter()
                    .filter_map(|m| t.dofs.iter().position(|x| x == m))
                    .collect()
            })
            .collect();
        // `tables` is in dof order: every dof has exactly one file.
        for (i, (t, c)) in tables.iter().zip(&cols).enumerate() {
            if c.len() != muscles.len() || t.dofs.len() != muscles.len() {
                r.error(
                    format!("moment_arm_files/{}", self.dofs[i]),
                    format!(
                        "expected the same muscle columns as the first file ({})",
                        muscles.join(", ")
                    ),
                );
            }
        }
        if r.has_errors() {
            return Err(r.finish(()).unwrap_err());
        }
        let (m, n) = (self.dofs.len(), muscles.len());
        if p.saturating_mul(m).saturating_mul(n) > MAX_MOMENT_ARM_VALUES {
            return Err(Invalid::one(
                "moment_arm_files",
                format!(
                    "postures x dofs x muscles exceeds the limit of {MAX_MOMENT_ARM_VALUES} values"
                ),
            ));
        }
        let matrices = (0..p)
            .map(|k| DMatrix::from_fn(m, n, |i, j| tables[i].angles[k][cols[i][j]]))
            .collect();
        match &mut self.muscles {
            None => {
                self.muscles = Some(MuscleColumns {
                    muscles,
                    moment_arms: Some(matrices),
                    ..MuscleColumns::default()
                })
            }
            Some(c) if c.muscles == muscles => c.moment_arms = Some(matrices),
            Some(c) => {
                return Err(Invalid::one(
                    "moment_arm_files",
                    format!(
                        "the files' muscles ({}) are not the motion's muscle columns ({})",
                        muscles.join(", "),
                        c.muscles.join(", ")
                    ),
                ));
            }
        }
        Ok(())
    }
}

/// What an OpenSim file's header says (the lines before `endheader`).
struct OpensimHeader {
    /// The first line without `=`.
    name: Option<String>,
    in_degrees: Option<bool>,
    /// `nRows` and `nColumns`, each with its line number.
    n_rows: Option<(usize, usize)>,
    n_cols: Option<(usize, usize)>,
}

/// Reads the header lines of an OpenSim file; errors name their line.
fn read_opensim_header(r: &mut Reader, header: &[&str]) -> OpensimHeader {
    let mut name = None;
    let mut in_degrees = None;
    let (mut n_rows, mut n_cols) = (None, None);
    for (i, line) in header.iter().enumerate() {
        let line = line.trim();
        let path = format!("line {}", i + 1);
        match line.split_once('=') {
            Some((k, v)) => {
                let (k, v) = (k.trim(), v.trim());
                if k.eq_ignore_ascii_case("inDegrees") {
                    match v.to_ascii_lowercase().as_str() {
                        "yes" => in_degrees = Some(true),
                        "no" => in_degrees = Some(false),
                        _ => r.error(
                            path,
                            format!("expected inDegrees=yes or inDegrees=no, found {v:?}"),
                        ),
                    }
                } else if k.eq_ignore_ascii_case("nRows") || k.eq_ignore_ascii_case("nColumns") {
                    match v.parse::<usize>() {
                        Ok(x) if k.eq_ignore_ascii_case("nRows") => n_rows = Some((x, i + 1)),
                        Ok(x) => n_cols = Some((x, i + 1)),
                        Err(_) => r.error(path, format!("expected {k}=<integer>, found {v:?}")),
                    }
                }
            }
            // The JSON form's name rules hold here too, so the canonical JSON
            // of a parsed file is itself a valid motion.
            None if name.is_none() && !line.is_empty() => {
                if let Some(problem) = name_problem(line) {
                    r.error(path, problem);
                }
                name = Some(line.to_string());
            }
            None => {}
        }
    }
    OpensimHeader {
        name,
        in_degrees,
        n_rows,
        n_cols,
    }
}

/// The column labels of an OpenSim file: tab-separated when the line has a tab
/// (labels may hold spaces), else whitespace-separated.
fn opensim_labels(line: &str) -> Vec<String> {
    let labels: Vec<String> = if line.contains('\t') {
        line.split('\t').map(|s| s.trim().to_string()).collect()
    } else {
        line.split_whitespace().map(str::to_string).collect()
    };
    // A trailing tab leaves an empty label; drop trailing empties only.
    let mut labels = labels;
    while labels.last().is_some_and(|s| s.is_empty()) {
        labels.pop();
    }
    labels
}

/// The data columns of an OpenSim file (all but `time_col`), as (error path,
/// name); checks the labels, their number and `nColumns` (value, line).
fn check_opensim_columns(
    r: &mut Reader,
    labels: &[String],
    time_col: usize,
    label_no: usize,
    n_cols: Option<(usize, usize)>,
    spec: &Spec,
) -> Vec<(String, String)> {
    let (what, max) = (spec.what, spec.max_columns);
    let mut named = Vec::new();
    for (c, l) in labels.iter().enumerate() {
        if l.is_empty() {
            r.error(
                format!("line {label_no}, column {}", c + 1),
                "empty column label",
            );
        } else if let Some(problem) = name_problem(l) {
            r.error(
                format!("line {label_no}, column {}", c + 1),
                format!("column label: {problem}"),
            );
        } else if c != time_col {
            named.push((format!("line {label_no}, column {l}"), l.clone()));
        }
    }
    check_unique(r, &named, "column");
    if named.is_empty() {
        r.error(
            format!("line {label_no}"),
            format!("no {what} columns besides time"),
        );
    }
    if named.len() > max {
        r.error(
            format!("line {label_no}"),
            format!(
                "at most {max} {what} columns are accepted, found {}",
                named.len()
            ),
        );
    }
    if let Some((nc, at)) = n_cols
        && nc != labels.len()
    {
        r.error(
            format!("line {at}"),
            format!(
                "nColumns={nc} but line {label_no} has {} column labels",
                labels.len()
            ),
        );
    }
    named
}

/// The data rows of an OpenSim file from line index `first`: the time and the
/// angles of each, and each row's line number; errors name line and column.
fn read_opensim_rows(
    r: &mut Reader,
    lines: &[&str],
    first: usize,
    labels: &[String],
    time_col: usize,
) -> (Vec<f64>, Vec<Vec<f64>>, Vec<usize>) {
    let ncol = labels.len();
    let mut times = Vec::new();
    let mut angles = Vec::new();
    let mut time_lines = Vec::new();
    for (i, line) in lines.iter().enumerate().skip(first) {
        if line.trim().is_empty() {
            continue;
        }
        let fields: Vec<&str> = line.split_whitespace().collect();
        if fields.len() != ncol {
            r.error(
                format!("line {}", i + 1),
                format!(
                    "expected {ncol} values (one per column label), found {}",
                    fields.len()
                ),
            );
            continue;
        }
        if times.len() >= MAX_POSTURES {
            r.error(
                format!("line {}", i + 1),
                format!("at most {MAX_POSTURES} postures (rows) are accepted"),
            );
            break;
        }
        let mut row = Vec::with_capacity(ncol - 1);
        let mut t = f64::NAN;
        for (c, f) in fields.iter().enumerate() {
            let x = match f.parse::<f64>() {
                Ok(x) if x.is_finite() => x,
                _ => {
                    r.error(
                        format!("line {}, column {}", i + 1, labels[c]),
                        format!("expected a finite number, found {f:?}"),
                    );
                    f64::NAN
                }
            };
            if c == time_col {
                t = x;
            } else {
                row.push(x);
            }
        }
        times.push(t);
        time_lines.push(i + 1);
        angles.push(row);
    }
    (times, angles, time_lines)
}
