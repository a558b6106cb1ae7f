//! The ground plane: RANSAC with the gravity direction as a prior on the
//! normal, warm-started from the last frame's plane, refined by least
//! squares (the plane through the inliers' centroid normal to their
//! smallest principal axis). Then every point is classified as ground, hole
//! (below the plane) or object (above a ground band, up to a head-height
//! limit that includes overhanging obstacles).
//!
//! The least-squares step is a 3×3 symmetric eigenproblem, solved here by
//! Jacobi rotations: a linear-algebra crate would add minutes of build for
//! nine numbers.

use glam::{Mat3, Vec3};

/// n·p + d = 0 with n the unit normal pointing up (against gravity).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GroundPlane {
    /// Unit normal, pointing up.
    pub normal: Vec3,
    /// Offset: the plane is n·p + d = 0, m.
    pub d: f32,
}

impl GroundPlane {
    /// Signed height of `p` above the plane, m.
    pub fn height(&self, p: Vec3) -> f32 {
        self.normal.dot(p) + self.d
    }
}

/// The ground search (RANSAC with a prior on up) and the bands that classify points.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct GroundParams {
    /// Most RANSAC hypotheses per frame.
    pub iterations: u32,
    /// RANSAC stops once a better plane would have been sampled with this
    /// probability, given the best plane's inlier share (the standard
    /// adaptive rule; with the last frame's plane as the first hypothesis
    /// it usually stops after about ten).
    pub confidence: f32,
    /// Inlier distance to the plane, m (about 3σ_z at the ground's range).
    pub inlier_m: f32,
    /// Largest angle between the plane normal and the gravity prior, degrees.
    pub prior_deg: f32,
    /// Points within this height of the plane are ground, m.
    pub ground_band_m: f32,
    /// Points lower than this below the plane are hole candidates, m.
    pub hole_depth_m: f32,
    /// Points higher than this are ignored (above head height), m.
    pub max_height_m: f32,
    /// Score hypotheses on every n-th point (all points are classified).
    pub score_stride: usize,
}

impl Default for GroundParams {
    fn default() -> Self {
        Self {
            iterations: 60,
            confidence: 0.999,
            inlier_m: 0.04,
            prior_deg: 15.0,
            ground_band_m: 0.08,
            hole_depth_m: 0.08,
            max_height_m: 2.2,
            score_stride: 4,
        }
    }
}

/// What a point is.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PointClass {
    /// On the ground plane, within the ground band.
    Ground,
    /// Below the plane by more than the hole depth.
    Hole,
    /// Above the ground band and below the maximum height.
    Object,
    /// Above the head-height limit.
    Above,
}

