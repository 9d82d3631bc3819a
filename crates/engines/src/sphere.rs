//! Direction sets on the unit sphere: the spherical Fibonacci lattice, explicit
//! points, and circles in a plane; latitude/longitude of each direction.
//!
//! Convention (in the model's endpoint frame, the frame of J's rows vx vy vz):
//! latitude is the angle from the x-y plane towards +z, in [-90, 90] degrees;
//! longitude is measured in the x-y plane from +x towards +y, in (-180, 180].

use nalgebra::Vector3;

/// Largest accepted number of directions in one request.
pub const MAX_DIRECTIONS: usize = 200_000;

/// Largest per-coordinate distance at which a point counts as the Fibonacci
/// lattice's (neighbouring lattice points are more than 1e-3 apart at
/// `MAX_DIRECTIONS`).
pub const LATTICE_TOLERANCE: f64 = 1e-12;

/// An ordered set of unit vectors.
#[derive(Debug, Clone, PartialEq)]
pub struct Directions(pub Vec<Vector3<f64>>);

impl Directions {
    /// The spherical Fibonacci lattice of N points:
    /// z_i = 1 - (2i + 1)/N, r_i = sqrt(1 - z_i^2), phi_i = i * pi (3 - sqrt 5),
    /// d_i = (r_i cos phi_i, r_i sin phi_i, z_i) for i = 0..N-1.
    /// Each point covers an equal area 4 pi / N; the set is deterministic.
    pub fn fibonacci(n: usize) -> Self {
        let golden = std::f64::consts::PI * (3.0 - 5f64.sqrt());
        Directions(
            (0..n)
                .map(|i| {
                    let z = 1.0 - (2.0 * i as f64 + 1.0) / n as f64;
                    let r = (1.0 - z * z).max(0.0).sqrt();
                    let phi = golden * i as f64;
                    Vector3::new(r * phi.cos(), r * phi.sin(), z)
                })
                .collect(),
        )
    }

    /// N directions evenly spaced on the great circle orthogonal to `normal`,
    /// starting at the basis vector u (see `plane_basis`) and turning towards v.
    pub fn circle(n: usize, normal: &Vector3<f64>) -> Self {
        let (u, v) = plane_basis(normal);
        Directions(
            (0..n)
                .map(|k| {
                    let t = 2.0 * std::f64::consts::PI * k as f64 / n as f64;
                    u * t.cos() + v * t.sin()
                })
                .collect(),
        )
    }

    pub fn len(&self) -> usize {
        self.0.len()
    }

    pub fn is_empty(&self) -> bool {
        self.0.is_empty()
    }

    /// (latitude, longitude) in degrees of each direction.
    pub fn lat_lon_deg(&self) -> (Vec<f64>, Vec<f64>) {
        self.0.iter().map(lat_lon_deg).unzip()
    }

    /// Whether the set is the Fibonacci lattice of its size (each point within
    /// `LATTICE_TOLERANCE` of the lattice's).
    pub fn is_fibonacci(&self) -> bool {
        let lattice = Directions::fibonacci(self.len());
        (self.0.iter().zip(&lattice.0)).all(|(a, b)| (a - b).amax() <= LATTICE_TOLERANCE)
    }

    pub fn as_arrays(&self) -> Vec<[f64; 3]> {
        self.0.iter().map(|d| [d.x, d.y, d.z]).collect()
    }
}

/// `d` scaled to unit length, unchanged when its length is 1 to within 4 ulps
/// (so normalising is idempotent); `d` must be finite and non-zero.
pub fn normalised(d: Vector3<f64>) -> Vector3<f64> {
    let norm = d.norm();
    if (norm - 1.0).abs() <= 4.0 * f64::EPSILON {
        d
    } else {
        d / norm
    }
}

/// Latitude and longitude (degrees) of a unit vector; see the module convention.
pub fn lat_lon_deg(d: &Vector3<f64>) -> (f64, f64) {
    let lat = d.z.clamp(-1.0, 1.0).asin().to_degrees();
    let lon = d.y.atan2(d.x).to_degrees();
    (lat, if lon <= -180.0 { lon + 360.0 } else { lon })
}

/// An orthonormal basis (u, v) of the plane orthogonal to `normal`, with
/// u x v = normal/|normal|. u is the projection of the coordinate axis least
/// aligned with the normal, so the basis is deterministic.
pub fn plane_basis(normal: &Vector3<f64>) -> (Vector3<f64>, Vector3<f64>) {
    let n = normal.normalize();
    let axis = [Vector3::x(), Vector3::y(), Vector3::z()]
        .into_iter()
        .min_by(|a, b| a.dot(&n).abs().total_cmp(&b.dot(&n).abs()))
        .expect("three axes");
    let u = (axis - n * axis.dot(&n)).normalize();
    let v = n.cross(&u);
    (u, v)
}

