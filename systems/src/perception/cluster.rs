//! Clustering of object points by connected components of occupied voxels
//! (26-connectivity), the voxel-grid variant of Euclidean clustering
//! (BRIEF §1a).
//!
//! Chosen over DBSCAN because it is linear (one hash-table pass, 13
//! neighbour look-ups per occupied voxel, union-find), needs no k-d tree,
//! and on the device's downsampled clouds (a few thousand object points) it
//! separates people whose bodies are more than about two voxels apart:
//! with 0.1 m voxels, two people 0.8 m apart (a 0.35 m gap) stay two
//! clusters. Deterministic: voxels are numbered in input order and unions
//! go towards the smaller number. The measured comparison with Open3D's
//! DBSCAN is in docs/perception.md.

use glam::{Vec2, Vec3};

use super::fusion::{VoxelGrid, home_slot};

/// The clustering voxel and the fewest points of a cluster.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ClusterParams {
    /// Voxel edge, m.
    pub voxel_m: f32,
    /// Clusters with fewer points are dropped as clutter.
    pub min_points: u32,
}

impl Default for ClusterParams {
    fn default() -> Self {
        Self { voxel_m: 0.1, min_points: 8 }
    }
}

/// One cluster in the ego frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Cluster {
    /// Centroid of the points.
    pub centroid: Vec3,
    /// The point whose ground projection is nearest the wearer.
    pub nearest_xy: Vec2,
    /// Bounding box, lower corner.
    pub min: Vec3,
    /// Bounding box, upper corner.
    pub max: Vec3,
    /// Points in the cluster.
    pub points: u32,
    /// Smallest and largest azimuth of its points seen from the wearer, rad.
    pub azimuth: (f32, f32),
    /// The ground projection's first and second moments (what tells a
    /// piece of wall from a body: `structure`).
    pub footprint: Footprint,
}

/// Sums of a point set's ground projection: count, Σx, Σy, Σx², Σxy, Σy²
/// (f64: at 10 m the squares of f32 would cancel the spread away). Sums
/// of several sets are the set of their union, so pieces pool exactly.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Footprint {
    /// Points.
    pub n: f64,
    /// Σx, Σy.
    pub sum: glam::DVec2,
    /// Σx², Σxy, Σy².
    pub sq: [f64; 3],
}

impl Footprint {
    /// Adds a point.
    #[inline]
    pub fn add(&mut self, x: f64, y: f64) {
        self.n += 1.0;
        self.sum += glam::DVec2::new(x, y);
        self.sq[0] += x * x;
        self.sq[1] += x * y;
        self.sq[2] += y * y;
    }

    /// The union of two sets.
    pub fn pooled(&self, o: &Footprint) -> Footprint {
        Footprint {
            n: self.n + o.n,
            sum: self.sum + o.sum,
            sq: [self.sq[0] + o.sq[0], self.sq[1] + o.sq[1], self.sq[2] + o.sq[2]],
        }
    }

    /// The mean point.
    pub fn mean(&self) -> glam::DVec2 {
        self.sum / self.n.max(1.0)
    }

    /// The principal axis (unit) and the standard deviations along it and
    /// across it, m.
    pub fn axis(&self) -> (glam::DVec2, f64, f64) {
        let n = self.n.max(1.0);
        let m = self.mean();
        let cxx = (self.sq[0] / n - m.x * m.x).max(0.0);
        let cxy = self.sq[1] / n - m.x * m.y;
        let cyy = (self.sq[2] / n - m.y * m.y).max(0.0);
        let half_tr = 0.5 * (cxx + cyy);
        let root = (0.25 * (cxx - cyy) * (cxx - cyy) + cxy * cxy).sqrt();
        let (l1, l2) = (half_tr + root, (half_tr - root).max(0.0));
        let theta = 0.5 * (2.0 * cxy).atan2(cxx - cyy);
        (glam::DVec2::from_angle(theta), l1.sqrt(), l2.sqrt())
    }
}