/// Eigenvalues (ascending) and eigenvectors (columns) of a symmetric 3×3
/// matrix by cyclic Jacobi rotations.
pub fn symmetric_eigen(m: Mat3) -> ([f32; 3], Mat3) {
    let mut a = [
        [m.x_axis.x as f64, m.y_axis.x as f64, m.z_axis.x as f64],
        [m.x_axis.y as f64, m.y_axis.y as f64, m.z_axis.y as f64],
        [m.x_axis.z as f64, m.y_axis.z as f64, m.z_axis.z as f64],
    ];
    let mut v = [[1.0f64, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
    for _ in 0..32 {
        let off = a[0][1].abs() + a[0][2].abs() + a[1][2].abs();
        if off < 1e-15 {
            break;
        }
        for (p, q) in [(0, 1), (0, 2), (1, 2)] {
            if a[p][q].abs() < 1e-18 {
                continue;
            }
            let theta = (a[q][q] - a[p][p]) / (2.0 * a[p][q]);
            let t = theta.signum() / (theta.abs() + (theta * theta + 1.0).sqrt());
            let t = if theta == 0.0 { 1.0 } else { t };
            let c = 1.0 / (t * t + 1.0).sqrt();
            let s = t * c;
            for row in a.iter_mut() {
                let (akp, akq) = (row[p], row[q]);
                row[p] = c * akp - s * akq;
                row[q] = s * akp + c * akq;
            }
            // p < q: rows p and q borrowed apart.
            let (lo, hi) = a.split_at_mut(q);
            for (x, y) in lo[p].iter_mut().zip(hi[0].iter_mut()) {
                let (apk, aqk) = (*x, *y);
                *x = c * apk - s * aqk;
                *y = s * apk + c * aqk;
            }
            for row in &mut v {
                let (vp, vq) = (row[p], row[q]);
                row[p] = c * vp - s * vq;
                row[q] = s * vp + c * vq;
            }
        }
    }
    let mut idx = [0usize, 1, 2];
    idx.sort_by(|&i, &j| a[i][i].total_cmp(&a[j][j]));
    let col = |i: usize| Vec3::new(v[0][i] as f32, v[1][i] as f32, v[2][i] as f32);
    (
        [a[idx[0]][idx[0]] as f32, a[idx[1]][idx[1]] as f32, a[idx[2]][idx[2]] as f32],
        Mat3::from_cols(col(idx[0]), col(idx[1]), col(idx[2])),
    )
}

/// Least-squares plane through `points` (None for fewer than 3 or a
/// degenerate set), its normal oriented along `up`.
pub fn fit_plane(points: impl Iterator<Item = Vec3> + Clone, up: Vec3) -> Option<GroundPlane> {
    let (mut n, mut sum) = (0usize, glam::DVec3::ZERO);
    for p in points.clone() {
        sum += p.as_dvec3();
        n += 1;
    }
    if n < 3 {
        return None;
    }
    let c = sum / n as f64;
    let mut cov = glam::DMat3::ZERO;
    for p in points {
        let d = p.as_dvec3() - c;
        cov += glam::DMat3::from_cols(d * d.x, d * d.y, d * d.z);
    }
    let (vals, vecs) = symmetric_eigen((cov / n as f64).as_mat3());
    if vals[1] <= 1e-9 {
        return None; // collinear
    }
    let mut normal = vecs.x_axis.normalize();
    if normal.dot(up) < 0.0 {
        normal = -normal;
    }
    Some(GroundPlane { normal, d: -normal.dot(c.as_vec3()) })
}

/// A small deterministic generator (SplitMix64) for RANSAC samples.
struct SplitMix(u64);

impl SplitMix {
    fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    fn below(&mut self, n: usize) -> usize {
        (self.next() % n as u64) as usize
    }
}

/// The points RANSAC scores its hypotheses on (every `score_stride`-th),
/// one coordinate per array, reused between frames.
///
/// Why: scoring was most of the ground's time on a cold start (a frame
/// without the last plane, as `perceive` times it), and over `Vec3`s in a
/// row (12 bytes each) the compiler kept it scalar; over three arrays the
/// same arithmetic, in the same order, compiles to SIMD lanes, so every
/// count and plane is bit for bit what the scalar form gave.
#[derive(Clone, Debug, Default)]
pub struct GroundScratch {
    x: Vec<f32>,
    y: Vec<f32>,
    z: Vec<f32>,
    /// The best plane's inliers, gathered once for the least-squares
    /// refinement's two passes (filtering the cloud twice cost more than
    /// the refinement itself).
    inliers: Vec<Vec3>,
}

impl GroundScratch {
    fn fill(&mut self, points: &[Vec3], stride: usize) {
        self.x.clear();
        self.y.clear();
        self.z.clear();
        for p in points.iter().step_by(stride) {
            self.x.push(p.x);
            self.y.push(p.y);
            self.z.push(p.z);
        }
    }

    /// How many points lie within `inlier_m` of the plane: `pl.height(p)`
    /// (`n.x·x + n.y·y + n.z·z + d`, summed left to right as `Vec3::dot`
    /// does) compared as [`fit_ground`] always did.
    fn inliers(&self, pl: &GroundPlane, inlier_m: f32) -> usize {
        let n = pl.normal;
        let mut count = 0u32;
        for ((&x, &y), &z) in self.x.iter().zip(&self.y).zip(&self.z) {
            let h = n.x * x + n.y * y + n.z * z + pl.d;
            count += (h.abs() < inlier_m) as u32;
        }
        count as usize
    }
}

/// Fits the ground. `up` is the gravity prior (unit, pointing up) in the
/// cloud's frame; `warm` the last frame's plane. Returns None when no plane
/// within the prior has enough support (no ground in view).
pub fn fit_ground(
    points: &[Vec3],
    up: Vec3,
    warm: Option<GroundPlane>,
    params: &GroundParams,
    seed: u64,
    scratch: &mut GroundScratch,
) -> Option<GroundPlane> {
    if points.len() < 3 {
        return None;
    }
    let cos_prior = params.prior_deg.to_radians().cos();
    let stride = params.score_stride.max(1);
    scratch.fill(points, stride);
    let score = |pl: &GroundPlane| scratch.inliers(pl, params.inlier_m);
    let mut best: Option<(usize, GroundPlane)> = warm.filter(|w| w.normal.dot(up) >= cos_prior).map(|w| (score(&w), w));
    let mut rng = SplitMix(seed);
    let scored = points.len().div_ceil(stride) as f64;
    let log_miss = (1.0 - params.confidence.clamp(0.0, 0.999_999) as f64).ln();
    for k in 0..params.iterations {
        // Samples needed to draw three inliers with this confidence.
        if let Some((s, _)) = best {
            let w = s as f64 / scored;
            let all_inliers = w * w * w;
            if all_inliers >= 1.0 || k as f64 >= log_miss / (1.0 - all_inliers).ln() {
                break;
            }
        }
        let (a, b, c) =
            (points[rng.below(points.len())], points[rng.below(points.len())], points[rng.below(points.len())]);
        let n = (b - a).cross(c - a);
        if n.length_squared() < 1e-8 {
            continue;
        }
        let mut n = n.normalize();
        if n.dot(up) < 0.0 {
            n = -n;
        }
        if n.dot(up) < cos_prior {
            continue;
        }
        let pl = GroundPlane { normal: n, d: -n.dot(a) };
        let s = score(&pl);
        if best.is_none_or(|(bs, _)| s > bs) {
            best = Some((s, pl));
        }
    }
    let (support, plane) = best?;
    // Fewer than 50 scored inliers, or under 5 % of the cloud: no ground.
    if support < 50 || support * stride * 20 < points.len() {
        return None;
    }
    scratch.inliers.clear();
    scratch.inliers.extend(points.iter().copied().filter(|p| plane.height(*p).abs() < params.inlier_m));
    let refined = fit_plane(scratch.inliers.iter().copied(), up).unwrap_or(plane);
    Some(if refined.normal.dot(up) >= cos_prior { refined } else { plane })
}

/// The class of point `p` against `plane`.
pub fn classify(p: Vec3, plane: &GroundPlane, params: &GroundParams) -> PointClass {
    let h = plane.height(p);
    if h.abs() <= params.ground_band_m {
        PointClass::Ground
    } else if h < -params.hole_depth_m {
        PointClass::Hole
    } else if h > params.max_height_m {
        PointClass::Above
    } else if h > 0.0 {
        PointClass::Object
    } else {
        PointClass::Ground
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn jacobi_eigen_matches_a_known_rotation() {
        let r = Mat3::from_rotation_z(0.3) * Mat3::from_rotation_x(0.2);
        let m = r * Mat3::from_diagonal(Vec3::new(3.0, 1.0, 0.2)) * r.transpose();
        let (vals, vecs) = symmetric_eigen(m);
        assert!((vals[0] - 0.2).abs() < 1e-5 && (vals[1] - 1.0).abs() < 1e-5 && (vals[2] - 3.0).abs() < 1e-5);
        assert!(vecs.x_axis.dot(r.z_axis).abs() > 0.9999);
    }

    fn tilted_ground(n: usize, tilt: f32, height: f32) -> Vec<Vec3> {
        let mut rng = SplitMix(3);
        (0..n)
            .map(|_| {
                let x = (rng.next() % 10_000) as f32 / 1000.0;
                let y = (rng.next() % 10_000) as f32 / 1000.0 - 5.0;
                let noise = ((rng.next() % 1000) as f32 / 1000.0 - 0.5) * 0.02;
                Vec3::new(x, y, x * tilt.tan() - height + noise)
            })
            .collect()
    }

    #[test]
    fn finds_a_tilted_plane_among_clutter() {
        let mut pts = tilted_ground(4000, 5f32.to_radians(), 1.3);
        // A wall of clutter: 1500 points on a vertical plane.
        pts.extend((0..1500).map(|i| Vec3::new(3.0, (i % 50) as f32 * 0.05, (i / 50) as f32 * 0.05)));
        let pl = fit_ground(&pts, Vec3::Z, None, &GroundParams::default(), 1, &mut GroundScratch::default()).unwrap();
        let expect = Vec3::new(-(5f32.to_radians().sin()), 0.0, 5f32.to_radians().cos());
        assert!(pl.normal.angle_between(expect).to_degrees() < 0.5, "{}", pl.normal);
        assert!((pl.height(Vec3::ZERO) - 1.3).abs() < 0.01, "{}", pl.height(Vec3::ZERO));
        assert_eq!(classify(Vec3::new(0.0, 0.0, 0.5), &pl, &GroundParams::default()), PointClass::Object);
        assert_eq!(classify(Vec3::new(0.0, 0.0, -1.5), &pl, &GroundParams::default()), PointClass::Hole);
        // Same seed, same plane.
        assert_eq!(
            pl,
            fit_ground(&pts, Vec3::Z, None, &GroundParams::default(), 1, &mut GroundScratch::default()).unwrap()
        );
    }

    #[test]
    fn no_ground_in_view_is_none() {
        // Only a vertical wall: outside the 15° prior.
        let wall: Vec<Vec3> =
            (0..2000).map(|i| Vec3::new(2.0, (i % 40) as f32 * 0.05, (i / 40) as f32 * 0.05)).collect();
        assert!(fit_ground(&wall, Vec3::Z, None, &GroundParams::default(), 0, &mut GroundScratch::default()).is_none());
        assert!(fit_ground(&[], Vec3::Z, None, &GroundParams::default(), 0, &mut GroundScratch::default()).is_none());
    }
}
