//! The 3-D feasible force set (FFS, the paper's Figure 2 centre) as an exact
//! convex polytope, and its slice by a plane through the origin (Figure 2 left).
//!
//! FFS = { f : A a = J_v^T f,  lo <= a <= hi }   (A = R diag(F)).
//!
//! Support function: h(u) = max u^T f over the FFS, the LP in x = (a, f)
//!   min -u^T f  s.t.  [A | -J_v^T] x = 0,  lo <= a <= hi,  f free.
//! Its optimal f is a boundary point with u^T f = h(u).
//!
//! Construction (outer/inner refinement): the hull H of support points is inside
//! the FFS. For each facet n^T x = b of H, if h(n) > b + tol the support point in
//! direction n is added; otherwise the facet is certified, because then
//! FFS ⊂ { x : n^T x <= b + tol } for every facet. When all facets are certified,
//! H ⊂ FFS ⊂ H expanded by tol along every facet normal, i.e. H is the polytope to
//! within tol (tol = relative tolerance x the largest support value found).
//!
//! Ray query: c_max(d) = max { c : c d in H } = min over facets with n.d > 0 of b / (n.d),
//! an independent second method for the max force c(d).

use nalgebra::{DMatrix, Vector2, Vector3};
use rayon::prelude::*;
use serde_json::{Value, json};

use super::hull::{Hull, HullError, convex_hull_checked};
use super::problem::{ActivationLimits, ForceProblem};
use crate::control::{Cancelled, Control};
use crate::lp::{BoxLp, LpError, LpSolver, LpStatus};
use crate::numerics::splitmix::SplitMix64;
use crate::sphere::{Directions, plane_basis};

/// Default relative refinement tolerance (of the largest support value).
pub const DEFAULT_TOLERANCE: f64 = 1e-9;
/// Smallest and largest accepted relative tolerance.
pub const TOLERANCE_RANGE: (f64, f64) = (1e-12, 1e-2);
/// Fibonacci directions whose support points seed the hull.
pub const INITIAL_DIRECTIONS: usize = 64;
/// Cap on support LPs (each ~0.1 ms with clarabel); a polytope needing more is an error.
pub const MAX_SUPPORT_LPS: usize = 200_000;
/// LPs per solver in a parallel batch (fixed, so results do not depend on the thread count).
const BATCH_CHUNK: usize = 32;

/// Why no polytope was produced.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PolytopeError {
    #[error("no activation within the limits holds zero endpoint force: the force set is empty")]
    Empty,
    #[error(
        "the force set is unbounded: J_v^T has a null space, so the structure carries some forces"
    )]
    Unbounded,
    #[error("the force set is degenerate: {0}")]
    Degenerate(HullError),
    #[error("a support LP failed: {0}")]
    Solver(LpError),
    #[error("refinement needed more than {0} support LPs")]
    TooManyLps(usize),
    #[error(transparent)]
    Cancelled(#[from] Cancelled),
}

/// How finely to refine.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PolytopeSpec {
    /// Relative tolerance: facets are certified to tol = tolerance x max h(u).
    pub tolerance: f64,
    pub initial_directions: usize,
}

impl Default for PolytopeSpec {
    fn default() -> Self {
        PolytopeSpec {
            tolerance: DEFAULT_TOLERANCE,
            initial_directions: INITIAL_DIRECTIONS,
        }
    }
}

/// The feasible force set as a polytope (newtons).
#[derive(Debug, Clone, PartialEq)]
pub struct Polytope {
    /// Extreme points (vertices of the polytope).
    pub vertices: Vec<Vector3<f64>>,
    /// Triangles of vertex indices, counter-clockwise seen from outside.
    pub facets: Vec<[usize; 3]>,
    /// Outward unit normal and offset per facet: n . x <= b on the polytope.
    pub normals: Vec<Vector3<f64>>,
    pub offsets: Vec<f64>,
    /// Cubic newtons.
    pub volume: f64,
    /// The absolute tolerance tol (N) every facet was certified to.
    pub tolerance: f64,
    /// max over the returned facets of h(n) - b (N), measured by a final support LP
    /// per facet: the polytope contains the true set expanded by at most this along
    /// each facet normal (<= tol up to solver accuracy).
    pub max_excess: f64,
    /// Support LPs solved.
    pub support_lps: usize,
    /// Refinement rounds.
    pub rounds: usize,
}

