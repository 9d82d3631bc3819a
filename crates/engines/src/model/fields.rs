//! Reading untyped JSON into domain types while collecting every problem with the
//! JSON Pointer (RFC 6901) of the field it concerns, e.g. `/moment_arms/3/17`.
//!
//! Parsing goes through `serde_json::Value` rather than `#[derive(Deserialize)]` so
//! that one request reports *all* its faulty fields, each with an exact path.

use nalgebra::DMatrix;
use serde::Serialize;
use serde_json::{Map, Value};

/// Most field errors reported for one document; the rest are summarised.
pub const MAX_REPORTED_ERRORS: usize = 50;

/// One invalid field: where it is and what was expected.
#[derive(Debug, Clone, PartialEq, Serialize, utoipa::ToSchema)]
pub struct FieldError {
    /// JSON Pointer of the offending field (`""` for the whole document).
    pub path: String,
    pub message: String,
}

impl FieldError {
    pub fn new(path: impl Into<String>, message: impl Into<String>) -> Self {
        FieldError {
            path: path.into(),
            message: message.into(),
        }
    }
}

/// A list of field errors; the error type of every parser in the crate.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{} invalid field(s), first: {}: {}", .0.len(), .0.first().map(|e| e.path.as_str()).unwrap_or(""), .0.first().map(|e| e.message.as_str()).unwrap_or(""))]
pub struct Invalid(pub Vec<FieldError>);

impl Invalid {
    pub fn one(path: impl Into<String>, message: impl Into<String>) -> Self {
        Invalid(vec![FieldError::new(path, message)])
    }
}

/// Appends a key or index to a JSON Pointer, escaping `~` and `/`.
pub fn child(path: &str, key: impl std::fmt::Display) -> String {
    let key = key.to_string().replace('~', "~0").replace('/', "~1");
    format!("{path}/{key}")
}

/// Collects errors while a document is read; `finish` turns them into `Invalid`.
#[derive(Default)]
pub struct Reader {
    errors: Vec<FieldError>,
}

impl Reader {
    pub fn new() -> Self {
        Self::default()
    }

    pub fn error(&mut self, path: impl Into<String>, message: impl Into<String>) {
        if self.errors.len() < MAX_REPORTED_ERRORS {
            self.errors.push(FieldError::new(path, message));
        } else if self.errors.len() == MAX_REPORTED_ERRORS {
            self.errors.push(FieldError::new(
                "",
                "too many errors; only the first ones are listed",
            ));
        }
    }

    pub fn has_errors(&self) -> bool {
        !self.errors.is_empty()
    }

    /// `Ok(value)` when no error was recorded.
    pub fn finish<T>(self, value: T) -> Result<T, Invalid> {
        if self.errors.is_empty() {
            Ok(value)
        } else {
            Err(Invalid(self.errors))
        }
    }