impl Cluster {
    /// Width across the line of sight, m.
    pub fn across_m(&self) -> f32 {
        let range = self.centroid.truncate().length();
        2.0 * range * ((self.azimuth.1 - self.azimuth.0) / 2.0).clamp(0.0, std::f32::consts::FRAC_PI_2).sin()
    }

    /// The cluster of both point sets.
    pub fn merged(&self, o: &Cluster) -> Cluster {
        let n = (self.points + o.points).max(1) as f32;
        let nearest = if self.nearest_xy.length() <= o.nearest_xy.length() { self.nearest_xy } else { o.nearest_xy };
        Cluster {
            centroid: (self.centroid * self.points as f32 + o.centroid * o.points as f32) / n,
            nearest_xy: nearest,
            min: self.min.min(o.min),
            max: self.max.max(o.max),
            points: self.points + o.points,
            azimuth: (self.azimuth.0.min(o.azimuth.0), self.azimuth.1.max(o.azimuth.1)),
            footprint: self.footprint.pooled(&o.footprint),
        }
    }

    /// Width of its footprint along the wider ground axis, m.
    pub fn extent_m(&self) -> f32 {
        (self.max - self.min).truncate().max_element()
    }
}

/// Sums of one cluster's points while they are gathered.
#[derive(Clone, Copy, Debug)]
pub struct ClusterAcc {
    sum: Vec3,
    nearest: (f32, Vec2),
    min: Vec3,
    max: Vec3,
    azimuth: (f32, f32),
    points: u32,
    footprint: Footprint,
}

impl Default for ClusterAcc {
    fn default() -> Self {
        Self {
            sum: Vec3::ZERO,
            nearest: (f32::INFINITY, Vec2::ZERO),
            min: Vec3::splat(f32::INFINITY),
            max: Vec3::splat(f32::NEG_INFINITY),
            azimuth: (f32::INFINITY, f32::NEG_INFINITY),
            points: 0,
            footprint: Footprint::default(),
        }
    }
}

impl ClusterAcc {
    /// Adds one point.
    #[inline]
    pub fn add(&mut self, p: Vec3) {
        self.sum += p;
        let xy = p.truncate();
        let d = xy.length();
        if d < self.nearest.0 {
            self.nearest = (d, xy);
        }
        self.min = self.min.min(p);
        self.max = self.max.max(p);
        let az = xy.y.atan2(xy.x);
        self.azimuth = (self.azimuth.0.min(az), self.azimuth.1.max(az));
        self.points += 1;
        self.footprint.add(xy.x as f64, xy.y as f64);
    }

    /// Points added so far.
    pub fn points(&self) -> u32 {
        self.points
    }

    /// The cluster of the points added.
    pub fn finish(&self) -> Cluster {
        Cluster {
            centroid: self.sum / self.points.max(1) as f32,
            nearest_xy: self.nearest.1,
            min: self.min,
            max: self.max,
            points: self.points,
            azimuth: self.azimuth,
            footprint: self.footprint,
        }
    }
}

/// Buffers reused between frames.
#[derive(Clone, Debug, Default)]
pub struct ClusterScratch {
    grid: VoxelGrid,
    /// Voxel of each point (u32::MAX: dropped).
    voxel_of: Vec<u32>,
    parent: Vec<u32>,
    acc: Vec<ClusterAcc>,
    columns: Columns,
}

/// The occupied voxels as vertical columns: per (x, y), a bit per height
/// and the column's voxel indices in height order.
///
/// Why: joining voxels by looking up each of 13 neighbour keys in the hash
/// table was most of the clustering's time (a probe per neighbour, its
/// branch unpredictable: perf annotate). A column's neighbours at
/// dz = −1, 0, +1 in the next column are three bits of that column's mask,
/// so one table look-up per pair of columns (four forward ones) replaces
/// nine per voxel, and the neighbours inside a column are its runs of set
/// bits. Unions still go towards the smaller voxel index, so every
/// component's root is its smallest index whatever the order of unions:
/// the clusters are the same as the per-voxel search's (a test compares).
#[derive(Clone, Debug, Default)]
struct Columns {
    /// Open addressing over `keys` (indices; u32::MAX: empty).
    table: Vec<u32>,
    /// The (x, y) part of the voxel keys, per column.
    keys: Vec<u64>,
    /// Occupied heights, bit z − z_min.
    masks: Vec<u64>,
    /// Where each column's voxel indices start in `voxels`.
    starts: Vec<u32>,
    /// Voxel indices, column after column, each in height order.
    voxels: Vec<u32>,
    /// Per voxel: its column and height bit.
    at: Vec<(u32, u32)>,
}