/// Scratch of one support-LP solver.
struct SupportWs {
    /// [A | -J_v^T], m x (n + 3).
    aug: DMatrix<f64>,
    lower: Vec<f64>,
    upper: Vec<f64>,
    cost: Vec<f64>,
    zeros: Vec<f64>,
    x: Vec<f64>,
}

impl SupportWs {
    fn new(p: &ForceProblem) -> Self {
        let (m, n) = p.a.shape();
        let mut aug = DMatrix::zeros(m, n + 3);
        aug.columns_mut(0, n).copy_from(&p.a);
        aug.columns_mut(n, 3).copy_from(&(-&p.jv_t));
        let mut lower = p.lower.clone();
        lower.extend([f64::NEG_INFINITY; 3]);
        let mut upper = p.upper.clone();
        upper.extend([f64::INFINITY; 3]);
        SupportWs {
            aug,
            lower,
            upper,
            cost: vec![0.0; n + 3],
            zeros: vec![0.0; m],
            x: vec![0.0; n + 3],
        }
    }
}

/// The support point: argmax u^T f over the FFS (one of them if not unique).
fn support_point(
    p: &ForceProblem,
    u: &Vector3<f64>,
    solver: &mut dyn LpSolver,
    ws: &mut SupportWs,
) -> Result<Vector3<f64>, PolytopeError> {
    let n = p.n_muscles();
    ws.cost[n..].copy_from_slice(&[-u.x, -u.y, -u.z]);
    let lp = BoxLp {
        a: &ws.aug,
        b: &ws.zeros,
        cost: &ws.cost,
        lower: &ws.lower,
        upper: &ws.upper,
    };
    match solver.solve(0, &lp, &mut ws.x) {
        Ok(LpStatus::Optimal { .. }) => Ok(Vector3::new(ws.x[n], ws.x[n + 1], ws.x[n + 2])),
        Ok(LpStatus::Infeasible) => Err(PolytopeError::Empty),
        Ok(LpStatus::Unbounded) => Err(PolytopeError::Unbounded),
        Err(e) => Err(PolytopeError::Solver(e)),
    }
}

/// Support points of a batch of directions, in parallel over fixed-size chunks.
fn support_batch(
    p: &ForceProblem,
    dirs: &[Vector3<f64>],
    make_solver: &(dyn Fn() -> Box<dyn LpSolver> + Sync),
    control: &Control,
) -> Result<Vec<Vector3<f64>>, PolytopeError> {
    let out: Vec<Vec<Vector3<f64>>> = dirs
        .par_chunks(BATCH_CHUNK)
        .map(|chunk| {
            let mut solver = make_solver();
            let mut ws = SupportWs::new(p);
            chunk
                .iter()
                .map(|u| {
                    control.check()?;
                    let x = support_point(p, u, solver.as_mut(), &mut ws)?;
                    control.advance(1);
                    Ok(x)
                })
                .collect::<Result<Vec<_>, PolytopeError>>()
        })
        .collect::<Result<_, _>>()?;
    Ok(out.into_iter().flatten().collect())
}

/// A vertex is extreme iff the normals of its incident facets span 3 dimensions
/// (smallest eigenvalue of sum n n^T above ANGLE^2); otherwise it lies on an edge
/// or in a facet of the polytope (an interior-point solver returns such points
/// when the optimal face is not a vertex).
const EXTREME_ANGLE: f64 = 1e-5;

