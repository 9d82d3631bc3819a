//! The one result layout: every stored array of every job kind as a typed
//! [`Field`], written by the kinds (and their chunks' partial results)
//! and read by rendering, tables and figures. [`Field::key`] and
//! [`Field::parse`] are the only translation to and from the names stored in a
//! result's header (`"lower/sol"`, `"curve/upper_offsets/sol"`,
//! `"model1/max_force"`, ...), so stored bytes stay those of earlier revisions.

use std::fmt;

/// A bound of a muscle's feasible activation range.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Bound {
    Lower,
    Upper,
}

impl Bound {
    pub(crate) const BOTH: [Bound; 2] = [Bound::Lower, Bound::Upper];

    pub fn name(self) -> &'static str {
        match self {
            Bound::Lower => "lower",
            Bound::Upper => "upper",
        }
    }

    fn parse(s: &str) -> Option<Bound> {
        Bound::BOTH.into_iter().find(|b| b.name() == s)
    }
}

/// A statistic across models of a `vectormap_stats` job.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Stat {
    Mean,
    Sd,
}

impl Stat {
    pub(crate) const BOTH: [Stat; 2] = [Stat::Mean, Stat::Sd];

    pub fn name(self) -> &'static str {
        match self {
            Stat::Mean => "mean",
            Stat::Sd => "sd",
        }
    }
}

/// One array of a chunk's partial sweep result, per model of the job.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum PartArray {
    MaxForce,
    MinForce,
    Status,
    AlphaStatus,
    /// Activations at maximal force, row-major (directions x muscles).
    Activation,
    /// Bounds in `Vectormap` layout, `[(muscle * alphas + alpha) * n + k]`.
    Bound(Bound),
}

impl PartArray {
    const ALL: [PartArray; 7] = [
        PartArray::MaxForce,
        PartArray::MinForce,
        PartArray::Status,
        PartArray::AlphaStatus,
        PartArray::Activation,
        PartArray::Bound(Bound::Lower),
        PartArray::Bound(Bound::Upper),
    ];

    fn name(self) -> &'static str {
        match self {
            PartArray::MaxForce => "max_force",
            PartArray::MinForce => "min_force",
            PartArray::Status => "status",
            PartArray::AlphaStatus => "alpha_status",
            PartArray::Activation => "activation",
            PartArray::Bound(b) => b.name(),
        }
    }
}

/// One array of a Monte Carlo chunk's partial result.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum McPart {
    /// c(d) of the unperturbed model, in a force Monte Carlo's first chunk, (n).
    Nominal,
    /// c_i(d) of a force Monte Carlo chunk's iterations, (iterations, n).
    Forces,
    /// A column of a fibre-velocity chunk's pass-1 accumulator
    /// (one of `velocity::monte_carlo::Partial::COLUMNS`).
    Accumulator(&'static str),
}

impl McPart {
    fn name(self) -> &'static str {
        match self {
            McPart::Nominal => "nominal",
            McPart::Forces => "forces",
            McPart::Accumulator(c) => c,
        }
    }

    fn parse(key: &str) -> Option<McPart> {
        match key {
            "nominal" => Some(McPart::Nominal),
            "forces" => Some(McPart::Forces),
            _ => crate::velocity::monte_carlo::Partial::COLUMNS
                .into_iter()
                .find(|c| *c == key)
                .map(McPart::Accumulator),
        }
    }
}

