//! Tendon-driven limb models (../shared/models/FORMAT.md): moment arms R (m x n),
//! muscle strengths F and the endpoint Jacobian J (6 x m) at one posture.

use nalgebra::{DMatrix, DVector, Vector3};
use serde_json::{Value, json};

use super::conversion;
use super::fields::{Invalid, Reader, check_unique, child, parse_json};
use super::limits::{MAX_DOFS, MAX_MUSCLES};

/// Kind of a degree of freedom (the model-format extension `dof_kinds`, after
/// OpenSim's coordinate motion types). It fixes the units of the dof's
/// coordinate q_i and of its rows of R and columns of J:
///
/// - rotational: q in rad (degrees in `posture_deg` and in motions), R row in m
///   (N m of torque per N of tension), J column per rad/s;
/// - translational: q in m (also in `posture_deg` and in motions, as in OpenSim
///   `.mot` files), R row dimensionless (N of generalised force per N), J column
///   per m/s.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum DofKind {
    Rotational,
    Translational,
}

impl DofKind {
    pub const NAMES: [&'static str; 2] = ["rotational", "translational"];

    pub fn name(self) -> &'static str {
        match self {
            DofKind::Rotational => "rotational",
            DofKind::Translational => "translational",
        }
    }

    pub fn parse(s: &str) -> Option<Self> {
        match s {
            "rotational" => Some(DofKind::Rotational),
            "translational" => Some(DofKind::Translational),
            _ => None,
        }
    }
}

/// Fields of a model file (FORMAT.md); any other is refused, so a misspelt
/// optional field is not silently dropped. `id` (as `GET /v1/models/{id}`
/// returns it) is accepted and ignored: the id derives from the content.
pub const MODEL_FIELDS: [&str; 11] = [
    "name",
    "description",
    "source",
    "dofs",
    "dof_kinds",
    "muscles",
    "moment_arms",
    "posture_deg",
    "endpoint_jacobian",
    "conversion",
    "id",
];
/// Fields of one muscle of a model file.
pub const MUSCLE_FIELDS: [&str; 4] = [
    "name",
    "max_isometric_force",
    "force_scale",
    "optimal_fiber_length",
];

/// One musculotendon actuator.
#[derive(Debug, Clone, PartialEq)]
pub struct Muscle {
    pub name: String,
    /// Maximal isometric force (N).
    pub max_isometric_force: f64,
    /// Dimensionless factor on the maximal force (force-length, pennation); default 1.
    pub force_scale: f64,
    /// Resting (optimal) fibre length l_o (m); needed only for velocities.
    pub optimal_fiber_length: Option<f64>,
}

impl Muscle {
    /// F_j = max_isometric_force_j * force_scale_j.
    pub fn strength(&self) -> f64 {
        self.max_isometric_force * self.force_scale
    }
}

/// A validated limb model.
#[derive(Debug, Clone, PartialEq)]
pub struct LimbModel {
    pub name: String,
    pub description: Option<String>,
    pub source: Option<String>,
    pub dofs: Vec<String>,
    /// One kind per dof (default: all rotational).
    pub dof_kinds: Vec<DofKind>,
    pub muscles: Vec<Muscle>,
    /// R, m x n: row i = dof i, column j = muscle j (metres).
    pub moment_arms: DMatrix<f64>,
    pub posture_deg: Option<Vec<f64>>,
    /// J, 6 x m: rows vx vy vz wx wy wz.
    pub endpoint_jacobian: Option<DMatrix<f64>>,
    /// The converter's report ([`super::conversion`]), kept as given.
    pub conversion: Option<Value>,
}

impl LimbModel {
    /// Parses and validates a model file, reporting every faulty field.
    pub fn from_json_bytes(text: &[u8]) -> Result<Self, Invalid> {
        Self::from_value(&parse_json(text)?)
    }