fn extreme_vertices(h: &Hull) -> Vec<usize> {
    let mut gram: std::collections::BTreeMap<usize, nalgebra::Matrix3<f64>> = h
        .vertices
        .iter()
        .map(|&v| (v, nalgebra::Matrix3::zeros()))
        .collect();
    for (f, n) in h.facets.iter().zip(&h.normals) {
        for v in f {
            *gram.get_mut(v).expect("hull vertex") += n * n.transpose();
        }
    }
    gram.into_iter()
        .filter(|(_, g)| g.symmetric_eigenvalues().min() > EXTREME_ANGLE * EXTREME_ANGLE)
        .map(|(v, _)| v)
        .collect()
}

/// The feasible force set of `p` as a polytope, refined until every facet is
/// certified to `spec.tolerance` (see the module doc). Progress advances by one
/// per support LP (the total is not known in advance; the caller may set an estimate).
pub fn feasible_force_polytope(
    p: &ForceProblem,
    spec: &PolytopeSpec,
    make_solver: &(dyn Fn() -> Box<dyn LpSolver> + Sync),
    control: &Control,
) -> Result<Polytope, PolytopeError> {
    let seed = Directions::fibonacci(spec.initial_directions.max(4));
    let points = support_batch(p, &seed.0, make_solver, control)?;
    let mut lps = points.len();
    let scale = seed
        .0
        .iter()
        .zip(&points)
        .map(|(u, x)| u.dot(x).abs())
        .fold(0.0, f64::max);
    if scale == 0.0 {
        return Err(PolytopeError::Degenerate(HullError::Degenerate {
            dimension: 0,
        }));
    }
    let tol = spec.tolerance * scale;
    let eps = HULL_EPS * scale;
    // Many seed directions share a vertex: keep one copy of points closer than tol.
    let mut unique: Vec<Vector3<f64>> = Vec::with_capacity(points.len());
    for x in points {
        if unique.iter().all(|y| (x - y).norm() > tol) {
            unique.push(x);
        }
    }
    let points = unique;
    let mut rounds = 0;
    let (hull, jog) = refine(
        p,
        points,
        tol,
        eps,
        &mut lps,
        &mut rounds,
        make_solver,
        control,
    )?;
    // Drop points that lie on edges or in facets, then refine again: if the filter
    // removed a real vertex, its support point comes back.
    let keep = extreme_vertices(&hull);
    let kept: Vec<Vector3<f64>> = keep.iter().map(|&i| jog[i]).collect();
    let (hull, vertices) = refine(
        p,
        kept,
        tol,
        eps,
        &mut lps,
        &mut rounds,
        make_solver,
        control,
    )?;
    let found = support_batch(p, &hull.normals, make_solver, control)?;
    lps += found.len();
    let max_excess = hull
        .normals
        .iter()
        .zip(&hull.offsets)
        .zip(&found)
        .map(|((n, b), x)| n.dot(x) - b)
        .fold(f64::NEG_INFINITY, f64::max);
    // The final hull may skip points within eps of it; renumber to used vertices.
    let mut index = vec![usize::MAX; vertices.len()];
    for (new, &old) in hull.vertices.iter().enumerate() {
        index[old] = new;
    }
    let volume = hull.volume(&vertices);
    Ok(Polytope {
        vertices: hull.vertices.iter().map(|&i| vertices[i]).collect(),
        facets: hull
            .facets
            .iter()
            .map(|f| [index[f[0]], index[f[1]], index[f[2]]])
            .collect(),
        normals: hull.normals,
        offsets: hull.offsets,
        volume,
        tolerance: tol,
        max_excess,
        support_lps: lps,
        rounds,
    })
}

