//! The caption line under every figure: the inputs (model and motion names),
//! the job (short id), N (directions, samples or Monte Carlo iterations) and
//! the parameters that tell two jobs of a kind apart, read from the job's
//! canonical parameters, so an exported figure says what it shows.

use serde_json::Value;

/// Characters of the job id shown (the `j_` prefix and 10 hex digits).
pub const SHORT_ID: usize = 12;

/// The caption of a figure of job `job_id` (its canonical `params`): its
/// inputs, the job, `kind_parts` (what its kind says of its parameters,
/// `JobKind::caption`), `count` (the figure's own N when the parameters do
/// not hold one, e.g. the polytope's vertices) and the activation limits.
/// `name_of` gives a stored model's or motion's name from its id.
pub fn caption(
    job_id: &str,
    params: &Value,
    name_of: &dyn Fn(&str) -> Option<String>,
    kind_parts: &[String],
    count: Option<String>,
) -> String {
    let input = |key: &str| -> Option<String> {
        let id = params[key].as_str()?;
        Some(name_of(id).unwrap_or_else(|| short(id).to_string()))
    };
    let models = match params["models"].as_array() {
        Some(ids) => ids
            .iter()
            .filter_map(Value::as_str)
            .map(|id| name_of(id).unwrap_or_else(|| short(id).to_string()))
            .collect::<Vec<_>>()
            .join(" + "),
        None => input("model").unwrap_or_default(),
    };
    let mut parts = vec![models];
    if let Some(m) = input("motion") {
        parts.push(format!("motion {m}"));
    }
    parts.push(format!("job {}", short(job_id)));
    parts.extend(kind_parts.iter().cloned());
    if let Some(n) = count {
        parts.push(n);
    }
    if let Some(l) = params["activation_limits"]
        .as_object()
        .filter(|l| !l.is_empty())
    {
        let each: Vec<String> = l
            .iter()
            .map(|(m, r)| {
                format!(
                    "{m} [{}]",
                    r.as_array().map(|a| list(a)).unwrap_or_default()
                )
            })
            .collect();
        parts.push(format!("limits {}", each.join(", ")));
    }
    parts.retain(|p| !p.is_empty());
    parts.join(" · ")
}

/// The first `SHORT_ID` characters of an id.
pub fn short(id: &str) -> &str {
    id.char_indices()
        .nth(SHORT_ID)
        .map_or(id, |(i, _)| &id[..i])
}

/// How many directions a canonical `directions` object lists.
pub fn direction_count(d: &Value) -> String {
    if let Some(n) = d["fibonacci"].as_u64() {
        n.to_string()
    } else if let Some(p) = d["points"].as_array() {
        p.len().to_string()
    } else if let Some(n) = d["circle"]["count"].as_u64() {
        n.to_string()
    } else {
        "?".into()
    }
}

/// A parameter as written in JSON (shortest round-trip form), whole numbers
/// without a decimal point.
pub fn num(v: &Value) -> String {
    match v.as_f64() {
        Some(x) if x.fract() == 0.0 && x.abs() < 1e15 => format!("{}", x as i64),
        Some(_) => v.to_string(),
        None => "?".into(),
    }
}

pub fn list(a: &[Value]) -> String {
    a.iter().map(num).collect::<Vec<_>>().join(", ")
}
