//! The caption line under every figure: the inputs (model and motion names),
//! the job (short id), N (directions, samples or Monte Carlo iterations) and
//! the parameters that tell two jobs of a kind apart, read from the job's
//! canonical parameters, so an exported figure says what it shows.

use serde_json::Value;

/// Characters of the job id shown (the `j_` prefix and 10 hex digits).
pub const SHORT_ID: usize = 12;

/// The caption of a figure of job `job_id` (its canonical `params`, which hold
/// `kind`). `name_of` gives a stored model's or motion's name from its id;
/// `count` is the figure's own N when the parameters do not hold one (the
/// polytope's vertices).
pub fn caption(
    job_id: &str,
    params: &Value,
    name_of: &dyn Fn(&str) -> Option<String>,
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
    let kind = params["kind"].as_str().unwrap_or("");
    match kind {
        "vectormap" | "vectormap_stats" => {
            parts.push(format!(
                "N = {} directions",
                directions(&params["directions"])
            ));
            match &params["alphas"] {
                Value::String(_) => parts.push(format!(
                    "exact curves from α = {}",
                    num(&params["alpha_min"])
                )),
                Value::Array(a) if !a.is_empty() => parts.push(format!("α {}", list(a))),
                _ => {}
            }
            if let Some(s) = params["solver"].as_str() {
                parts.push(format!("solver {s}"));
            }
        }
        "fiber_velocity" => {
            let mc = &params["monte_carlo"];
            if mc.is_object() {
                parts.push(format!(
                    "N = {} Monte Carlo iterations (moment-arm spread {}, fibre-length spread {}, seed {})",
                    num(&mc["iterations"]),
                    num(&mc["moment_arm_spread"]),
                    num(&mc["fiber_length_spread"]),
                    num(&mc["seed"])
                ));
            } else {
                parts.push("nominal only (no Monte Carlo)".into());
            }
            parts.push(format!(
                "threshold {} fibre lengths/s",
                num(&params["threshold"])
            ));
        }
        "activation_samples" => {
            parts.push(format!(
                "N = {} samples ({} chains, {}, seed {})",
                num(&params["samples"]),
                num(&params["chains"]),
                params["walk"].as_str().unwrap_or("?"),
                num(&params["seed"])
            ));
            match params["tasks"].as_array() {
                Some(t) => parts.push(format!("{} tasks", t.len())),
                None => parts.push(format!(
                    "d = ({}), α = {}",
                    params["direction"]
                        .as_array()
                        .map(|a| list(a))
                        .unwrap_or_default(),
                    num(&params["alpha"])
                )),
            }
        }
        "polytope" => {
            if let Some(n) = params["slice_normal"].as_array() {
                parts.push(format!("slice ⟂ ({})", list(n)));
            }
            parts.push(format!("tolerance {}", num(&params["tolerance"])));
        }
        _ => {}
    }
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
fn short(id: &str) -> &str {
    id.char_indices()
        .nth(SHORT_ID)
        .map_or(id, |(i, _)| &id[..i])
}

/// How many directions a canonical `directions` object lists.
fn directions(d: &Value) -> String {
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
fn num(v: &Value) -> String {
    match v.as_f64() {
        Some(x) if x.fract() == 0.0 && x.abs() < 1e15 => format!("{}", x as i64),
        Some(_) => v.to_string(),
        None => "?".into(),
    }
}

fn list(a: &[Value]) -> String {
    a.iter().map(num).collect::<Vec<_>>().join(", ")
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    fn names(id: &str) -> Option<String> {
        (id == "m_cat").then(|| "cat-birdy".to_string())
    }

    #[test]
    fn names_inputs_job_n_and_key_parameters() {
        let p = json!({"kind": "vectormap", "model": "m_cat", "directions": {"fibonacci": 3000},
            "alphas": [0.5, 1.0], "solver": "fast", "activation_limits": {"sol": [0, 0.5]}});
        assert_eq!(
            caption("j_0123456789abcdef", &p, &names, None),
            "cat-birdy · job j_0123456789 · N = 3000 directions · α 0.5, 1 · solver fast · limits sol [0, 0.5]"
        );
        let p = json!({"kind": "vectormap_stats", "models": ["m_cat", "m_unknown_model"],
            "directions": {"points": [[1, 0, 0], [0, 1, 0]]}, "alphas": [], "solver": "fast"});
        assert_eq!(
            caption("j_1", &p, &names, None),
            "cat-birdy + m_unknown_mo · job j_1 · N = 2 directions · solver fast"
        );
        let p = json!({"kind": "fiber_velocity", "model": "m_cat", "motion": "mo_x", "threshold": 5,
            "monte_carlo": {"iterations": 1000, "moment_arm_spread": 0.25, "fiber_length_spread": 0, "seed": 3}});
        assert!(caption("j_2", &p, &names, None).contains(
            "motion mo_x · job j_2 · N = 1000 Monte Carlo iterations (moment-arm spread 0.25"
        ));
        let p = json!({"kind": "polytope", "model": "m_cat", "tolerance": 1e-9, "slice_normal": [0, 0, 1]});
        assert!(
            caption("j_3", &p, &names, Some("N = 561 vertices".into()))
                .ends_with("slice ⟂ (0, 0, 1) · tolerance 1e-9 · N = 561 vertices")
        );
    }
}
