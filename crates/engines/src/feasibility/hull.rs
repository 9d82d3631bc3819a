//! A 3-D convex hull (quickhull with an explicit tolerance), for the feasible
//! force polytope.
//!
//! Each facet is a triangle (v0, v1, v2) ordered counter-clockwise seen from
//! outside, with outward unit normal n = (v1 - v0) x (v2 - v0) / |.| and offset
//! b = n . v0, so the hull is { x : n_f . x <= b_f for every facet f }.
//!
//! A point counts as outside a facet only if n . x - b > eps; points within eps of
//! the current hull are dropped. The result is therefore the exact hull of a
//! subset of the input that contains every point farther than eps from it.
//!
//! Robustness: eps should be near round-off and the input in general position
//! (no 4 points coplanar to within many eps). Callers with degenerate data joggle
//! it first (as Qhull's `QJ` option does); a broken horizon or a vertex more than
//! 100 eps above a facet is reported as `HullError::Topology`, never returned.

use std::collections::HashMap;

use nalgebra::Vector3;

/// Why no 3-D hull exists.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum HullError {
    #[error("a point has a non-finite coordinate")]
    NonFinite,
    /// All points lie within eps of a set of this dimension (0 point, 1 line, 2 plane).
    #[error("the points span only {dimension} dimension(s) (to within the tolerance)")]
    Degenerate { dimension: usize },
    /// Round-off broke the surface's edge structure (nearly coincident points).
    #[error("hull topology broken by round-off near point {0}; try a larger tolerance")]
    Topology(usize),
}

/// A convex hull: facets index into the caller's point slice.
#[derive(Debug, Clone, PartialEq)]
pub struct Hull {
    /// Indices of the input points that are hull vertices, ascending.
    pub vertices: Vec<usize>,
    /// CCW (outward) triangles of input indices.
    pub facets: Vec<[usize; 3]>,
    /// Outward unit normal per facet.
    pub normals: Vec<Vector3<f64>>,
    /// Plane offset per facet: n . x = b on the facet.
    pub offsets: Vec<f64>,
}

struct Face {
    v: [usize; 3],
    n: Vector3<f64>,
    b: f64,
    outside: Vec<usize>,
    alive: bool,
}

fn plane(p: &[Vector3<f64>], v: [usize; 3]) -> (Vector3<f64>, f64) {
    let (a, b, c) = (p[v[0]], p[v[1]], p[v[2]]);
    let n = (b - a).cross(&(c - a));
    let len = n.norm();
    let n = if len > 0.0 { n / len } else { n };
    // Offset from the centroid of the three points: less sensitive to rounding.
    (n, n.dot(&((a + b + c) / 3.0)))
}

/// The convex hull of `points` with tolerance `eps` (absolute, in the points' units);
/// a vertex more than 100 eps above a facet is a `Topology` error.
pub fn convex_hull(points: &[Vector3<f64>], eps: f64) -> Result<Hull, HullError> {
    convex_hull_checked(points, eps, CONVEXITY_SLACK * eps)
}