    pub fn from_value(v: &Value) -> Result<Self, Invalid> {
        let mut r = Reader::new();
        let Some(obj) = r.object(v, "") else {
            return Err(r.finish(()).unwrap_err());
        };
        r.reject_unknown(obj, "", &MODEL_FIELDS);
        let name = r.required(obj, "name", "").and_then(|v| r.name(v, "/name"));
        let description = optional_string(&mut r, obj, "description");
        let source = optional_string(&mut r, obj, "source");

        // Entries that failed are None; the counts still fix the matrix shapes.
        let dofs = names_list(&mut r, obj, "dofs", MAX_DOFS, |r, v, p| r.series_name(v, p));
        let muscles = names_list(&mut r, obj, "muscles", MAX_MUSCLES, read_muscle);
        if let Some(ds) = &dofs {
            let named: Vec<_> = (ds.iter().enumerate())
                .filter_map(|(i, d)| Some((format!("/dofs/{i}"), d.clone()?)))
                .collect();
            check_unique(&mut r, &named, "dof");
        }
        if let Some(Value::Array(ms)) = obj.get("muscles") {
            // Raw names, so a muscle with another faulty field still counts.
            let named: Vec<_> = (ms.iter().enumerate())
                .filter_map(|(j, m)| {
                    Some((
                        format!("/muscles/{j}/name"),
                        m.get("name")?.as_str()?.to_string(),
                    ))
                })
                .collect();
            check_unique(&mut r, &named, "muscle");
        }

        let (mut moment_arms, mut posture_deg, mut endpoint_jacobian) = (None, None, None);
        let mut dof_kinds = None;
        if let (Some(ds), Some(ms)) = (&dofs, &muscles) {
            let (m, n) = (ds.len(), ms.len());
            dof_kinds = read_dof_kinds(&mut r, obj, m);
            moment_arms = r.required(obj, "moment_arms", "").and_then(|v| {
                r.matrix(
                    v,
                    "/moment_arms",
                    m,
                    n,
                    "one per dof, each with one value per muscle",
                )
            });
            if let Some(v) = obj.get("posture_deg").filter(|v| !v.is_null()) {
                posture_deg = r.vector(v, "/posture_deg", Some(m));
            }
            if let Some(v) = obj.get("endpoint_jacobian").filter(|v| !v.is_null()) {
                endpoint_jacobian = r.matrix(
                    v,
                    "/endpoint_jacobian",
                    6,
                    m,
                    "vx vy vz wx wy wz, each with one value per dof",
                );
            }
        }
        let conversion = conversion::read(&mut r, obj, conversion::Of::Model);
        if r.has_errors() {
            return Err(r.finish(()).unwrap_err());
        }
        Ok(LimbModel {
            name: name.expect("checked"),
            description,
            source,
            dofs: dofs.into_iter().flatten().flatten().collect(),
            dof_kinds: dof_kinds.expect("checked"),
            muscles: muscles.into_iter().flatten().flatten().collect(),
            moment_arms: moment_arms.expect("checked"),
            posture_deg,
            endpoint_jacobian,
            conversion,
        })
    }

    pub fn n_dofs(&self) -> usize {
        self.dofs.len()
    }

    pub fn n_muscles(&self) -> usize {
        self.muscles.len()
    }

    /// F as a vector (N).
    pub fn strengths(&self) -> DVector<f64> {
        DVector::from_iterator(self.n_muscles(), self.muscles.iter().map(Muscle::strength))
    }

    /// R diag(F), m x n: joint torques per unit activation of each muscle.
    pub fn torque_matrix(&self) -> DMatrix<f64> {
        let mut a = self.moment_arms.clone();
        for (j, mus) in self.muscles.iter().enumerate() {
            a.column_mut(j).scale_mut(mus.strength());
        }
        a
    }

    /// Joint torques J^T [f; 0] needed to hold endpoint force f with zero endpoint moment.
    pub fn torque_for_force(&self, f: &Vector3<f64>) -> Option<DVector<f64>> {
        let j = self.endpoint_jacobian.as_ref()?;
        Some(j.rows(0, 3).transpose() * f)
    }

    pub fn muscle_index(&self, name: &str) -> Option<usize> {
        self.muscles.iter().position(|m| m.name == name)
    }

    pub fn dof_index(&self, name: &str) -> Option<usize> {
        self.dofs.iter().position(|d| d == name)
    }

    /// Whether dof i is translational (its coordinate in metres).
    pub fn is_translational(&self, i: usize) -> bool {
        self.dof_kinds[i] == DofKind::Translational
    }

    pub fn muscle_names(&self) -> Vec<String> {
        self.muscles.iter().map(|m| m.name.clone()).collect()
    }

