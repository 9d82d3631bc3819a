//! Property tests (proptest): content ids do not depend on how a document is
//! spelled, and canonical job parameters are a fixed point of `prepare`.
//!
//! - A model written with its object keys in another order, other whitespace and
//!   other spellings of the same numbers (`1`, `1.0`, `1e0`, `10E-1`) has the same
//!   content id.
//! - For random valid job bodies (direction sets, alphas, muscles, activation
//!   limits, solvers, and the other kinds), `prepare(body)` gives canonical
//!   parameters `p` with `prepare(p)` giving `p` and the same id again; the body
//!   respelled the same ways also gives that id.

use musclefeas::jobs::inputs::MemoryInputs;
use musclefeas::jobs::spec::prepare;
use musclefeas::model::{LimbModel, Motion, content_id};
use musclefeas::numerics::splitmix::SplitMix64;
use proptest::prelude::*;
use serde_json::{Value, json};

/// The service's SplitMix64 drives the respelling, so each proptest case is
/// reproducible from its seed.
struct Mix(SplitMix64);

impl Mix {
    fn below(&mut self, n: usize) -> usize {
        (self.0.next_u64() % n as u64) as usize
    }
}

/// JSON text of `v` with keys shuffled, random whitespace and a random one of
/// several exact spellings for each number.
fn respell(v: &Value, rng: &mut Mix) -> String {
    fn ws(rng: &mut Mix, out: &mut String) {
        const W: [&str; 5] = ["", " ", "\n", "\t", "\r\n  "];
        out.push_str(W[rng.below(W.len())]);
    }
    fn number(x: f64, rng: &mut Mix) -> String {
        let shortest = format!("{x:?}"); // e.g. 0.0213, 1.0, 1e-7
        let sci = format!("{x:e}"); // e.g. 2.13e-2, 1e0
        let mut options = vec![
            shortest,
            sci.clone(),
            sci.replace('e', "E+").replace("E+-", "E-"),
        ];
        if x.fract() == 0.0 && x.abs() < 1e15 {
            options.push(format!("{}", x as i64));
            options.push(format!("{}.00e0", x as i64));
        }
        options.swap_remove(rng.below(options.len()))
    }
    fn write(v: &Value, rng: &mut Mix, out: &mut String) {
        ws(rng, out);
        match v {
            Value::Object(m) => {
                let mut keys: Vec<&String> = m.keys().collect();
                for i in (1..keys.len()).rev() {
                    keys.swap(i, rng.below(i + 1));
                }
                out.push('{');
                for (i, k) in keys.iter().enumerate() {
                    if i > 0 {
                        out.push(',');
                    }
                    ws(rng, out);
                    out.push_str(&serde_json::to_string(k).unwrap());
                    ws(rng, out);
                    out.push(':');
                    write(&m[*k], rng, out);
                }
                ws(rng, out);
                out.push('}');
            }
            Value::Array(a) => {
                out.push('[');
                for (i, x) in a.iter().enumerate() {
                    if i > 0 {
                        out.push(',');
                    }
                    write(x, rng, out);
                }
                ws(rng, out);
                out.push(']');
            }
            // Integers (counts, seeds) are integers by type: `36.0` is not a count.
            Value::Number(n) if n.is_u64() || n.is_i64() => out.push_str(&n.to_string()),
            Value::Number(n) => match n.as_f64() {
                Some(x) => out.push_str(&number(x, rng)),
                None => out.push_str(&n.to_string()),
            },
            other => out.push_str(&other.to_string()),
        }
        ws(rng, out);
    }
    let mut out = String::new();
    write(v, rng, &mut out);
    out
}

fn model_id(bytes: &[u8]) -> String {
    let m = LimbModel::from_json_bytes(bytes).expect("valid model");
    content_id("m_", &m.to_canonical_json())
}

fn demo_model() -> Value {
    serde_json::from_slice(include_bytes!("../examples/demo-leg.json")).unwrap()
}