/// A stored array. Shapes (n directions, a alphas, m muscles) are those the
/// writer gives; status arrays hold `DirectionStatus::code`s.
#[derive(Debug, Clone, PartialEq, Eq, Hash)]
pub enum Field {
    /// Unit directions, (n, 3).
    Directions,
    LatDeg,
    LonDeg,
    /// c(d), the maximal force per direction, (n).
    MaxForce,
    /// The least force the activation floors impose, (n).
    MinForce,
    Status,
    /// Statuses per alpha, (a, n).
    AlphaStatus,
    WidthAtMax,
    /// One muscle's activation at maximal force, (n).
    Activation {
        muscle: String,
    },
    /// One muscle's bounds, (a, n).
    Bound {
        bound: Bound,
        muscle: String,
    },
    /// One muscle's exact curve breakpoints over all directions, (points, 2).
    CurvePoints {
        bound: Bound,
        muscle: String,
    },
    /// Where each direction's breakpoints start in `CurvePoints`, (n + 1).
    CurveOffsets {
        bound: Bound,
        muscle: String,
    },
    /// Mean or SD across models of c(d), (n).
    StatMaxForce(Stat),
    /// Mean or SD across models of a bound, (m, a, n).
    StatBound(Stat, Bound),
    /// Model `i`'s c(d) in a stats job, (n).
    ModelMaxForce(usize),
    ModelStatus(usize),
    /// An `activation_samples` task's samples, (rows, muscles).
    Samples(usize),
    /// A chunk's partial result for model `model`.
    Part {
        model: usize,
        array: PartArray,
    },
    /// A Monte Carlo chunk's partial result.
    McPart(McPart),
    /// An array of a kind's own layout, named by the kind (`"{kind}:{name}"`),
    /// so a kind stores arrays without adding variants here.
    Own {
        kind: String,
        name: String,
    },
}

impl Field {
    /// The fields without parameters.
    pub(crate) const UNIT: [Field; 14] = [
        Field::Directions,
        Field::LatDeg,
        Field::LonDeg,
        Field::MaxForce,
        Field::MinForce,
        Field::Status,
        Field::AlphaStatus,
        Field::WidthAtMax,
        Field::StatMaxForce(Stat::Mean),
        Field::StatMaxForce(Stat::Sd),
        Field::StatBound(Stat::Mean, Bound::Lower),
        Field::StatBound(Stat::Mean, Bound::Upper),
        Field::StatBound(Stat::Sd, Bound::Lower),
        Field::StatBound(Stat::Sd, Bound::Upper),
    ];

    /// The name stored in the result's header.
    pub fn key(&self) -> String {
        self.to_string()
    }

    /// Array `name` of kind `kind`'s own layout.
    pub fn own(kind: &str, name: impl Into<String>) -> Field {
        Field::Own {
            kind: kind.to_string(),
            name: name.into(),
        }
    }

    /// The field a stored name denotes (`None` for a name no writer produces).
    pub fn parse(key: &str) -> Option<Field> {
        if let Some(f) = Field::UNIT.into_iter().find(|f| f.key() == key) {
            return Some(f);
        }
        if let Some((kind, name)) = key.split_once(':')
            && !kind.is_empty()
            && !name.is_empty()
            && kind.bytes().all(|b| b.is_ascii_lowercase() || b == b'_')
        {
            return Some(Field::own(kind, name));
        }
        if let Some(p) = McPart::parse(key) {
            return Some(Field::McPart(p));
        }
        let (head, rest) = key.split_once('/')?;
        let muscle = rest.to_string();
        match head {
            "activation" => return Some(Field::Activation { muscle }),
            "lower" | "upper" => {
                let bound = Bound::parse(head)?;
                return Some(Field::Bound { bound, muscle });
            }
            "curve" => {
                let (what, muscle) = rest.split_once('/')?;
                let muscle = muscle.to_string();
                return match what.strip_suffix("_offsets") {
                    Some(b) => Some(Field::CurveOffsets {
                        bound: Bound::parse(b)?,
                        muscle,
                    }),
                    None => Some(Field::CurvePoints {
                        bound: Bound::parse(what)?,
                        muscle,
                    }),
                };
            }
            "samples" => return rest.parse().ok().map(Field::Samples),
            _ => {}
        }
        let index = |s: &str| s.parse::<usize>().ok().filter(|i| i.to_string() == s);
        if let Some(i) = head.strip_prefix("model").and_then(index) {
            return match rest {
                "max_force" => Some(Field::ModelMaxForce(i)),
                "status" => Some(Field::ModelStatus(i)),
                _ => None,
            };
        }
        let model = index(head)?;
        let array = PartArray::ALL.into_iter().find(|a| a.name() == rest)?;
        Some(Field::Part { model, array })
    }
}