    /// The canonical JSON form: fixed key order, defaults filled in, numbers as
    /// shortest round-trip decimals. Equal models give equal bytes.
    pub fn to_canonical_json(&self) -> Value {
        let muscles: Vec<Value> = self
            .muscles
            .iter()
            .map(|m| {
                let mut o = json!({
                    "name": m.name,
                    "max_isometric_force": m.max_isometric_force,
                    "force_scale": m.force_scale,
                });
                if let Some(l) = m.optimal_fiber_length {
                    o["optimal_fiber_length"] = json!(l);
                }
                o
            })
            .collect();
        let mut o = json!({
            "name": self.name,
            "dofs": self.dofs,
            "muscles": muscles,
            "moment_arms": matrix_rows(&self.moment_arms),
        });
        // All-rotational (the default) is left out, so models without the
        // extension keep their content ids.
        if self.dof_kinds.contains(&DofKind::Translational) {
            o["dof_kinds"] = json!(self.dof_kinds.iter().map(|k| k.name()).collect::<Vec<_>>());
        }
        if let Some(d) = &self.description {
            o["description"] = json!(d);
        }
        if let Some(s) = &self.source {
            o["source"] = json!(s);
        }
        if let Some(p) = &self.posture_deg {
            o["posture_deg"] = json!(p);
        }
        if let Some(j) = &self.endpoint_jacobian {
            o["endpoint_jacobian"] = matrix_rows(j);
        }
        if let Some(c) = &self.conversion {
            o["conversion"] = c.clone();
        }
        o
    }

    /// Checks that the model can be used for force analyses (it has a Jacobian).
    pub fn require_jacobian(&self) -> Result<&DMatrix<f64>, Invalid> {
        self.endpoint_jacobian.as_ref().ok_or_else(|| {
            Invalid::one(
                "/endpoint_jacobian",
                "this analysis needs the model's endpoint_jacobian (6 x m)",
            )
        })
    }
}

/// A matrix as an array of rows (the file format's layout).
pub fn matrix_rows(m: &DMatrix<f64>) -> Value {
    Value::Array(
        m.row_iter()
            .map(|r| Value::Array(r.iter().map(|x| json!(x)).collect()))
            .collect(),
    )
}

fn optional_string(
    r: &mut Reader,
    obj: &serde_json::Map<String, Value>,
    key: &str,
) -> Option<String> {
    obj.get(key)
        .filter(|v| !v.is_null())
        .and_then(|v| r.text(v, &child("", key)))
}

/// A required, non-empty array of at most `max` items, each read by `item`
/// (None where an item was invalid).
fn names_list<T>(
    r: &mut Reader,
    obj: &serde_json::Map<String, Value>,
    key: &str,
    max: usize,
    item: impl Fn(&mut Reader, &Value, &str) -> Option<T>,
) -> Option<Vec<Option<T>>> {
    let path = child("", key);
    let items = r.required(obj, key, "").and_then(|v| r.array(v, &path))?;
    if items.is_empty() {
        r.error(path, "expected at least one entry");
        return None;
    }
    if items.len() > max {
        r.error(
            path,
            format!("at most {max} entries are accepted, found {}", items.len()),
        );
        return None;
    }
    Some(
        (items.iter().enumerate())
            .map(|(i, v)| item(r, v, &child(&path, i)))
            .collect(),
    )
}

/// The optional `dof_kinds`: one of [`DofKind::NAMES`] per dof; absent or null
/// means all rotational. None after an error.
pub(crate) fn read_dof_kinds(
    r: &mut Reader,
    obj: &serde_json::Map<String, Value>,
    m: usize,
) -> Option<Vec<DofKind>> {
    let Some(v) = obj.get("dof_kinds").filter(|v| !v.is_null()) else {
        return Some(vec![DofKind::Rotational; m]);
    };
    let items = r.array(v, "/dof_kinds")?;
    if items.len() != m {
        r.error(
            "/dof_kinds",
            format!("expected one kind per dof ({m}), found {}", items.len()),
        );
        return None;
    }
    let kinds: Vec<Option<DofKind>> = (items.iter().enumerate())
        .map(|(i, v)| {
            let path = child("/dof_kinds", i);
            let s = r.string(v, &path)?;
            let kind = DofKind::parse(&s);
            if kind.is_none() {
                r.error(
                    path,
                    format!("expected one of {}, found {s:?}", DofKind::NAMES.join(", ")),
                );
            }
            kind
        })
        .collect();
    kinds.into_iter().collect()
}