/// A finite number that is "nice" (integer-valued), short decimal or arbitrary.
fn number(lo: f64, hi: f64) -> impl Strategy<Value = f64> {
    prop_oneof![
        ((lo.ceil() as i64)..=(hi.floor() as i64)).prop_map(|i| i as f64),
        (lo..hi).prop_map(|x| (x * 1000.0).round() / 1000.0),
        lo..hi,
    ]
}

/// A random valid model: 1-4 dofs, 1-6 muscles, a Jacobian.
fn random_model() -> impl Strategy<Value = Value> {
    (1usize..=4, 1usize..=6).prop_flat_map(|(m, n)| {
        (
            prop::collection::vec(number(1.0, 2000.0), n),
            prop::collection::vec(prop::option::of(number(0.0, 1.0)), n),
            prop::collection::vec(prop::collection::vec(number(-0.1, 0.1), n), m),
            prop::collection::vec(prop::collection::vec(number(-1.0, 1.0), m), 6),
            prop::collection::vec(number(-90.0, 90.0), m),
        )
            .prop_map(move |(f, scale, r, j, posture)| {
                let muscles: Vec<Value> = (0..n)
                    .map(|k| {
                        let mut mu = json!({"name": format!("mu{k}"), "max_isometric_force": f[k]});
                        if let Some(s) = scale[k].filter(|s| *s > 0.0) {
                            mu["force_scale"] = json!(s);
                        }
                        mu
                    })
                    .collect();
                json!({
                    "name": "random",
                    "dofs": (0..m).map(|i| format!("q{i}")).collect::<Vec<_>>(),
                    "muscles": muscles,
                    "moment_arms": r,
                    "posture_deg": posture,
                    "endpoint_jacobian": j,
                })
            })
    })
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 256, failure_persistence: None, ..ProptestConfig::default() })]

    #[test]
    fn demo_model_id_ignores_key_order_whitespace_and_number_spelling(seed in any::<u64>()) {
        let v = demo_model();
        let plain = serde_json::to_vec(&v).unwrap();
        let text = respell(&v, &mut Mix(SplitMix64::new(seed)));
        prop_assert_eq!(model_id(text.as_bytes()), model_id(&plain), "{}", text);
    }

    #[test]
    fn random_model_id_ignores_key_order_whitespace_and_number_spelling(
        v in random_model(), seed in any::<u64>()
    ) {
        let plain = serde_json::to_vec(&v).unwrap();
        let id = model_id(&plain);
        let text = respell(&v, &mut Mix(SplitMix64::new(seed)));
        prop_assert_eq!(model_id(text.as_bytes()), id.clone(), "{}", text);
        // The canonical JSON is itself a model with the same id.
        let canonical = LimbModel::from_json_bytes(&plain).unwrap().to_canonical_json();
        prop_assert_eq!(model_id(&serde_json::to_vec(&canonical).unwrap()), id);
    }
}

/// The demo model and motion under their content ids, as `load_inputs` in
/// src/main.rs holds command-line inputs.
fn inputs() -> (MemoryInputs, String, String) {
    let mut inputs = MemoryInputs::default();
    let model = LimbModel::from_json_bytes(include_bytes!("../examples/demo-leg.json")).unwrap();
    let c = model.to_canonical_json();
    let model_id = content_id("m_", &c);
    inputs
        .0
        .insert(model_id.clone(), serde_json::to_vec(&c).unwrap());
    let motion = Motion::from_bytes(include_bytes!("../examples/demo-motion.json")).unwrap();
    let c = motion.to_canonical_json();
    let motion_id = content_id("mo_", &c);
    inputs
        .0
        .insert(motion_id.clone(), serde_json::to_vec(&c).unwrap());
    (inputs, model_id, motion_id)
}

const DEMO_MUSCLES: [&str; 8] = [
    "flexor",
    "extensor",
    "adductor",
    "abductor",
    "knee_flexor",
    "knee_extensor",
    "plantarflexor",
    "dorsiflexor",
];