/// A spatially coherent visiting order of `dirs`: consecutive entries are neighbours on
/// the sphere, so a warm-started LP sweep in this order needs few pivots.
///
/// Each direction d goes to the cube face of its largest |component| (faces visited
/// +x, +y, +z, -x, -y, -z, so consecutive faces share an edge); the other two
/// components divided by the major one, (u, v) in [-1, 1]^2, are mapped equi-angularly
/// u' = (4/pi) atan(u), which makes cells nearly equal in area, and then to a
/// 2^k x 2^k grid with 4^k >= 4 N / 6. Directions are sorted by
/// (face, Hilbert index of the cell, original index): deterministic, and within a face
/// the Hilbert curve keeps consecutive cells adjacent. Returns a permutation of 0..N.
pub fn coherent_order(dirs: &Directions) -> Vec<usize> {
    let n = dirs.len();
    let mut level = 1u32;
    while level < 20 && (1u64 << (2 * level)) * 6 < 4 * n as u64 {
        level += 1;
    }
    let side = 1u64 << level;
    let key = |d: &Vector3<f64>| -> u64 {
        let (ax, ay, az) = (d.x.abs(), d.y.abs(), d.z.abs());
        // (face rank in the visiting order, major component, u, v)
        let (face, major, u, v) = if ax >= ay && ax >= az {
            (if d.x >= 0.0 { 0 } else { 3 }, d.x, d.y, d.z)
        } else if ay >= az {
            (if d.y >= 0.0 { 1 } else { 4 }, d.y, d.z, d.x)
        } else {
            (if d.z >= 0.0 { 2 } else { 5 }, d.z, d.x, d.y)
        };
        let cell = |t: f64| -> u64 {
            let t = if major != 0.0 { t / major.abs() } else { 0.0 };
            let e = (t.clamp(-1.0, 1.0).atan() * 4.0 / std::f64::consts::PI + 1.0) * 0.5;
            let c = (e * side as f64).floor();
            if c.is_nan() {
                0
            } else {
                (c.max(0.0) as u64).min(side - 1)
            }
        };
        face * side * side + hilbert_index(side, cell(u), cell(v))
    };
    let mut keyed: Vec<(u64, usize)> = dirs
        .0
        .iter()
        .enumerate()
        .map(|(i, d)| (key(d), i))
        .collect();
    keyed.sort_unstable();
    keyed.into_iter().map(|(_, i)| i).collect()
}

/// Splits a visiting order into `k` contiguous chunks of near-equal length (sizes
/// differ by at most one; fewer chunks if the order is shorter than `k`; none if it is
/// empty). Each chunk stays spatially coherent, so each can be a parallel worker's path.
pub fn coherent_chunks(order: &[usize], k: usize) -> Vec<&[usize]> {
    let k = k.clamp(1, order.len().max(1));
    let (base, extra) = (order.len() / k, order.len() % k);
    let mut out = Vec::with_capacity(k);
    let mut start = 0;
    for c in 0..k {
        let len = base + usize::from(c < extra);
        if len > 0 {
            out.push(&order[start..start + len]);
        }
        start += len;
    }
    out
}

/// Position of cell (x, y) along the Hilbert curve filling a side x side grid
/// (side a power of two), the classic bit-by-bit rotation algorithm.
fn hilbert_index(side: u64, mut x: u64, mut y: u64) -> u64 {
    let mut d = 0;
    let mut s = side / 2;
    while s > 0 {
        let rx = u64::from(x & s > 0);
        let ry = u64::from(y & s > 0);
        d += s * s * ((3 * rx) ^ ry);
        if ry == 0 {
            if rx == 1 {
                x = side - 1 - x;
                y = side - 1 - y;
            }
            std::mem::swap(&mut x, &mut y);
        }
        s /= 2;
    }
    d
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fibonacci_points_are_unit_and_balanced() {
        let d = Directions::fibonacci(1000);
        assert!(d.0.iter().all(|v| (v.norm() - 1.0).abs() < 1e-12));
        let mean: Vector3<f64> = d.0.iter().sum::<Vector3<f64>>() / 1000.0;
        assert!(mean.norm() < 1e-3, "lattice centroid {mean}");
    }

    #[test]
    fn lat_lon_of_axes() {
        let close =
            |a: (f64, f64), b: (f64, f64)| (a.0 - b.0).abs() < 1e-12 && (a.1 - b.1).abs() < 1e-12;
        assert!(close(lat_lon_deg(&Vector3::z()), (90.0, 0.0)));
        assert!(close(lat_lon_deg(&Vector3::y()), (0.0, 90.0)));
        assert!(close(lat_lon_deg(&-Vector3::x()), (0.0, 180.0)));
    }

    #[test]
    fn circle_lies_in_plane() {
        let n = Vector3::new(0.0, 1.0, 1.0);
        let d = Directions::circle(12, &n);
        assert!(
            d.0.iter()
                .all(|v| v.dot(&n).abs() < 1e-12 && (v.norm() - 1.0).abs() < 1e-12)
        );
    }

    fn mean_step(d: &Directions, order: &[usize]) -> f64 {
        let steps: f64 = order
            .windows(2)
            .map(|w| d.0[w[0]].dot(&d.0[w[1]]).clamp(-1.0, 1.0).acos())
            .sum();
        steps / (order.len() - 1) as f64
    }

    #[test]
    fn coherent_order_takes_short_steps() {
        for n in [500, 10_000] {
            let d = Directions::fibonacci(n);
            let order = coherent_order(&d);
            let mut sorted = order.clone();
            sorted.sort_unstable();
            assert_eq!(sorted, (0..n).collect::<Vec<_>>(), "a permutation");
            let golden: Vec<usize> = (0..n).collect();
            let (coh, gold) = (mean_step(&d, &order), mean_step(&d, &golden));
            // Mean spacing of N equal-area points is about sqrt(4 pi / N).
            let spacing = (4.0 * std::f64::consts::PI / n as f64).sqrt();
            println!(
                "N={n}: coherent {coh:.4} rad, golden-angle {gold:.4} rad, spacing {spacing:.4}"
            );
            assert!(
                coh < 2.0 * spacing,
                "coherent step {coh} vs spacing {spacing}"
            );
            assert!(coh < gold / 5.0);
            assert_eq!(order, coherent_order(&d), "deterministic");
        }
    }
}