/// Largest accepted `max_isometric_force` (N): above any muscle's (the
/// strongest are a few kN), and small enough that forces, their products and
/// the solvers' tolerances stay meaningful in f64.
pub const MAX_ISOMETRIC_FORCE: f64 = 1e6;
/// Largest accepted `force_scale`.
pub const MAX_FORCE_SCALE: f64 = 100.0;
const MAX_FORCE_RANGE: &str = "> 0 and <= 1e6 (N)";
const FORCE_SCALE_RANGE: &str = ">= 0 and <= 100";

fn read_muscle(r: &mut Reader, v: &Value, path: &str) -> Option<Muscle> {
    let obj = r.object(v, path)?;
    r.reject_unknown(obj, path, &MUSCLE_FIELDS);
    let name = r
        .required(obj, "name", path)
        .and_then(|v| r.series_name(v, &child(path, "name")));
    let max_isometric_force = r.required(obj, "max_isometric_force", path).and_then(|v| {
        r.number_where(
            v,
            &child(path, "max_isometric_force"),
            MAX_FORCE_RANGE,
            |x| x > 0.0 && x <= MAX_ISOMETRIC_FORCE,
        )
    });
    let force_scale = match obj.get("force_scale").filter(|v| !v.is_null()) {
        Some(v) => r.number_where(v, &child(path, "force_scale"), FORCE_SCALE_RANGE, |x| {
            (0.0..=MAX_FORCE_SCALE).contains(&x)
        }),
        None => Some(1.0),
    };
    let optimal_fiber_length = match obj.get("optimal_fiber_length").filter(|v| !v.is_null()) {
        Some(v) => {
            Some(r.number_where(v, &child(path, "optimal_fiber_length"), "> 0", |x| x > 0.0)?)
        }
        None => None,
    };
    Some(Muscle {
        name: name?,
        max_isometric_force: max_isometric_force?,
        force_scale: force_scale?,
        optimal_fiber_length,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tiny() -> Value {
        json!({
            "name": "t", "dofs": ["q1", "q2"],
            "muscles": [{"name": "a", "max_isometric_force": 10.0},
                        {"name": "b", "max_isometric_force": 20.0, "force_scale": 0.5}],
            "moment_arms": [[0.01, -0.02], [0.0, 0.03]],
            "endpoint_jacobian": [[1,0],[0,1],[0,0],[0,0],[0,0],[1,1]]
        })
    }

    #[test]
    fn parses_and_scales_strengths() {
        let m = LimbModel::from_value(&tiny()).unwrap();
        assert_eq!(m.strengths().as_slice(), &[10.0, 10.0]);
        let a = m.torque_matrix();
        assert_eq!(a[(0, 1)], -0.2);
    }

    #[test]
    fn series_names_and_force_magnitudes_are_bounded() {
        let mut v = tiny();
        v["muscles"][0]["name"] = json!("sol,vl");
        v["muscles"][1]["name"] = json!(" b");
        v["dofs"][0] = json!("q1 ");
        let Invalid(errs) = LimbModel::from_value(&v).unwrap_err();
        let paths: Vec<_> = errs.iter().map(|e| e.path.as_str()).collect();
        assert_eq!(paths, ["/dofs/0", "/muscles/0/name", "/muscles/1/name"]);

        let mut v = tiny();
        v["muscles"][0]["max_isometric_force"] = json!(1e308);
        v["muscles"][1]["force_scale"] = json!(1e300);
        let Invalid(errs) = LimbModel::from_value(&v).unwrap_err();
        let paths: Vec<_> = errs.iter().map(|e| e.path.as_str()).collect();
        assert_eq!(
            paths,
            ["/muscles/0/max_isometric_force", "/muscles/1/force_scale"]
        );
        assert!(errs[0].message.contains("1e6"), "{}", errs[0].message);

        // The limits themselves are accepted.
        let mut v = tiny();
        v["muscles"][0]["max_isometric_force"] = json!(MAX_ISOMETRIC_FORCE);
        v["muscles"][1]["force_scale"] = json!(MAX_FORCE_SCALE);
        v["muscles"][1]["name"] = json!("b c");
        LimbModel::from_value(&v).unwrap();
    }

    #[test]
    fn reports_paths_of_all_faults() {
        let mut v = tiny();
        v["moment_arms"][1][1] = json!("x");
        v["muscles"][0]["max_isometric_force"] = json!(-1);
        v["muscles"][1]["name"] = json!("a");
        let Invalid(errs) = LimbModel::from_value(&v).unwrap_err();
        let paths: Vec<_> = errs.iter().map(|e| e.path.as_str()).collect();
        assert!(paths.contains(&"/moment_arms/1/1"), "{paths:?}");
        assert!(
            paths.contains(&"/muscles/0/max_isometric_force"),
            "{paths:?}"
        );
        assert!(paths.contains(&"/muscles/1/name"), "{paths:?}");
    }

    #[test]
    fn unknown_fields_and_control_characters_are_named() {
        let mut v = tiny();
        v["endpoint_jacobain"] = v["endpoint_jacobian"].take();
        v["muscles"][1]["forcescale"] = json!(1);
        v["dofs"][1] = json!("q\u{0}2");
        v["description"] = json!("two\nlines");
        v["source"] = json!("x\u{1b}[31m");
        let Invalid(errs) = LimbModel::from_value(&v).unwrap_err();
        let paths: Vec<_> = errs.iter().map(|e| e.path.as_str()).collect();
        assert_eq!(
            paths,
            [
                "/endpoint_jacobain",
                "/source",
                "/dofs/1",
                "/muscles/1/forcescale"
            ],
            "{errs:?}"
        );
        assert!(
            errs[0]
                .message
                .contains("did you mean \"endpoint_jacobian\"")
        );
        assert!(errs[3].message.contains("did you mean \"force_scale\""));
        // A model as GET returns it (with its id) is accepted.
        let mut v = tiny();
        v["id"] = json!("m_0123");
        assert!(LimbModel::from_value(&v).is_ok());
    }

    #[test]
    fn ragged_jacobian_is_named() {
        let mut v = tiny();
        v["endpoint_jacobian"][2] = json!([0]);
        let Invalid(errs) = LimbModel::from_value(&v).unwrap_err();
        assert_eq!(errs[0].path, "/endpoint_jacobian/2");
    }

    #[test]
    fn dof_kinds_default_to_rotational_and_are_checked() {
        let m = LimbModel::from_value(&tiny()).unwrap();
        assert_eq!(m.dof_kinds, [DofKind::Rotational; 2]);
        assert!(m.to_canonical_json().get("dof_kinds").is_none());
        let mut v = tiny();
        v["dof_kinds"] = json!(["rotational", "translational"]);
        let t = LimbModel::from_value(&v).unwrap();
        assert!(t.is_translational(1) && !t.is_translational(0));
        assert_eq!(LimbModel::from_value(&t.to_canonical_json()).unwrap(), t);
        v["dof_kinds"] = json!(["rotational", "sliding"]);
        let Invalid(errs) = LimbModel::from_value(&v).unwrap_err();
        assert_eq!(errs[0].path, "/dof_kinds/1");
        v["dof_kinds"] = json!(["rotational"]);
        let Invalid(errs) = LimbModel::from_value(&v).unwrap_err();
        assert_eq!(errs[0].path, "/dof_kinds");
    }

    #[test]
    fn canonical_form_round_trips() {
        let m = LimbModel::from_value(&tiny()).unwrap();
        let again = LimbModel::from_value(&m.to_canonical_json()).unwrap();
        assert_eq!(m, again);
    }

    #[test]
    fn conversion_is_kept_and_checked() {
        let mut v = tiny();
        v["conversion"] = json!({"moment_arms": "path", "excluded": {"c": "appliesForce is false"},
                                 "uncovered": {"a": ["elbow"]}});
        let m = LimbModel::from_value(&v).unwrap();
        assert_eq!(m.to_canonical_json()["conversion"], v["conversion"]);
        assert_eq!(LimbModel::from_value(&m.to_canonical_json()).unwrap(), m);
        let plain = LimbModel::from_value(&tiny()).unwrap();
        assert_ne!(
            crate::model::content_hash(&plain.to_canonical_json()),
            crate::model::content_hash(&m.to_canonical_json())
        );
        v["conversion"]["uncovered"]["a"] = json!("elbow");
        let Invalid(errs) = LimbModel::from_value(&v).unwrap_err();
        assert_eq!(errs[0].path, "/conversion/uncovered/a");
    }
}