fn vec3() -> impl Strategy<Value = [f64; 3]> {
    [number(-5.0, 5.0), number(-5.0, 5.0), number(-5.0, 5.0)]
        .prop_filter("non-zero", |v| v.iter().map(|x| x * x).sum::<f64>() > 1e-6)
}

fn directions() -> impl Strategy<Value = Value> {
    prop_oneof![
        (1usize..300).prop_map(|n| json!({"fibonacci": n})),
        prop::collection::vec(vec3(), 1..20).prop_map(|p| json!({"points": p})),
        (1usize..100, vec3()).prop_map(|(n, v)| json!({"circle": {"count": n, "normal": v}})),
    ]
}

fn limits() -> impl Strategy<Value = Value> {
    prop::collection::btree_map(
        prop::sample::select(DEMO_MUSCLES.to_vec()),
        (number(0.0, 1.0), number(0.0, 1.0)).prop_map(|(a, b)| [a.min(b), a.max(b)]),
        0..4,
    )
    .prop_map(|m| json!(m))
}

/// Random valid bodies of every kind but `vectormap_stats`' many-model case.
fn job_body(model: String, motion: String) -> impl Strategy<Value = Value> {
    let m = model.clone();
    let vectormap = (
        directions(),
        prop::option::of(prop::collection::vec(
            number(0.01, 1.0).prop_filter("> 0", |a| *a > 0.0),
            0..8,
        )),
        prop::option::of(prop::sample::subsequence(DEMO_MUSCLES.to_vec(), 0..=8)),
        prop::option::of(limits()),
        prop::option::of(prop::sample::select(vec!["fast", "reference"])),
    )
        .prop_map(move |(d, alphas, muscles, lim, solver)| {
            let mut b = json!({"kind": "vectormap", "model": m, "directions": d});
            if let Some(a) = alphas {
                b["alphas"] = json!(a);
            }
            if let Some(ms) = muscles {
                b["muscles"] = json!(ms);
            }
            if let Some(l) = lim {
                b["activation_limits"] = l;
            }
            if let Some(s) = solver {
                b["solver"] = json!(s);
            }
            b
        });
    let m = model.clone();
    let stats = (
        directions(),
        prop::option::of(prop::collection::vec(number(0.05, 1.0), 1..4)),
    )
        .prop_map(move |(d, alphas)| {
            let mut b = json!({"kind": "vectormap_stats", "models": [m, m], "directions": d});
            if let Some(a) = alphas {
                b["alphas"] = json!(a);
            }
            b
        });
    let m = model.clone();
    let optimum =
        (vec3(), number(0.01, 1.0), prop::option::of(limits())).prop_map(move |(d, alpha, lim)| {
            let mut b = json!({"kind": "optimum", "model": m, "direction": d,
                               "alpha": alpha.max(0.01)});
            if let Some(l) = lim {
                b["activation_limits"] = l;
            }
            b
        });
    let m = model.clone();
    let polytope = prop::option::of(limits()).prop_map(move |lim| {
        let mut b = json!({"kind": "polytope", "model": m});
        if let Some(l) = lim {
            b["activation_limits"] = l;
        }
        b
    });
    let m = model.clone();
    let mc = (directions(), 1u64..20, number(0.0, 0.9), any::<u32>()).prop_map(
        move |(d, it, spread, seed)| {
            json!({"kind": "force_monte_carlo", "model": m, "directions": d,
                   "iterations": it, "moment_arm_spread": spread, "seed": seed})
        },
    );
    let velocity = (
        number(0.5, 20.0),
        prop::option::of((1u64..50, number(0.0, 0.9), any::<u32>())),
    )
        .prop_map(move |(threshold, mc)| {
            let mut b = json!({"kind": "fiber_velocity", "model": model, "motion": motion,
                               "threshold": threshold.max(0.5)});
            if let Some((it, spread, seed)) = mc {
                b["monte_carlo"] =
                    json!({"iterations": it, "moment_arm_spread": spread, "seed": seed});
            }
            b
        });
    prop_oneof![vectormap, stats, optimum, polytope, mc, velocity]
}