/// Hull of `points` refined by support LPs in facet-normal directions until no
/// facet's support value exceeds the hull's own (max over its vertices) by tol.
#[allow(clippy::too_many_arguments)]
fn refine(
    p: &ForceProblem,
    mut points: Vec<Vector3<f64>>,
    tol: f64,
    eps: f64,
    lps: &mut usize,
    rounds: &mut usize,
    make_solver: &(dyn Fn() -> Box<dyn LpSolver> + Sync),
    control: &Control,
) -> Result<(Hull, Vec<Vector3<f64>>), PolytopeError> {
    // Facets already certified, by their sorted vertex triple (points never move).
    let mut certified = std::collections::HashSet::new();
    loop {
        *rounds += 1;
        let (hull, jog) = joggled_hull(&points, eps, tol)?;
        let todo: Vec<usize> = (0..hull.facets.len())
            .filter(|&f| !certified.contains(&sorted(hull.facets[f])))
            .collect();
        if todo.is_empty() {
            return Ok((hull, jog));
        }
        *lps += todo.len();
        if *lps > MAX_SUPPORT_LPS {
            return Err(PolytopeError::TooManyLps(MAX_SUPPORT_LPS));
        }
        let normals: Vec<Vector3<f64>> = todo.iter().map(|&f| hull.normals[f]).collect();
        let found = support_batch(p, &normals, make_solver, control)?;
        let mut added = 0;
        for (&f, x) in todo.iter().zip(found) {
            // Compare with the hull's own support value, not the facet's plane: for
            // a needle facet the computed normal is inaccurate, and the support point
            // is then an existing vertex that only looks outside the tilted plane.
            let n = hull.normals[f];
            let h_hull = hull
                .vertices
                .iter()
                .map(|&i| n.dot(&jog[i]))
                .fold(f64::NEG_INFINITY, f64::max);
            if n.dot(&x) - h_hull > tol {
                // Several facets of one round often share their support vertex.
                if points.iter().all(|y| (x - y).norm() > tol) {
                    points.push(x);
                    added += 1;
                }
            } else {
                certified.insert(sorted(hull.facets[f]));
            }
        }
        if added == 0 {
            return Ok((hull, jog));
        }
    }
}

/// Hull tolerance relative to the polytope's size: near round-off, as the hull
/// needs (its input is joggled into general position first).
const HULL_EPS: f64 = 1e-13;
/// Joggle amplitude as a fraction of the refinement tolerance tol.
const JOGGLE: f64 = 0.1;

/// The hull of `points` after moving each by a deterministic pseudo-random offset
/// in [-delta, delta]^3, delta = JOGGLE tol (Qhull's `QJ`): support points of
/// facet-normal directions are often coplanar or on edges, which breaks any
/// tolerance-based hull; joggled, they are in general position. On a topology
/// failure a new joggle (then a 10x larger one) is tried. Returns the hull and the
/// joggled points it indexes; every vertex is within sqrt(3) delta of a support point.
fn joggled_hull(
    points: &[Vector3<f64>],
    eps: f64,
    tol: f64,
) -> Result<(Hull, Vec<Vector3<f64>>), PolytopeError> {
    let mut last = HullError::Topology(0);
    for attempt in 0..4u64 {
        let delta = JOGGLE * tol * if attempt < 2 { 1.0 } else { 10.0 };
        let mut rng = SplitMix64::stream(0x4a6f_6767_6c65, attempt);
        let jog: Vec<Vector3<f64>> = points
            .iter()
            .map(|x| {
                let mut r = || delta * (2.0 * rng.next_f64() - 1.0);
                x + Vector3::new(r(), r(), r())
            })
            .collect();
        match convex_hull_checked(&jog, eps, tol) {
            Ok(h) => return Ok((h, jog)),
            Err(e @ HullError::Topology(_)) => last = e,
            Err(e) => return Err(PolytopeError::Degenerate(e)),
        }
    }
    Err(PolytopeError::Degenerate(last))
}

fn sorted(mut f: [usize; 3]) -> [usize; 3] {
    f.sort_unstable();
    f
}