    pub fn object<'a>(&mut self, v: &'a Value, path: &str) -> Option<&'a Map<String, Value>> {
        match v {
            Value::Object(m) => Some(m),
            other => {
                self.error(
                    path,
                    format!("expected an object, found {}", json_kind(other)),
                );
                None
            }
        }
    }

    /// A member that must be present.
    pub fn required<'a>(
        &mut self,
        obj: &'a Map<String, Value>,
        key: &str,
        path: &str,
    ) -> Option<&'a Value> {
        match obj.get(key) {
            Some(Value::Null) | None => {
                self.error(child(path, key), "required field is missing");
                None
            }
            Some(v) => Some(v),
        }
    }

    pub fn string(&mut self, v: &Value, path: &str) -> Option<String> {
        match v {
            Value::String(s) => Some(s.clone()),
            other => {
                self.error(
                    path,
                    format!("expected a string, found {}", json_kind(other)),
                );
                None
            }
        }
    }

    /// A non-empty name (or identifier) of at most `MAX_NAME_LEN` characters and
    /// no control characters (see [`name_problem`]).
    pub fn name(&mut self, v: &Value, path: &str) -> Option<String> {
        let s = self.string(v, path)?;
        match name_problem(&s) {
            Some(problem) => {
                self.error(path, problem);
                None
            }
            None => Some(s),
        }
    }

    /// A muscle or dof name: a [`name`](Self::name) without commas and without
    /// leading or trailing white space, since it also names a series in
    /// `?muscles=a,b` and in CSV headers (see [`series_name_problem`]).
    pub fn series_name(&mut self, v: &Value, path: &str) -> Option<String> {
        let s = self.name(v, path)?;
        match series_name_problem(&s) {
            Some(problem) => {
                self.error(path, problem);
                None
            }
            None => Some(s),
        }
    }

    /// Free text (a description, a citation): any length, line breaks and tabs
    /// allowed, no other control characters (see [`text_problem`]).
    pub fn text(&mut self, v: &Value, path: &str) -> Option<String> {
        let s = self.string(v, path)?;
        match text_problem(&s) {
            Some(problem) => {
                self.error(path, problem);
                None
            }
            None => Some(s),
        }
    }

    /// Reports every member of `obj` not in `allowed`, suggesting the nearest
    /// allowed name when it is a likely typo (see [`suggestion`]).
    pub fn reject_unknown(&mut self, obj: &Map<String, Value>, path: &str, allowed: &[&str]) {
        for k in obj.keys().filter(|k| !allowed.contains(&k.as_str())) {
            let hint = suggestion(k, allowed)
                .map(|s| format!("did you mean {s:?}? "))
                .unwrap_or_default();
            self.error(
                child(path, k),
                format!(
                    "unknown field {k:?}; {hint}expected one of {}",
                    allowed.join(", ")
                ),
            );
        }
    }

    /// A finite JSON number.
    pub fn number(&mut self, v: &Value, path: &str) -> Option<f64> {
        match v.as_f64() {
            Some(x) if x.is_finite() => Some(x),
            Some(_) => {
                self.error(path, "expected a finite number");
                None
            }
            None => {
                self.error(path, format!("expected a number, found {}", json_kind(v)));
                None
            }
        }
    }

    /// A number that must satisfy `ok`, described by `expected` (e.g. "> 0").
    pub fn number_where(
        &mut self,
        v: &Value,
        path: &str,
        expected: &str,
        ok: impl Fn(f64) -> bool,
    ) -> Option<f64> {
        let x = self.number(v, path)?;
        if ok(x) {
            Some(x)
        } else {
            self.error(path, format!("expected a number {expected}, found {x}"));
            None
        }
    }

    /// A non-negative integer no larger than `max`.
    pub fn count(&mut self, v: &Value, path: &str, min: u64, max: u64) -> Option<usize> {
        match v.as_u64() {
            Some(n) if (min..=max).contains(&n) => Some(n as usize),
            _ => {
                self.error(
                    path,
                    format!(
                        "expected an integer from {min} to {max}, found {}",
                        short(v)
                    ),
                );
                None
            }
        }
    }

    pub fn array<'a>(&mut self, v: &'a Value, path: &str) -> Option<&'a Vec<Value>> {
        match v {
            Value::Array(a) => Some(a),
            other => {
                self.error(
                    path,
                    format!("expected an array, found {}", json_kind(other)),
                );
                None
            }
        }
    }

    /// An array of `len` finite numbers (`len = None`: any length).
    pub fn vector(&mut self, v: &Value, path: &str, len: Option<usize>) -> Option<Vec<f64>> {
        let items = self.array(v, path)?;
        if let Some(len) = len
            && items.len() != len
        {
            self.error(
                path,
                format!("expected {len} numbers, found {}", items.len()),
            );
            return None;
        }
        let before = self.errors.len();
        let out: Vec<f64> = items
            .iter()
            .enumerate()
            .map(|(i, x)| self.number(x, &child(path, i)).unwrap_or(f64::NAN))
            .collect();
        (self.errors.len() == before).then_some(out)
    }

    /// A `rows x cols` matrix given as an array of rows.
    pub fn matrix(
        &mut self,
        v: &Value,
        path: &str,
        rows: usize,
        cols: usize,
        what: &str,
    ) -> Option<DMatrix<f64>> {
        let items = self.array(v, path)?;
        if items.len() != rows {
            self.error(
                path,
                format!("expected {rows} rows ({what}), found {}", items.len()),
            );
            return None;
        }
        let mut m = DMatrix::zeros(rows, cols);
        let mut ok = true;
        for (i, row) in items.iter().enumerate() {
            match self.vector(row, &child(path, i), Some(cols)) {
                Some(r) => m.row_mut(i).copy_from_slice(&r),
                None => ok = false,
            }
        }
        ok.then_some(m)
    }
}