const FIELD: u64 = (1 << 21) - 1;

impl Columns {
    fn slot(&self, key: u64) -> Result<u32, usize> {
        let mask = self.table.len() - 1;
        let mut s = home_slot(key, mask);
        loop {
            match self.table[s] {
                u32::MAX => return Err(s),
                c if self.keys[c as usize] == key => return Ok(c),
                _ => s = (s + 1) & mask,
            }
        }
    }

    /// Builds the columns of `grid`'s voxels; false (nothing built) when
    /// their heights span more than the 63 bits a mask holds.
    fn build(&mut self, grid: &VoxelGrid) -> bool {
        let n = grid.len() as u32;
        let (mut z_min, mut z_max) = (u64::MAX, 0);
        for i in 0..n {
            let z = grid.key(i) & FIELD;
            z_min = z_min.min(z);
            z_max = z_max.max(z);
        }
        if n == 0 || z_max - z_min >= 63 {
            return false;
        }
        self.table.clear();
        self.table.resize((2 * n as usize + 2).next_power_of_two(), u32::MAX);
        self.keys.clear();
        self.masks.clear();
        self.at.clear();
        for i in 0..n {
            let key = grid.key(i);
            let (xy, z) = (key >> 21, ((key & FIELD) - z_min) as u32);
            let c = match self.slot(xy) {
                Ok(c) => c,
                Err(s) => {
                    let c = self.keys.len() as u32;
                    self.table[s] = c;
                    self.keys.push(xy);
                    self.masks.push(0);
                    c
                }
            };
            self.masks[c as usize] |= 1 << z;
            self.at.push((c, z));
        }
        self.starts.clear();
        let mut start = 0;
        for m in &self.masks {
            self.starts.push(start);
            start += m.count_ones();
        }
        self.voxels.clear();
        self.voxels.resize(n as usize, 0);
        for (i, &(c, z)) in self.at.iter().enumerate() {
            let at = self.position(c as usize, z);
            self.voxels[at] = i as u32;
        }
        true
    }

    /// Where the voxel at height bit `z` of column `c` sits in `voxels`.
    #[inline]
    fn position(&self, c: usize, z: u32) -> usize {
        let below = self.masks[c] & ((1 << z) - 1);
        (self.starts[c] + below.count_ones()) as usize
    }

    /// The voxel index at height bit `z` (set) of column `c`.
    #[inline]
    fn voxel(&self, c: usize, z: u32) -> u32 {
        self.voxels[self.position(c, z)]
    }

    /// Unites every pair of 26-neighbour voxels.
    fn unite(&self, parent: &mut [u32]) {
        // The forward neighbour columns, (dx, dy) lexicographically positive.
        const FORWARD: [(i64, i64); 4] = [(1, -1), (1, 0), (1, 1), (0, 1)];
        for c in 0..self.keys.len() {
            let mask = self.masks[c];
            // Within the column: each voxel with the one above it.
            let mut pairs = mask & (mask >> 1);
            while pairs != 0 {
                let z = pairs.trailing_zeros();
                union(parent, self.voxel(c, z), self.voxel(c, z + 1));
                pairs &= pairs - 1;
            }
            for (dx, dy) in FORWARD {
                // The keys' arithmetic, as `VoxelGrid::neighbour`'s.
                let key = self.keys[c].wrapping_add(((dx << 21) + dy) as u64);
                let Ok(o) = self.slot(key) else { continue };
                let other = self.masks[o as usize];
                let mut bits = mask;
                while bits != 0 {
                    let z = bits.trailing_zeros();
                    // Heights z − 1, z, z + 1 of the other column (z ≤ 62).
                    let mut near = other & ((0b111u64 << z) >> 1);
                    let here = self.voxel(c, z);
                    while near != 0 {
                        let w = near.trailing_zeros();
                        union(parent, here, self.voxel(o as usize, w));
                        near &= near - 1;
                    }
                    bits &= bits - 1;
                }
            }
        }
    }
}