impl Polytope {
    /// max { c >= 0 : c d in the polytope } = min over facets with n.d > 0 of b / (n.d);
    /// None if no c >= 0 has c d inside (e.g. activation floors exclude the origin's ray).
    pub fn ray_length(&self, d: &Vector3<f64>) -> Option<f64> {
        let (mut lo, mut hi) = (f64::NEG_INFINITY, f64::INFINITY);
        for (n, &b) in self.normals.iter().zip(&self.offsets) {
            let nd = n.dot(d);
            if nd > 0.0 {
                hi = hi.min(b / nd);
            } else if nd < 0.0 {
                lo = lo.max(b / nd);
            } else if b < -self.tolerance {
                return None;
            }
        }
        // Facet planes are exact only to tol: treat a slightly negative end as 0.
        let slack = self.tolerance / d.norm();
        (hi >= -slack && lo <= hi + slack).then_some(hi.max(0.0))
    }

    /// Whether x is inside, to `tol` along every facet normal.
    pub fn contains(&self, x: &Vector3<f64>, tol: f64) -> bool {
        self.normals
            .iter()
            .zip(&self.offsets)
            .all(|(n, b)| n.dot(x) <= b + tol)
    }

    /// The slice { f in the polytope : normal . f = 0 } (a plane through the origin,
    /// e.g. the sagittal plane for Figure 2 left), as a convex polygon.
    pub fn slice(&self, normal: &Vector3<f64>) -> Polygon {
        let nrm = normal.normalize();
        let (u, v) = plane_basis(&nrm);
        let mut pts: Vec<Vector2<f64>> = Vec::new();
        let s: Vec<f64> = self.vertices.iter().map(|x| nrm.dot(x)).collect();
        for (i, x) in self.vertices.iter().enumerate() {
            if s[i].abs() <= self.tolerance {
                pts.push(Vector2::new(u.dot(x), v.dot(x)));
            }
        }
        for f in &self.facets {
            for k in 0..3 {
                let (i, j) = (f[k], f[(k + 1) % 3]);
                if (s[i] > self.tolerance && s[j] < -self.tolerance)
                    || (s[i] < -self.tolerance && s[j] > self.tolerance)
                {
                    let t = s[i] / (s[i] - s[j]);
                    let x = self.vertices[i] + (self.vertices[j] - self.vertices[i]) * t;
                    pts.push(Vector2::new(u.dot(&x), v.dot(&x)));
                }
            }
        }
        let ring = convex_polygon(pts, self.tolerance);
        Polygon {
            normal: nrm,
            u,
            v,
            vertices: ring.iter().map(|q| u * q.x + v * q.y).collect(),
            planar: ring,
        }
    }

    /// `{"vertices": [[x,y,z]...], "facets": [[i,j,k]...], "volume", ...}` (N, N^3).
    pub fn to_json(&self) -> Value {
        json!({
            "vertices": self.vertices.iter().map(|x| [x.x, x.y, x.z]).collect::<Vec<_>>(),
            "facets": self.facets,
            "normals": self.normals.iter().map(|x| [x.x, x.y, x.z]).collect::<Vec<_>>(),
            "offsets": self.offsets,
            "n_vertices": self.vertices.len(),
            "n_facets": self.facets.len(),
            "volume": self.volume,
            "tolerance": self.tolerance,
            "max_excess": self.max_excess,
            "support_lps": self.support_lps,
            "rounds": self.rounds,
            "units": {"vertices": "N", "volume": "N^3"},
        })
    }
}

/// A convex polygon in a plane through the origin, counter-clockwise about `normal`.
#[derive(Debug, Clone, PartialEq)]
pub struct Polygon {
    pub normal: Vector3<f64>,
    /// In-plane basis, u x v = normal (`sphere::plane_basis`).
    pub u: Vector3<f64>,
    pub v: Vector3<f64>,
    /// Vertices in 3-D (N).
    pub vertices: Vec<Vector3<f64>>,
    /// The same in (u, v) coordinates.
    pub planar: Vec<Vector2<f64>>,
}