/// As `convex_hull`, failing if any vertex is more than `slack` above a facet
/// (needle facets of nearly collinear points have inaccurate normals; the
/// polytope accepts that up to a fraction of its tolerance).
pub fn convex_hull_checked(
    points: &[Vector3<f64>],
    eps: f64,
    slack: f64,
) -> Result<Hull, HullError> {
    if points.iter().any(|p| !p.iter().all(|x| x.is_finite())) {
        return Err(HullError::NonFinite);
    }
    if points.is_empty() {
        return Err(HullError::Degenerate { dimension: 0 });
    }
    let simplex = initial_simplex(points, eps)?;
    let centroid = simplex.iter().map(|&i| points[i]).sum::<Vector3<f64>>() / 4.0;
    let mut faces: Vec<Face> = Vec::new();
    let mut edges: HashMap<(usize, usize), usize> = HashMap::new();
    let add_face = |faces: &mut Vec<Face>, edges: &mut HashMap<(usize, usize), usize>, v| {
        let (n, b) = plane(points, v);
        let id = faces.len();
        for k in 0..3 {
            edges.insert((v[k], v[(k + 1) % 3]), id);
        }
        faces.push(Face {
            v,
            n,
            b,
            outside: Vec::new(),
            alive: true,
        });
        id
    };
    let [s0, s1, s2, s3] = simplex;
    for mut v in [[s0, s1, s2], [s0, s1, s3], [s0, s2, s3], [s1, s2, s3]] {
        let (n, _) = plane(points, v);
        if n.dot(&(centroid - points[v[0]])) > 0.0 {
            v.swap(1, 2);
        }
        add_face(&mut faces, &mut edges, v);
    }
    // Initial outside sets: each point goes to the facet it is farthest above.
    for (i, p) in points.iter().enumerate() {
        if simplex.contains(&i) {
            continue;
        }
        if let Some(f) = farthest_face(&faces, 0..4, p, eps) {
            faces[f].outside.push(i);
        }
    }
    let mut stack: Vec<usize> = (0..4).collect();
    while let Some(f0) = stack.pop() {
        if !faces[f0].alive || faces[f0].outside.is_empty() {
            continue;
        }
        let apex = *faces[f0]
            .outside
            .iter()
            .max_by(|&&a, &&b| {
                let fa = &faces[f0];
                (fa.n.dot(&points[a]) - fa.b).total_cmp(&(fa.n.dot(&points[b]) - fa.b))
            })
            .expect("non-empty");
        let p = points[apex];
        // Visible region: connected facets that p is more than eps above.
        let mut visible = vec![f0];
        let mut is_visible: HashMap<usize, bool> = HashMap::from([(f0, true)]);
        let mut horizon: Vec<(usize, usize)> = Vec::new();
        let mut k = 0;
        while k < visible.len() {
            let f = visible[k];
            k += 1;
            let v = faces[f].v;
            for e in 0..3 {
                let (a, b) = (v[e], v[(e + 1) % 3]);
                let Some(&g) = edges.get(&(b, a)) else {
                    return Err(HullError::Topology(apex));
                };
                let vis = *is_visible
                    .entry(g)
                    .or_insert_with(|| faces[g].n.dot(&p) - faces[g].b > eps);
                if vis {
                    if !visible.contains(&g) {
                        visible.push(g);
                    }
                } else {
                    horizon.push((a, b));
                }
            }
        }
        if !is_simple_cycle(&horizon) {
            return Err(HullError::Topology(apex));
        }
        let mut orphans = Vec::new();
        for &f in &visible {
            faces[f].alive = false;
            let v = faces[f].v;
            for e in 0..3 {
                edges.remove(&(v[e], v[(e + 1) % 3]));
            }
            orphans.append(&mut faces[f].outside);
        }
        let first_new = faces.len();
        for (a, b) in horizon {
            let id = add_face(&mut faces, &mut edges, [a, b, apex]);
            stack.push(id);
        }
        for q in orphans {
            if q == apex {
                continue;
            }
            // In exact arithmetic an orphan outside the new hull is above a new
            // facet; with the eps test it may instead be above an old facet that
            // the apex saw as coplanar, so old facets are searched too.
            let found = farthest_face(&faces, first_new..faces.len(), &points[q], eps)
                .or_else(|| farthest_face(&faces, 0..first_new, &points[q], eps));
            if let Some(f) = found {
                if f < first_new {
                    stack.push(f);
                }
                faces[f].outside.push(q);
            }
        }
    }
    let live: Vec<&Face> = faces.iter().filter(|f| f.alive).collect();
    let mut vertices: Vec<usize> = live.iter().flat_map(|f| f.v).collect();
    vertices.sort_unstable();
    vertices.dedup();
    // Final check: no hull vertex may be clearly above a facet (the vertices'
    // coordinates in three arrays, so the facet-by-vertex products vectorise).
    let coordinate = |c: usize| -> Vec<f64> { vertices.iter().map(|&v| points[v][c]).collect() };
    let (xs, ys, zs) = (coordinate(0), coordinate(1), coordinate(2));
    for f in &live {
        let (n, b) = (f.n, f.b + slack);
        let above = xs.iter().zip(&ys).zip(&zs).fold(false, |any, ((x, y), z)| {
            any | (n.x * x + n.y * y + n.z * z > b)
        });
        if above {
            let v = vertices
                .iter()
                .find(|&&v| f.n.dot(&points[v]) - f.b > slack);
            return Err(HullError::Topology(*v.unwrap_or(&vertices[0])));
        }
    }
    Ok(Hull {
        vertices,
        facets: live.iter().map(|f| f.v).collect(),
        normals: live.iter().map(|f| f.n).collect(),
        offsets: live.iter().map(|f| f.b).collect(),
    })
}

