//! Clustering of object points by connected components of occupied voxels
//! (26-connectivity), the voxel-grid variant of Euclidean clustering
//! (BRIEF §1a).
//!
//! Chosen over DBSCAN because it is linear after one sort, needs no k-d
//! tree, and on the device's downsampled clouds (a few thousand object
//! points) it separates people whose bodies are more than about two voxels
//! apart: with 0.1 m voxels, two people 0.8 m apart (a 0.35 m gap) stay
//! two clusters. Deterministic: voxels are visited in key order.

use glam::{IVec3, Vec2, Vec3};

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
    pub centroid: Vec3,
    /// The point whose ground projection is nearest the wearer.
    pub nearest_xy: Vec2,
    pub min: Vec3,
    pub max: Vec3,
    pub points: u32,
}

/// Buffers reused between frames.
#[derive(Clone, Debug, Default)]
pub struct ClusterScratch {
    keyed: Vec<(IVec3, u32)>,
    voxels: Vec<(IVec3, u32, u32)>,
    parent: Vec<u32>,
    acc: Vec<(Vec3, Vec2, f32, Vec3, Vec3, u32)>,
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
    let inv = 1.0 / params.voxel_m;
    s.keyed.clear();
    s.keyed.extend(
        points
            .iter()
            .enumerate()
            .filter(|(_, p)| p.is_finite())
            .map(|(i, p)| ((*p * inv).floor().as_ivec3(), i as u32)),
    );
    s.keyed.sort_unstable_by_key(|a| (a.0.x, a.0.y, a.0.z, a.1));
    // Occupied voxels with their range in `keyed`.
    s.voxels.clear();
    let mut i = 0;
    while i < s.keyed.len() {
        let key = s.keyed[i].0;
        let start = i;
        while i < s.keyed.len() && s.keyed[i].0 == key {
            i += 1;
        }
        s.voxels.push((key, start as u32, i as u32));
    }
    let n = s.voxels.len();
    s.parent.clear();
    s.parent.extend(0..n as u32);
    let lookup = |voxels: &[(IVec3, u32, u32)], k: IVec3| {
        voxels.binary_search_by(|v| (v.0.x, v.0.y, v.0.z).cmp(&(k.x, k.y, k.z))).ok()
    };
    for vi in 0..n {
        let k = s.voxels[vi].0;
        // Half of the 26 neighbours suffice: each pair is seen once.
        for (dx, dy, dz) in NEIGHBOURS {
            if let Some(vj) = lookup(&s.voxels, k + IVec3::new(dx, dy, dz)) {
                let (a, b) = (find(&mut s.parent, vi as u32), find(&mut s.parent, vj as u32));
                if a != b {
                    // Union towards the smaller index: deterministic roots.
                    let (lo, hi) = (a.min(b), a.max(b));
                    s.parent[hi as usize] = lo;
                }
            }
        }
    }
    s.acc.clear();
    s.acc.resize(
        n,
        (Vec3::ZERO, Vec2::ZERO, f32::INFINITY, Vec3::splat(f32::INFINITY), Vec3::splat(f32::NEG_INFINITY), 0),
    );
    for vi in 0..n {
        let root = find(&mut s.parent, vi as u32) as usize;
        let (_, a, b) = s.voxels[vi];
        for &(_, pi) in &s.keyed[a as usize..b as usize] {
            let p = points[pi as usize];
            let acc = &mut s.acc[root];
            acc.0 += p;
            let d = p.truncate().length();
            if d < acc.2 {
                acc.2 = d;
                acc.1 = p.truncate();
            }
            acc.3 = acc.3.min(p);
            acc.4 = acc.4.max(p);
            acc.5 += 1;
        }
    }
    out.extend(s.acc.iter().filter(|a| a.5 >= params.min_points.max(1)).map(|a| Cluster {
        centroid: a.0 / a.5 as f32,
        nearest_xy: a.1,
        min: a.3,
        max: a.4,
        points: a.5,
    }));
    out.sort_by(|a, b| a.nearest_xy.length().total_cmp(&b.nearest_xy.length()));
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