impl Polygon {
    /// Shoelace area (N^2).
    pub fn area(&self) -> f64 {
        let k = self.planar.len();
        (0..k)
            .map(|i| {
                let (a, b) = (self.planar[i], self.planar[(i + 1) % k]);
                a.x * b.y - a.y * b.x
            })
            .sum::<f64>()
            / 2.0
    }

    /// max { c >= 0 : c d in the polygon } for an in-plane direction d (its
    /// out-of-plane part is ignored); 0 if the ray misses.
    pub fn ray_length(&self, d: &Vector3<f64>) -> f64 {
        let dd = Vector2::new(self.u.dot(d), self.v.dot(d));
        let k = self.planar.len();
        let mut hi = f64::INFINITY;
        for i in 0..k {
            let (a, b) = (self.planar[i], self.planar[(i + 1) % k]);
            // Outward normal of a CCW edge.
            let e = b - a;
            let n = Vector2::new(e.y, -e.x);
            let nd = n.dot(&dd);
            if nd > 0.0 {
                hi = hi.min(n.dot(&a) / nd);
            }
        }
        if hi.is_finite() { hi.max(0.0) } else { 0.0 }
    }

    pub fn to_json(&self) -> Value {
        let xyz = |x: &Vector3<f64>| [x.x, x.y, x.z];
        json!({
            "normal": xyz(&self.normal),
            "u": xyz(&self.u),
            "v": xyz(&self.v),
            "vertices": self.vertices.iter().map(xyz).collect::<Vec<_>>(),
            "planar": self.planar.iter().map(|q| [q.x, q.y]).collect::<Vec<_>>(),
            "area": self.area(),
        })
    }
}

/// Andrew's monotone chain, CCW, dropping points within `eps` of an edge.
fn convex_polygon(mut pts: Vec<Vector2<f64>>, eps: f64) -> Vec<Vector2<f64>> {
    pts.sort_by(|a, b| a.x.total_cmp(&b.x).then(a.y.total_cmp(&b.y)));
    pts.dedup_by(|a, b| (*a - *b).norm() <= eps);
    if pts.len() < 3 {
        return pts;
    }
    let cross = |o: Vector2<f64>, a: Vector2<f64>, b: Vector2<f64>| {
        (a - o).x * (b - o).y - (a - o).y * (b - o).x
    };
    let mut hull: Vec<Vector2<f64>> = Vec::new();
    for pass in 0..2 {
        let start = hull.len();
        let iter: Box<dyn Iterator<Item = &Vector2<f64>>> = if pass == 0 {
            Box::new(pts.iter())
        } else {
            Box::new(pts.iter().rev())
        };
        for &q in iter {
            while hull.len() >= start + 2 {
                let (o, a) = (hull[hull.len() - 2], hull[hull.len() - 1]);
                if cross(o, a, q) <= eps * (a - o).norm() {
                    hull.pop();
                } else {
                    break;
                }
            }
            hull.push(q);
        }
        hull.pop();
    }
    hull
}

/// Parameters of the `polytope` job kind.
#[derive(Debug, Clone, PartialEq)]
pub struct PolytopeParams {
    /// Model id.
    pub model: String,
    /// Relative refinement tolerance (default `DEFAULT_TOLERANCE`).
    pub tolerance: f64,
    pub activation_limits: ActivationLimits,
    /// Normal of a plane through the origin to slice (e.g. the sagittal plane).
    pub slice_normal: Option<Vector3<f64>>,
}

impl PolytopeParams {
    pub fn spec(&self) -> PolytopeSpec {
        PolytopeSpec {
            tolerance: self.tolerance,
            ..PolytopeSpec::default()
        }
    }
}

/// The `polytope` job's result: the polytope, and the slice if requested.
pub fn polytope_result(poly: &Polytope, slice_normal: Option<&Vector3<f64>>) -> Value {
    let mut o = poly.to_json();
    if let Some(n) = slice_normal {
        o["slice"] = poly.slice(n).to_json();
    }
    o
}
