//! Which directions of a ranges sweep can hold a bound's greatest lower or least
//! upper value: the vertices of the hull of the directions' force points.
//!
//! The least activation of muscle j at endpoint force f,
//!
//!   lower_j(f) = min { a_j : A a = J_v^T f,  lo <= a <= hi },
//!
//! is the optimal value of an LP as a function of its right-hand side, so it is
//! convex in f (an optimum at f1 and one at f2, mixed, produce the mixed force),
//! and upper_j(f) is concave. Direction k's bounds at alpha are taken at
//! s f_k with f_k = c(d_k) d_k and s = alpha (1 - ALPHA_BACKOFF) the same for
//! every direction (when zero force is feasible, so no least force raises it).
//! A point f in conv{f_v : v a vertex} has
//!
//!   lower_j(s f) <= sum_v lambda_v lower_j(s f_v) <= max_v lower_j(s f_v),
//!
//! so once a sweep has walked the vertices, no other direction can raise a
//! greatest lower bound or lower a least upper one: its LPs are needed only for
//! the other ends (least lower, greatest upper) while those are off their limits.
//!
//! Of quickhull's vertices, those inside a flat face of the hull (every facet
//! around them in one plane) are held by the face's corners and count as
//! inside too.
//!
//! The hull has a tolerance of `EPS` times the largest |f_k|: a point within it
//! outside the vertices' hull counts as inside, which could leave a range end
//! short by the bound's slope times that distance (about 1e-12 of the bound's
//! span). Where no hull exists (the points span a plane or a line, as for a
//! planar limb, or round-off breaks its topology at every tolerance tried),
//! every direction counts as a vertex and nothing is skipped.

use nalgebra::Vector3;

use crate::feasibility::hull::{Hull, convex_hull};

/// Hull tolerances tried in turn, relative to the largest |f_k| (the first
/// that gives a hull is used).
const EPS: [f64; 2] = [1e-12, 1e-10];

/// Per point, whether it is a vertex of the points' hull (`None` points are
/// not in the hull and count as vertices: they are walked with them). All
/// true when no hull exists.
pub(super) fn hull_vertices(points: &[Option<Vector3<f64>>]) -> Vec<bool> {
    let mut vertex = vec![true; points.len()];
    let (index, coords): (Vec<usize>, Vec<Vector3<f64>>) = points
        .iter()
        .enumerate()
        .filter_map(|(k, p)| p.map(|p| (k, p)))
        .unzip();
    let scale = coords.iter().map(|p| p.norm()).fold(0.0, f64::max);
    if coords.len() < 5 || scale <= 0.0 || !scale.is_finite() {
        return vertex;
    }
    let Some(hull) = EPS
        .iter()
        .find_map(|&eps| convex_hull(&coords, eps * scale).ok())
    else {
        return vertex;
    };
    let bent = bent_vertices(&hull, &coords, EPS[0] * scale);
    for &k in &index {
        vertex[k] = false;
    }
    for &v in hull.vertices.iter().filter(|&&v| bent[v]) {
        vertex[index[v]] = true;
    }
    vertex
}

/// Per point, whether it is a hull vertex where the hull bends: not every
/// vertex of the facets around it lies within `eps` of the plane of the first
/// of them. A vertex whose facets lie in one plane is inside a flat face of
/// the hull (the fan of triangles around it spans a polygon it is inside), so
/// the face's corners hold it; quickhull keeps such points when they were
/// taken as apexes before the face was complete.
fn bent_vertices(hull: &Hull, points: &[Vector3<f64>], eps: f64) -> Vec<bool> {
    let mut first: Vec<Option<usize>> = vec![None; points.len()];
    let mut bent = vec![false; points.len()];
    for (f, corners) in hull.facets.iter().enumerate() {
        for &v in corners {
            let g = *first[v].get_or_insert(f);
            let (n, b) = (hull.normals[g], hull.offsets[g]);
            bent[v] |= corners.iter().any(|&u| (n.dot(&points[u]) - b).abs() > eps);
        }
    }
    bent
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The 5 x 5 x 5 lattice points on a cube's surface (98): the 8 corners
    /// are the vertices; every other point lies on a face or an edge, in the
    /// hull of the others. A missing point counts as a vertex; coplanar points
    /// have no hull, so all count as vertices.
    #[test]
    fn only_the_corners_of_a_cube_surface_are_vertices() {
        let grid = |i: usize| -1.0 + 0.5 * i as f64;
        let mut points: Vec<_> = (0..125)
            .map(|i| Vector3::new(grid(i / 25), grid(i / 5 % 5), grid(i % 5)))
            .filter(|p| p.amax() == 1.0)
            .map(Some)
            .collect();
        assert_eq!(points.len(), 98);
        points.push(None);
        let vertex = hull_vertices(&points);
        let corner = |p: &Vector3<f64>| p.iter().all(|x| x.abs() == 1.0);
        for (p, &v) in points.iter().zip(&vertex) {
            assert_eq!(v, p.is_none_or(|p| corner(&p)), "{p:?}");
        }
        let flat: Vec<_> = (0..20)
            .map(|i| Some(Vector3::new(i as f64, (i * i % 7) as f64, 0.0)))
            .collect();
        assert!(hull_vertices(&flat).iter().all(|&v| v));
    }

    /// A pyramid whose square base is a fan of four triangles around its
    /// centre, as quickhull leaves a point taken as an apex before its face
    /// was complete: the centre does not bend the hull, the corners and the
    /// tip do.
    #[test]
    fn a_vertex_inside_a_flat_fan_does_not_bend_the_hull() {
        let mut points = vec![Vector3::new(0.0, 0.0, 1.0)];
        for (x, y) in [(1.0, 1.0), (-1.0, 1.0), (-1.0, -1.0), (1.0, -1.0)] {
            points.push(Vector3::new(x, y, 1.0));
        }
        points.push(Vector3::new(0.0, 0.0, -1.0));
        let mut facets = vec![];
        for i in 1..=4 {
            let next = i % 4 + 1;
            facets.push([0, i, next]);
            facets.push([next, i, 5]);
        }
        let plane = |[a, b, c]: [usize; 3]| {
            let n = (points[b] - points[a])
                .cross(&(points[c] - points[a]))
                .normalize();
            (n, n.dot(&points[a]))
        };
        let (normals, offsets) = facets.iter().map(|&f| plane(f)).unzip();
        let hull = Hull {
            vertices: (0..6).collect(),
            facets,
            normals,
            offsets,
        };
        assert_eq!(
            bent_vertices(&hull, &points, 1e-12),
            [false, true, true, true, true, true]
        );
    }
}
