//! OpenSim storage files (`.mot`/`.sto`): a header up to `endheader`, a line
//! of column labels containing `time`, one row of numbers per frame. Read
//! here as tables (`read_table`) for motions, MuscleAnalysis moment-arm
//! files and inverse-dynamics tasks. Errors name the line and column (path
//! `line L` or `line L, column NAME`, lines counted from 1).

use super::fields::{Invalid, Reader, check_increasing, check_unique, name_problem};
use super::limits::{MAX_OPENSIM_BYTES, MAX_POSTURES};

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