fn block_on<F: std::future::Future>(f: F) -> F::Output {
    tokio::runtime::Builder::new_current_thread()
        .build()
        .unwrap()
        .block_on(f)
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 512, failure_persistence: None, ..ProptestConfig::default() })]

    #[test]
    fn canonical_job_parameters_round_trip(
        (body, seed) in {
            let (_, model, motion) = inputs();
            (job_body(model, motion), any::<u64>())
        }
    ) {
        let (inputs, _, _) = inputs();
        block_on(async {
            let first = prepare(&body, &inputs).await;
            let Ok(first) = first else {
                // Random limits may make an optimum or polytope infeasible; only
                // accepted requests have canonical parameters.
                return Ok(());
            };
            let again = prepare(&first.params, &inputs).await.expect("canonical parameters are valid");
            prop_assert_eq!(&again.params, &first.params);
            prop_assert_eq!(&again.id, &first.id);
            let text = respell(&body, &mut Mix(SplitMix64::new(seed)));
            let respelled: Value = serde_json::from_str(&text).unwrap();
            let third = prepare(&respelled, &inputs).await.expect("respelled body is valid");
            prop_assert_eq!(&third.id, &first.id, "{}", text);
            Ok(())
        })?;
    }

    #[test]
    fn equivalent_direction_sets_and_limits_give_one_id(
        n in 1usize..200, scale_exp in -3i32..4, shift in 0usize..8
    ) {
        let (inputs, model, _) = inputs();
        block_on(async {
            // A Fibonacci lattice given as its points, scaled by a power of two.
            let lattice = musclefeas::sphere::Directions::fibonacci(n);
            let s = 2f64.powi(scale_exp);
            let points: Vec<[f64; 3]> = lattice.as_arrays().iter().map(|p| [p[0] * s, p[1] * s, p[2] * s]).collect();
            let a = json!({"kind": "vectormap", "model": model, "directions": {"fibonacci": n},
                           "alphas": [0.5, 1], "activation_limits": {"flexor": [0, 0.5]}});
            let mut b = a.clone();
            b["directions"] = json!({"points": points});
            // Alphas repeated and out of order; limits spelled as floats.
            b["alphas"] = json!([1.0, 0.5, 1e0, 0.50]);
            b["activation_limits"] = json!({"flexor": [0.0, 5e-1]});
            // Muscles named in any order (a rotation of the full list) are all muscles.
            let mut muscles = DEMO_MUSCLES.to_vec();
            muscles.rotate_left(shift);
            b["muscles"] = json!(muscles);
            let pa = prepare(&a, &inputs).await.expect("valid");
            let pb = prepare(&b, &inputs).await.expect("valid");
            prop_assert_eq!(&pa.params, &pb.params);
            prop_assert_eq!(pa.id, pb.id);
            Ok(())
        })?;
    }
}

/// Found by the motion fuzz target: an OpenSim header name (or column label)
/// longer than the JSON form allows parsed, but its canonical JSON did not.
#[test]
fn opensim_names_obey_the_json_limits() {
    let long = "n".repeat(201);
    let text = format!("{long}\ninDegrees=yes\nendheader\ntime\tq1\n0\t1\n0.1\t3\n");
    let e = Motion::from_opensim(&text).unwrap_err();
    assert_eq!(e.0[0].path, "line 1", "{e:?}");
    let text = format!("x\ninDegrees=yes\nendheader\ntime\t{long}\n0\t1\n0.1\t3\n");
    assert!(Motion::from_opensim(&text).is_err());
    let ok = Motion::from_opensim("x\ninDegrees=yes\nendheader\ntime\tq1\n0\t1\n0.1\t3\n").unwrap();
    Motion::from_value(&ok.to_canonical_json()).unwrap();
}