/// Longest accepted muscle, dof or model name.
pub const MAX_NAME_LEN: usize = 200;

/// Why `s` is not an acceptable name or identifier: blank, longer than
/// `MAX_NAME_LEN` characters, or holding a control character (Unicode category
/// Cc: U+0000-U+001F, U+007F-U+009F). Names travel into databases (PostgreSQL
/// text cannot hold U+0000), CSV headers, file names and logs, where control
/// characters either fail or mislead, so both backends refuse them alike.
pub fn name_problem(s: &str) -> Option<String> {
    if s.trim().is_empty() {
        Some("expected a non-empty name".into())
    } else if s.chars().count() > MAX_NAME_LEN {
        Some(format!("name longer than {MAX_NAME_LEN} characters"))
    } else {
        control_problem(s, |_| false)
    }
}

/// Why a valid name cannot name a muscle or dof: a comma (the separator of
/// `?muscles=` and CSV) or white space at either end (trimmed in queries).
pub fn series_name_problem(s: &str) -> Option<String> {
    if s.contains(',') {
        Some("a muscle or dof name cannot contain a comma".into())
    } else if s.trim() != s {
        Some("a muscle or dof name cannot begin or end with white space".into())
    } else {
        None
    }
}

/// Why `s` is not acceptable free text: a control character other than tab,
/// line feed and carriage return.
pub fn text_problem(s: &str) -> Option<String> {
    control_problem(s, |c| matches!(c, '\t' | '\n' | '\r'))
}

fn control_problem(s: &str, allowed: impl Fn(char) -> bool) -> Option<String> {
    let (i, c) = s
        .chars()
        .enumerate()
        .find(|&(_, c)| c.is_control() && !allowed(c))?;
    Some(format!(
        "control character U+{:04X} at character {i} is not allowed",
        c as u32
    ))
}

/// The entry of `allowed` closest to `unknown` in edit distance (Levenshtein,
/// case-insensitive), if at most a third of the longer name differs: a typo such
/// as `endpoint_jacobain` suggests `endpoint_jacobian`, unrelated words nothing.
pub fn suggestion<'a>(unknown: &str, allowed: &[&'a str]) -> Option<&'a str> {
    let u: Vec<char> = unknown.to_lowercase().chars().collect();
    allowed
        .iter()
        .map(|a| {
            let w: Vec<char> = a.to_lowercase().chars().collect();
            (edit_distance(&u, &w), u.len().max(w.len()), *a)
        })
        .filter(|&(d, len, _)| d > 0 && 3 * d <= len)
        .min_by_key(|&(d, _, _)| d)
        .map(|(_, _, a)| a)
}

/// Levenshtein distance (insertions, deletions, substitutions), one row of the
/// dynamic programme at a time.
fn edit_distance(a: &[char], b: &[char]) -> usize {
    let mut row: Vec<usize> = (0..=b.len()).collect();
    for (i, ca) in a.iter().enumerate() {
        let mut diag = row[0];
        row[0] = i + 1;
        for (j, cb) in b.iter().enumerate() {
            let next = (diag + usize::from(ca != cb))
                .min(row[j] + 1)
                .min(row[j + 1] + 1);
            diag = row[j + 1];
            row[j + 1] = next;
        }
    }
    row[b.len()]
}

/// What a JSON value is, for messages ("a number", "an object", ...).
pub fn json_kind(v: &Value) -> &'static str {
    match v {
        Value::Null => "null",
        Value::Bool(_) => "a boolean",
        Value::Number(_) => "a number",
        Value::String(_) => "a string",
        Value::Array(_) => "an array",
        Value::Object(_) => "an object",
    }
}

fn short(v: &Value) -> String {
    let s = v.to_string();
    if s.len() > 40 {
        format!("{}...", &s[..s.floor_char_boundary(40)])
    } else {
        s
    }
}

/// Names must be unique: reports each repeat at its own path.
pub fn check_unique(reader: &mut Reader, names: &[(String, String)], what: &str) {
    let mut seen = std::collections::HashMap::new();
    for (path, name) in names {
        if let Some(first) = seen.insert(name.as_str(), path.as_str()) {
            reader.error(
                path.clone(),
                format!("duplicate {what} name {name:?} (also at {first})"),
            );
        }
    }
}

