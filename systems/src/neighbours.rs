//! Fixed-radius neighbour search on the ground plane: a uniform grid over
//! one point set, kept as (cell, index) pairs sorted by cell so that a
//! query is a few binary searches and the steady state allocates nothing.
//!
//! Written by hand because the callers (the trackers' gates, the metrics'
//! attribution) query it every frame with radii of about one cell; a k-d
//! tree crate would allocate per build and answer a more general question.

use glam::DVec2;

/// Cells a query visits at most along each axis before the grid gives up
/// and visits every point (a radius far above the cell size).
const MAX_CELLS_PER_AXIS: i64 = 16;

/// How far from a track's predicted position a detection can be and still
/// pass a Mahalanobis² gate `gamma`, for a position covariance
/// `[[xx, xy], [xy, yy]]` plus an isotropic measurement σ of at most
/// `sigma_max`: √(γ (λmax + σmax²)), a hair wider so that rounding never
/// drops a pair the gate keeps.
pub fn gate_radius(gamma: f64, xx: f64, xy: f64, yy: f64, sigma_max: f64) -> f64 {
    let lambda_max = 0.5 * (xx + yy) + (0.25 * (xx - yy) * (xx - yy) + xy * xy).sqrt();
    (gamma * (lambda_max + sigma_max * sigma_max)).sqrt() * (1.0 + 1e-9) + 1e-9
}

/// The grid over one point set.
#[derive(Clone, Debug, Default)]
pub struct NeighbourGrid {
    cell: f64,
    /// (cell x, cell y, point index), sorted.
    keys: Vec<(i64, i64, u32)>,
}

fn cell_of(p: DVec2, cell: f64) -> (i64, i64) {
    // Coordinates are checked finite where they enter; clamping keeps a
    // huge one from overflowing the cell index.
    let c = |v: f64| (v / cell).floor().clamp(-1e15, 1e15) as i64;
    (c(p.x), c(p.y))
}

impl NeighbourGrid {
    /// Indexes `points` with square cells of `cell` metres (non-finite
    /// points are left out: they are nobody's neighbour).
    pub fn build(&mut self, points: impl IntoIterator<Item = DVec2>, cell: f64) {
        self.cell = if cell.is_finite() && cell > 0.0 { cell } else { 1.0 };
        self.keys.clear();
        for (i, p) in points.into_iter().enumerate() {
            if p.is_finite() {
                let (x, y) = cell_of(p, self.cell);
                self.keys.push((x, y, i as u32));
            }
        }
        self.keys.sort_unstable();
    }

    /// Calls `f(i)` for every indexed point that may lie within `radius` of
    /// `p` (a superset: the caller tests the distance or its own gate), in
    /// increasing cell order.
    pub fn for_each_candidate(&self, p: DVec2, radius: f64, mut f: impl FnMut(usize)) {
        if !p.is_finite() || radius.is_nan() || radius < 0.0 {
            return;
        }
        let reach = (radius / self.cell).ceil();
        // A radius far above the cell size (or infinite): every point.
        if reach.is_nan() || reach > MAX_CELLS_PER_AXIS as f64 {
            for &(_, _, i) in &self.keys {
                f(i as usize);
            }
            return;
        }
        let reach = reach as i64;
        let (cx, cy) = cell_of(p, self.cell);
        for x in cx - reach..=cx + reach {
            let lo = self.keys.partition_point(|k| (k.0, k.1) < (x, cy - reach));
            let hi = self.keys.partition_point(|k| (k.0, k.1) <= (x, cy + reach));
            for &(_, _, i) in &self.keys[lo..hi] {
                f(i as usize);
            }
        }
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used, reason = "tests fail loudly")]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    #[test]
    fn candidates_include_every_point_within_the_radius() {
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let points: Vec<DVec2> =
            (0..400).map(|_| DVec2::new(rng.random_range(-20.0..20.0), rng.random_range(-20.0..20.0))).collect();
        let mut grid = NeighbourGrid::default();
        for cell in [0.5, 1.0, 3.0] {
            grid.build(points.iter().copied(), cell);
            for _ in 0..200 {
                let q = DVec2::new(rng.random_range(-22.0..22.0), rng.random_range(-22.0..22.0));
                let r = rng.random_range(0.0..4.0);
                let mut got = Vec::new();
                grid.for_each_candidate(q, r, |i| got.push(i));
                for (i, p) in points.iter().enumerate() {
                    if p.distance(q) <= r {
                        assert!(got.contains(&i), "cell {cell}: point {i} at {} missed", p.distance(q));
                    }
                }
                // And not many more: the candidates lie in the visited cells.
                let reach = (r / cell).ceil() + 1.0;
                assert!(got.iter().all(|&i| (points[i] - q).abs().max_element() <= reach * cell));
            }
        }
        // Non-finite points and queries find nothing; a huge radius visits all.
        grid.build([DVec2::new(f64::NAN, 0.0), DVec2::ZERO], 1.0);
        let mut n = 0;
        grid.for_each_candidate(DVec2::new(f64::INFINITY, 0.0), 1.0, |_| n += 1);
        grid.for_each_candidate(DVec2::ZERO, f64::INFINITY, |_| n += 1);
        assert_eq!(n, 1);
    }
}