/// How far (in units of eps) a vertex may sit above a facet in `convex_hull`.
const CONVEXITY_SLACK: f64 = 100.0;

/// Whether the directed horizon edges form one closed loop.
fn is_simple_cycle(edges: &[(usize, usize)]) -> bool {
    let next: HashMap<usize, usize> = edges.iter().copied().collect();
    if next.len() != edges.len() || edges.is_empty() {
        return false;
    }
    let start = edges[0].0;
    let mut v = start;
    for _ in 0..edges.len() {
        match next.get(&v) {
            Some(&w) => v = w,
            None => return false,
        }
    }
    v == start && {
        // All edges visited: walk again counting steps to return.
        let mut steps = 1;
        let mut w = next[&start];
        while w != start {
            w = next[&w];
            steps += 1;
        }
        steps == edges.len()
    }
}

fn farthest_face(
    faces: &[Face],
    range: std::ops::Range<usize>,
    p: &Vector3<f64>,
    eps: f64,
) -> Option<usize> {
    let mut best = None;
    let mut best_d = eps;
    for f in range {
        if !faces[f].alive {
            continue;
        }
        let d = faces[f].n.dot(p) - faces[f].b;
        if d > best_d {
            best_d = d;
            best = Some(f);
        }
    }
    best
}

/// Four affinely independent points, each step taking the farthest candidate.
fn initial_simplex(p: &[Vector3<f64>], eps: f64) -> Result<[usize; 4], HullError> {
    let argmax = |f: &dyn Fn(&Vector3<f64>) -> f64| {
        (0..p.len())
            .max_by(|&a, &b| f(&p[a]).total_cmp(&f(&p[b])))
            .expect("non-empty")
    };
    let mut extremes = Vec::new();
    for axis in 0..3 {
        extremes.push(argmax(&|x| x[axis]));
        extremes.push(argmax(&|x| -x[axis]));
    }
    let (mut i0, mut i1, mut best) = (extremes[0], extremes[0], -1.0);
    for &a in &extremes {
        for &b in &extremes {
            let d = (p[a] - p[b]).norm();
            if d > best {
                (i0, i1, best) = (a, b, d);
            }
        }
    }
    if best <= eps {
        return Err(HullError::Degenerate { dimension: 0 });
    }
    let axis = (p[i1] - p[i0]) / best;
    let line_dist = |x: &Vector3<f64>| {
        let r = x - p[i0];
        (r - axis * axis.dot(&r)).norm()
    };
    let i2 = argmax(&line_dist);
    if line_dist(&p[i2]) <= eps {
        return Err(HullError::Degenerate { dimension: 1 });
    }
    let n = (p[i1] - p[i0]).cross(&(p[i2] - p[i0])).normalize();
    let plane_dist = |x: &Vector3<f64>| n.dot(&(x - p[i0])).abs();
    let i3 = argmax(&plane_dist);
    if plane_dist(&p[i3]) <= eps {
        return Err(HullError::Degenerate { dimension: 2 });
    }
    Ok([i0, i1, i2, i3])
}

impl Hull {
    /// Enclosed volume: sum over facets of v0 . (v1 x v2) / 6 (divergence theorem).
    pub fn volume(&self, points: &[Vector3<f64>]) -> f64 {
        self.facets
            .iter()
            .map(|&[a, b, c]| points[a].dot(&points[b].cross(&points[c])) / 6.0)
            .sum()
    }