/// Text that is not JSON at all (an HTTP 400, where an `Invalid` field is a 422).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{0}")]
pub struct Malformed(pub String);

impl From<Malformed> for Invalid {
    fn from(e: Malformed) -> Invalid {
        Invalid::one("", e.0)
    }
}

/// Parses JSON text; a syntax error names its line and column.
pub fn parse_json(text: &[u8]) -> Result<Value, Malformed> {
    serde_json::from_slice(text).map_err(|e| {
        Malformed(format!(
            "malformed JSON at line {} column {}: {e}",
            e.line(),
            e.column()
        ))
    })
}

/// Requires `t` strictly increasing; reports the first offending index.
pub(crate) fn check_increasing(r: &mut Reader, t: &[f64], path: impl Fn(usize) -> String) -> bool {
    for k in 1..t.len() {
        if t[k] <= t[k - 1] || t[k].is_nan() {
            r.error(
                path(k),
                format!(
                    "times must be strictly increasing: {} does not exceed the previous time {}",
                    t[k],
                    t[k - 1]
                ),
            );
            return false;
        }
    }
    true
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pointer_escapes_tilde_and_slash() {
        assert_eq!(child("/a", "b/c~d"), "/a/b~1c~0d");
        assert_eq!(child("", 3), "/3");
    }

    #[test]
    fn names_refuse_control_characters_text_keeps_line_breaks() {
        let mut r = Reader::new();
        assert_eq!(r.name(&"a\u{0}b".into(), "/name"), None);
        assert_eq!(r.name(&"a\tb".into(), "/dofs/0"), None);
        assert_eq!(r.name(&"x\u{9f}".into(), "/m"), None);
        assert_eq!(
            r.name(&"Soleus \u{e9}".into(), "/ok"),
            Some("Soleus \u{e9}".into())
        );
        assert_eq!(
            r.text(&"line 1\r\nline\t2".into(), "/d").as_deref(),
            Some("line 1\r\nline\t2")
        );
        assert_eq!(r.text(&"a\u{0}".into(), "/source"), None);
        let Invalid(errs) = r.finish(()).unwrap_err();
        let got: Vec<_> = errs
            .iter()
            .map(|e| (e.path.as_str(), e.message.as_str()))
            .collect();
        assert_eq!(
            got[0],
            (
                "/name",
                "control character U+0000 at character 1 is not allowed"
            )
        );
        assert_eq!(got[1].0, "/dofs/0");
        assert_eq!(
            got[2],
            (
                "/m",
                "control character U+009F at character 1 is not allowed"
            )
        );
        assert_eq!(got[3].0, "/source");
        assert_eq!(got.len(), 4);
    }

    #[test]
    fn unknown_fields_suggest_the_nearest_name() {
        let allowed = ["name", "moment_arms", "endpoint_jacobian", "posture_deg"];
        assert_eq!(
            suggestion("endpoint_jacobain", &allowed),
            Some("endpoint_jacobian")
        );
        assert_eq!(suggestion("Moment_Arm", &allowed), Some("moment_arms"));
        assert_eq!(suggestion("colour", &allowed), None);
        assert_eq!(edit_distance(&['a', 'b'], &[]), 2);
        let obj = serde_json::json!({"name": "x", "endpoint_jacobain": 1, "zzz": 2});
        let mut r = Reader::new();
        r.reject_unknown(obj.as_object().unwrap(), "", &allowed);
        let Invalid(errs) = r.finish(()).unwrap_err();
        assert_eq!(errs.len(), 2);
        assert_eq!(errs[0].path, "/endpoint_jacobain");
        assert!(
            errs[0]
                .message
                .contains("did you mean \"endpoint_jacobian\"?"),
            "{}",
            errs[0].message
        );
        assert_eq!(errs[1].path, "/zzz");
        assert!(
            !errs[1].message.contains("did you mean"),
            "{}",
            errs[1].message
        );
    }

    #[test]
    fn matrix_reports_each_bad_cell() {
        let v: Value = serde_json::json!([[1, "x"], [2, 3, 4]]);
        let mut r = Reader::new();
        assert!(r.matrix(&v, "/m", 2, 2, "rows").is_none());
        let Invalid(errs) = r.finish(()).unwrap_err();
        let paths: Vec<_> = errs.iter().map(|e| e.path.as_str()).collect();
        assert_eq!(paths, ["/m/0/1", "/m/1"]);
    }
}
