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
                self.error(path, format!("expected an object, found {}", kind(other)));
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
                self.error(path, format!("expected a string, found {}", kind(other)));
                None
            }
        }
    }

    /// A non-empty name of at most `MAX_NAME_LEN` characters.
    pub fn name(&mut self, v: &Value, path: &str) -> Option<String> {
        let s = self.string(v, path)?;
        if s.trim().is_empty() {
            self.error(path, "expected a non-empty name");
            None
        } else if s.chars().count() > MAX_NAME_LEN {
            self.error(path, format!("name longer than {MAX_NAME_LEN} characters"));
            None
        } else {
            Some(s)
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
                self.error(path, format!("expected a number, found {}", kind(v)));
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
                self.error(path, format!("expected an array, found {}", kind(other)));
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

fn kind(v: &Value) -> &'static str {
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

/// Parses JSON text, turning a syntax error into a field error at the document root.
pub fn parse_json(text: &[u8]) -> Result<Value, Invalid> {
    serde_json::from_slice(text).map_err(|e| {
        Invalid::one(
            "",
            format!(
                "malformed JSON at line {} column {}: {e}",
                e.line(),
                e.column()
            ),
        )
    })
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
    fn matrix_reports_each_bad_cell() {
        let v: Value = serde_json::json!([[1, "x"], [2, 3, 4]]);
        let mut r = Reader::new();
        assert!(r.matrix(&v, "/m", 2, 2, "rows").is_none());
        let Invalid(errs) = r.finish(()).unwrap_err();
        let paths: Vec<_> = errs.iter().map(|e| e.path.as_str()).collect();
        assert_eq!(paths, ["/m/0/1", "/m/1"]);
    }
}