    /// The segment [c_lo, c_hi] of c with c d inside the hull, or None if the line
    /// misses it: c n.d <= b for every facet.
    pub fn line_interval(&self, d: &Vector3<f64>) -> Option<(f64, f64)> {
        let (mut lo, mut hi) = (f64::NEG_INFINITY, f64::INFINITY);
        for (n, &b) in self.normals.iter().zip(&self.offsets) {
            let nd = n.dot(d);
            if nd > 0.0 {
                hi = hi.min(b / nd);
            } else if nd < 0.0 {
                lo = lo.max(b / nd);
            } else if b < 0.0 {
                return None;
            }
        }
        (lo <= hi).then_some((lo, hi))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cube_with_interior_and_face_points() {
        let mut pts = Vec::new();
        for i in 0..8 {
            pts.push(Vector3::new(
                f64::from(i & 1),
                f64::from((i >> 1) & 1),
                f64::from((i >> 2) & 1),
            ));
        }
        pts.push(Vector3::new(0.5, 0.5, 0.5));
        pts.push(Vector3::new(0.5, 0.5, 1.0)); // on a face: dropped
        let h = convex_hull(&pts, 1e-12).unwrap();
        assert_eq!(h.vertices, (0..8).collect::<Vec<_>>());
        assert_eq!(h.facets.len(), 12);
        assert!((h.volume(&pts) - 1.0).abs() < 1e-14);
        let (lo, hi) = h.line_interval(&Vector3::new(1.0, 1.0, 1.0)).unwrap();
        assert!(lo.abs() < 1e-14 && (hi - 1.0).abs() < 1e-14);
    }

    #[test]
    fn flat_points_are_degenerate() {
        let pts = [
            Vector3::zeros(),
            Vector3::x(),
            Vector3::y(),
            Vector3::x() + Vector3::y(),
        ];
        assert_eq!(
            convex_hull(&pts, 1e-12),
            Err(HullError::Degenerate { dimension: 2 })
        );
    }
}

#[cfg(test)]
mod random_tests {
    use super::*;

    /// Largest height of any input point above any facet plane.
    pub fn worst_outside(h: &Hull, pts: &[Vector3<f64>]) -> f64 {
        h.normals
            .iter()
            .zip(&h.offsets)
            .map(|(n, b)| {
                pts.iter()
                    .map(|p| n.dot(p) - b)
                    .fold(f64::NEG_INFINITY, f64::max)
            })
            .fold(f64::NEG_INFINITY, f64::max)
    }

    #[test]
    fn random_points_hull_is_convex_and_closed() {
        let mut s = 12345u64;
        let mut rnd = || {
            s = s
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (s >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
        };
        for cloud in 0..20 {
            let pts: Vec<Vector3<f64>> = (0..200 + 50 * cloud)
                .map(|_| Vector3::new(rnd(), rnd(), rnd()))
                .collect();
            let h = convex_hull(&pts, 1e-12).unwrap();
            let w = worst_outside(&h, &pts);
            assert!(w < 1e-10, "cloud {cloud}: point {w} outside");
            // Closed, consistently oriented surface: V - E + F = 2 and each edge twice.
            assert_eq!(
                h.vertices.len() + h.facets.len() - h.facets.len() * 3 / 2,
                2
            );
        }
    }
}

#[cfg(test)]
mod stress_tests {
    use super::*;

    fn lcg(s: &mut u64) -> f64 {
        *s = s
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (*s >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
    }

    #[test]
    fn sphere_and_joggled_cube_surface_points() {
        let mut s = 7u64;
        for (case, eps) in [(0, 1e-12), (1, 1e-12)] {
            let pts: Vec<Vector3<f64>> = (0..3000)
                .map(|_| {
                    let v = Vector3::new(lcg(&mut s), lcg(&mut s), lcg(&mut s));
                    match case {
                        0 => v.normalize() * 60.0,
                        _ => {
                            // On the surface of a cube, with noise below eps.
                            let mut w = v * 60.0;
                            let k = (lcg(&mut s).abs() * 3.0) as usize % 3;
                            w[k] = 60.0f64.copysign(w[k]);
                            // Joggled by 1e-9: far above eps = 1e-12, as callers must.
                            w + Vector3::new(lcg(&mut s), lcg(&mut s), lcg(&mut s)) * 1e-9
                        }
                    }
                })
                .collect();
            let h = convex_hull(&pts, eps).unwrap_or_else(|e| panic!("case {case}: {e}"));
            let worst = h
                .normals
                .iter()
                .zip(&h.offsets)
                .map(|(n, b)| {
                    pts.iter()
                        .map(|p| n.dot(p) - b)
                        .fold(f64::NEG_INFINITY, f64::max)
                })
                .fold(f64::NEG_INFINITY, f64::max);
            println!(
                "case {case}: {} vertices, {} facets, worst {worst:e}",
                h.vertices.len(),
                h.facets.len()
            );
            assert!(worst < 100.0 * eps, "case {case}: {worst}");
        }
    }
}