impl fmt::Display for Field {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Field::Directions => f.write_str("directions"),
            Field::LatDeg => f.write_str("lat_deg"),
            Field::LonDeg => f.write_str("lon_deg"),
            Field::MaxForce => f.write_str("max_force"),
            Field::MinForce => f.write_str("min_force"),
            Field::Status => f.write_str("status"),
            Field::AlphaStatus => f.write_str("alpha_status"),
            Field::WidthAtMax => f.write_str("width_at_max"),
            Field::Activation { muscle } => write!(f, "activation/{muscle}"),
            Field::Bound { bound, muscle } => write!(f, "{}/{muscle}", bound.name()),
            Field::CurvePoints { bound, muscle } => write!(f, "curve/{}/{muscle}", bound.name()),
            Field::CurveOffsets { bound, muscle } => {
                write!(f, "curve/{}_offsets/{muscle}", bound.name())
            }
            Field::StatMaxForce(s) => write!(f, "{}_max_force", s.name()),
            Field::StatBound(s, b) => write!(f, "{}_{}", s.name(), b.name()),
            Field::ModelMaxForce(i) => write!(f, "model{i}/max_force"),
            Field::ModelStatus(i) => write!(f, "model{i}/status"),
            Field::Samples(t) => write!(f, "samples/{t}"),
            Field::Part { model, array } => write!(f, "{model}/{}", array.name()),
            Field::McPart(p) => f.write_str(p.name()),
            Field::Own { kind, name } => write!(f, "{kind}:{name}"),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn every_field() -> Vec<Field> {
        let m = || "flexor/digitorum".to_string();
        let mut all = Field::UNIT.to_vec();
        all.extend([
            Field::Activation { muscle: m() },
            Field::ModelMaxForce(12),
            Field::ModelStatus(0),
            Field::Samples(3),
        ]);
        for bound in Bound::BOTH {
            all.push(Field::Bound { bound, muscle: m() });
            all.push(Field::CurvePoints { bound, muscle: m() });
            all.push(Field::CurveOffsets { bound, muscle: m() });
        }
        for array in PartArray::ALL {
            all.push(Field::Part { model: 2, array });
        }
        all.extend([McPart::Nominal, McPart::Forces].map(Field::McPart));
        all.push(Field::own("motion_feasibility", "lower/flexor:digitorum"));
        for c in crate::velocity::monte_carlo::Partial::COLUMNS {
            all.push(Field::McPart(McPart::Accumulator(c)));
        }
        all
    }

    #[test]
    fn every_field_round_trips_through_its_key() {
        let all = every_field();
        for f in &all {
            assert_eq!(Field::parse(&f.key()).as_ref(), Some(f), "{}", f.key());
        }
        let mut keys: Vec<String> = all.iter().map(Field::key).collect();
        keys.sort();
        keys.dedup();
        assert_eq!(keys.len(), all.len(), "two fields share a key");
    }

    #[test]
    fn keys_are_the_stored_names_of_earlier_revisions() {
        let sol = || "sol".to_string();
        for (f, key) in [
            (
                Field::Bound {
                    bound: Bound::Lower,
                    muscle: sol(),
                },
                "lower/sol",
            ),
            (
                Field::CurveOffsets {
                    bound: Bound::Upper,
                    muscle: sol(),
                },
                "curve/upper_offsets/sol",
            ),
            (
                Field::CurvePoints {
                    bound: Bound::Lower,
                    muscle: sol(),
                },
                "curve/lower/sol",
            ),
            (Field::ModelMaxForce(1), "model1/max_force"),
            (Field::StatBound(Stat::Sd, Bound::Upper), "sd_upper"),
            (Field::StatMaxForce(Stat::Mean), "mean_max_force"),
            (Field::Activation { muscle: sol() }, "activation/sol"),
            (
                Field::Part {
                    model: 0,
                    array: PartArray::Bound(Bound::Upper),
                },
                "0/upper",
            ),
            (Field::Samples(0), "samples/0"),
        ] {
            assert_eq!(f.key(), key);
        }
        for unknown in [
            "",
            "nope",
            "x/1",
            "model01/max_force",
            "curve/side/sol",
            "1/nope",
            ":x",
            "k:",
            "Kind:x",
            "a/b:c",
        ] {
            assert_eq!(Field::parse(unknown), None, "{unknown}");
        }
    }
}