/// Joins the sets of voxels `a` and `b`, towards the smaller root.
#[inline]
fn union(parent: &mut [u32], a: u32, b: u32) {
    let (a, b) = (find(parent, a), find(parent, b));
    if a != b {
        // Union towards the smaller index: deterministic roots.
        let (lo, hi) = (a.min(b), a.max(b));
        parent[hi as usize] = lo;
    }
}

fn find(parent: &mut [u32], mut i: u32) -> u32 {
    while parent[i as usize] != i {
        parent[i as usize] = parent[parent[i as usize] as usize];
        i = parent[i as usize];
    }
    i
}

/// Clusters `points` into `out` (cleared first), ordered by distance of
/// their nearest point to the wearer.
pub fn cluster_points(points: &[Vec3], params: &ClusterParams, s: &mut ClusterScratch, out: &mut Vec<Cluster>) {
    out.clear();
    s.grid.begin(params.voxel_m, points.len());
    s.voxel_of.clear();
    s.grid.add_each_indexed(points, &mut s.voxel_of);
    let n = s.grid.len();
    s.parent.clear();
    s.parent.extend(0..n as u32);
    if s.columns.build(&s.grid) {
        s.columns.unite(&mut s.parent);
    } else {
        unite_by_neighbour_keys(&s.grid, &mut s.parent);
    }
    s.acc.clear();
    s.acc.resize(n, ClusterAcc::default());
    for (p, &v) in points.iter().zip(&s.voxel_of) {
        if v != u32::MAX {
            let root = find(&mut s.parent, v) as usize;
            s.acc[root].add(*p);
        }
    }
    let min = params.min_points.max(1);
    out.extend(s.acc.iter().filter(|a| a.points() >= min).map(ClusterAcc::finish));
    out.sort_by(|a, b| a.nearest_xy.length().total_cmp(&b.nearest_xy.length()));
}

/// Unites every pair of 26-neighbour voxels by looking up each voxel's 13
/// forward neighbours' keys (heights spanning more than [`Columns`] hold).
fn unite_by_neighbour_keys(grid: &VoxelGrid, parent: &mut [u32]) {
    for vi in 0..grid.len() as u32 {
        // Half of the 26 neighbours suffice: each pair is seen once.
        for off in NEIGHBOURS {
            if let Some(vj) = grid.neighbour(vi, off) {
                union(parent, vi, vj);
            }
        }
    }
}

/// The 13 neighbour offsets with (dx, dy, dz) lexicographically positive.
const NEIGHBOURS: [(i32, i32, i32); 13] = [
    (1, -1, -1),
    (1, -1, 0),
    (1, -1, 1),
    (1, 0, -1),
    (1, 0, 0),
    (1, 0, 1),
    (1, 1, -1),
    (1, 1, 0),
    (1, 1, 1),
    (0, 1, -1),
    (0, 1, 0),
    (0, 1, 1),
    (0, 0, 1),
];

#[cfg(test)]
mod tests {
    use super::*;

    fn cylinder(center: Vec2, radius: f32, out: &mut Vec<Vec3>) {
        for i in 0..40 {
            for j in 0..30 {
                let a = i as f32 / 40.0 * std::f32::consts::TAU;
                out.push(Vec3::new(center.x + radius * a.cos(), center.y + radius * a.sin(), 0.1 + j as f32 * 0.05));
            }
        }
    }

    #[test]
    fn people_0_8_m_apart_stay_two_clusters() {
        let mut pts = Vec::new();
        cylinder(Vec2::new(3.0, -0.4), 0.225, &mut pts);
        cylinder(Vec2::new(3.0, 0.4), 0.225, &mut pts);
        let mut out = Vec::new();
        cluster_points(&pts, &ClusterParams::default(), &mut ClusterScratch::default(), &mut out);
        assert_eq!(out.len(), 2);
        for c in &out {
            assert!((c.centroid.x - 3.0).abs() < 0.01 && (c.centroid.y.abs() - 0.4).abs() < 0.01);
            assert!((c.nearest_xy.x - 2.775).abs() < 0.05, "{}", c.nearest_xy);
            assert_eq!(c.points, 1200);
        }
        // Touching people merge.
        let mut pts = Vec::new();
        cylinder(Vec2::new(3.0, -0.2), 0.225, &mut pts);
        cylinder(Vec2::new(3.0, 0.2), 0.225, &mut pts);
        cluster_points(&pts, &ClusterParams::default(), &mut ClusterScratch::default(), &mut out);
        assert_eq!(out.len(), 1);
    }

    /// The roots of every voxel after uniting them by columns and by
    /// neighbour keys.
    fn roots_both_ways(points: &[Vec3], voxel_m: f32) -> Option<(Vec<u32>, Vec<u32>)> {
        let mut grid = VoxelGrid::default();
        grid.begin(voxel_m, points.len());
        for p in points {
            grid.add(*p);
        }
        let n = grid.len() as u32;
        let mut columns = Columns::default();
        if !columns.build(&grid) {
            return None;
        }
        let (mut by_columns, mut by_keys): (Vec<u32>, Vec<u32>) = ((0..n).collect(), (0..n).collect());
        columns.unite(&mut by_columns);
        unite_by_neighbour_keys(&grid, &mut by_keys);
        let roots = |parent: &mut Vec<u32>| (0..n).map(|i| find(parent, i)).collect();
        Some((roots(&mut by_columns), roots(&mut by_keys)))
    }

    #[test]
    fn columns_unite_the_voxels_the_neighbour_keys_do() {
        // Random clumps, sparse enough that many voxels touch only at a
        // corner or an edge, across the origin (negative coordinates too).
        let mut state = 7u64;
        let mut uniform = move || {
            state = state.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            (state >> 40) as f32 / (1u64 << 24) as f32
        };
        let mut pts = Vec::new();
        for _ in 0..60 {
            let c = Vec3::new(uniform() * 12.0 - 6.0, uniform() * 12.0 - 6.0, uniform() * 1.5);
            for _ in 0..40 {
                pts.push(c + Vec3::new(uniform(), uniform(), uniform()) * 0.6 - 0.3);
            }
        }
        let (by_columns, by_keys) = roots_both_ways(&pts, 0.1).expect("heights within a column mask");
        assert_eq!(by_columns, by_keys);
        let components = by_keys.iter().enumerate().filter(|&(i, &r)| i as u32 == r).count();
        assert!(components > 30 && components < by_keys.len() / 2, "{components} of {}", by_keys.len());
        // Heights beyond a mask's 63 bits: the per-voxel search.
        pts.push(Vec3::new(0.0, 0.0, 7.0));
        assert!(roots_both_ways(&pts, 0.1).is_none());
        let mut out = Vec::new();
        cluster_points(&pts, &ClusterParams::default(), &mut ClusterScratch::default(), &mut out);
        assert!(!out.is_empty());
    }

    #[test]
    fn small_clutter_is_dropped_and_order_does_not_matter() {
        let mut pts = Vec::new();
        cylinder(Vec2::new(2.0, 1.0), 0.2, &mut pts);
        pts.push(Vec3::new(6.0, 0.0, 1.0));
        pts.push(Vec3::NAN);
        let mut out = Vec::new();
        let mut s = ClusterScratch::default();
        cluster_points(&pts, &ClusterParams::default(), &mut s, &mut out);
        assert_eq!(out.len(), 1);
        let first = out[0];
        pts.reverse();
        cluster_points(&pts, &ClusterParams::default(), &mut s, &mut out);
        assert_eq!(out.len(), 1);
        assert!((out[0].centroid - first.centroid).length() < 1e-5);
        cluster_points(&[], &ClusterParams::default(), &mut s, &mut out);
        assert!(out.is_empty());
    }
}
