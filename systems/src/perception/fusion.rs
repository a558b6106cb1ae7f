//! Deprojection of depth images and their fusion into one cloud in the ego
//! frame, with voxel downsampling.
//!
//! Deprojection follows RealSense: Z = depth·scale, X = (u − cx)·Z/fx,
//! Y = (v − cy)·Z/fy in the camera's optical frame, then `ego_from_camera`.
//! Pixels with depth 0 (invalid) or outside [min, max] are skipped. The
//! voxel grid sorts points by voxel key and averages each voxel, so the
//! result does not depend on hashing or thread order.

use glam::{Vec3, Vec3A};

pub use pedrisk_components::perception::DepthCameraModel;

/// Calls `visit(pixel index, point in the ego frame)` for every valid
/// pixel of one depth image, every `stride`-th pixel in each direction.
/// Returns how many were visited. An image whose size does not match the
/// model, or a model that is not valid, visits nothing.
pub fn deproject_each(
    cam: &DepthCameraModel,
    depth: &[u16],
    stride: usize,
    range_m: (f32, f32),
    mut visit: impl FnMut(usize, Vec3),
) -> usize {
    let (w, h) = (cam.width as usize, cam.height as usize);
    if !cam.is_valid() || depth.len() != w * h {
        return 0;
    }
    let stride = stride.max(1);
    let mut n = 0;
    let m = cam.ego_from_camera.matrix3;
    let t: Vec3A = cam.ego_from_camera.translation;
    for v in (0..h).step_by(stride) {
        let yn = (v as f32 - cam.cy) / cam.fy;
        // The ray direction in the ego frame for this row, per unit of Z.
        let row: Vec3A = m.y_axis * yn + m.z_axis;
        for u in (0..w).step_by(stride) {
            let i = v * w + u;
            let d = depth[i];
            if d == 0 {
                continue;
            }
            let z = d as f32 * cam.depth_scale;
            if z < range_m.0 || z > range_m.1 {
                continue;
            }
            let xn = (u as f32 - cam.cx) / cam.fx;
            visit(i, (t + (row + m.x_axis * xn) * z).into());
            n += 1;
        }
    }
    n
}

/// Appends the valid pixels of one depth image, deprojected into the ego
/// frame, to `out` (see [`deproject_each`]).
pub fn deproject_into(
    cam: &DepthCameraModel,
    depth: &[u16],
    stride: usize,
    range_m: (f32, f32),
    out: &mut Vec<Vec3>,
) -> usize {
    deproject_each(cam, depth, stride, range_m, |_, p| out.push(p))
}

/// Buffers of [`voxel_downsample`], reused between frames: an
/// open-addressing table of occupied voxels (key, sum, count).
#[derive(Clone, Debug, Default)]
pub struct VoxelScratch {
    slots: Vec<(u64, Vec3, u32)>,
    occupied: Vec<u32>,
}

/// Marks an empty slot (no real key reaches it: keys use 63 bits).
const EMPTY: u64 = u64::MAX;

fn voxel_key(p: Vec3, inv: f32) -> Option<u64> {
    // 21 bits per axis around the origin: ±52 km at 5 cm, far beyond any range.
    let q = (p * inv).floor();
    if !q.is_finite() || q.abs().max_element() >= (1 << 20) as f32 {
        return None;
    }
    let f = |x: f32| (x as i64 + (1 << 20)) as u64;
    Some(f(q.x) << 42 | f(q.y) << 21 | f(q.z))
}

/// Replaces `points` by the centroids of their occupied voxels of size
/// `voxel_m`, in voxel-key order (so the result does not depend on the
/// input order or the table). Non-finite points are dropped.
///
/// Accumulates in a hash table and sorts only the occupied voxels: sorting
/// every point was 8 ms for a 75 000-point frame, measured.
pub fn voxel_downsample(points: &mut Vec<Vec3>, voxel_m: f32, s: &mut VoxelScratch) {
    let inv = 1.0 / voxel_m;
    // At most one voxel per point, so the table never fills; it stays small
    // enough to sit in cache.
    let cap = (points.len() + 1).next_power_of_two().max(16);
    s.slots.clear();
    s.slots.resize(cap, (EMPTY, Vec3::ZERO, 0));
    s.occupied.clear();
    let mask = cap - 1;
    let mut last: Option<(u64, usize)> = None;
    for p in points.iter() {
        let Some(key) = voxel_key(*p, inv) else { continue };
        // Points arrive in scanline order: most share the previous voxel.
        if let Some((k, i)) = last
            && k == key
        {
            s.slots[i].1 += *p;
            s.slots[i].2 += 1;
            continue;
        }
        // Fibonacci hashing, linear probing.
        let mut i = (key.wrapping_mul(0x9E37_79B9_7F4A_7C15) >> 32) as usize & mask;
        loop {
            let slot = &mut s.slots[i];
            if slot.0 == key {
                slot.1 += *p;
                slot.2 += 1;
                last = Some((key, i));
                break;
            }
            if slot.0 == EMPTY {
                *slot = (key, *p, 1);
                s.occupied.push(i as u32);
                last = Some((key, i));
                break;
            }
            i = (i + 1) & mask;
        }
    }
    let slots = &s.slots;
    s.occupied.sort_unstable_by_key(|&i| slots[i as usize].0);
    points.clear();
    points.extend(s.occupied.iter().map(|&i| {
        let (_, sum, n) = slots[i as usize];
        sum / n as f32
    }));
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::{Affine3A, Mat3A};

    fn forward_camera(w: u32, h: u32) -> DepthCameraModel {
        // Optical z → ego x, optical x → −y, optical y → −z, 1.3 m up.
        let m = Mat3A::from_cols(Vec3A::new(0.0, -1.0, 0.0), Vec3A::new(0.0, 0.0, -1.0), Vec3A::new(1.0, 0.0, 0.0));
        DepthCameraModel {
            width: w,
            height: h,
            fx: 100.0,
            fy: 100.0,
            cx: (w as f32 - 1.0) / 2.0,
            cy: (h as f32 - 1.0) / 2.0,
            depth_scale: 0.001,
            ego_from_camera: Affine3A { matrix3: m, translation: Vec3A::new(0.0, 0.0, 1.3) },
        }
    }

    #[test]
    fn deprojects_like_realsense_into_the_ego_frame() {
        let cam = forward_camera(5, 5);
        let mut depth = vec![0u16; 25];
        depth[2 * 5 + 2] = 2000; // centre pixel at 2 m
        depth[2 * 5 + 4] = 1000; // two pixels right of centre at 1 m
        let mut out = Vec::new();
        assert_eq!(deproject_into(&cam, &depth, 1, (0.1, 10.0), &mut out), 2);
        assert!((out[0] - Vec3::new(2.0, 0.0, 1.3)).length() < 1e-6);
        // x_opt = 2 px · 1 m / 100 px = 0.02 m to the right = −y in the ego frame.
        assert!((out[1] - Vec3::new(1.0, -0.02, 1.3)).length() < 1e-6);
    }

    #[test]
    fn bad_input_appends_nothing() {
        let mut cam = forward_camera(4, 4);
        let mut out = Vec::new();
        assert_eq!(deproject_into(&cam, &[1000; 15], 1, (0.1, 10.0), &mut out), 0, "wrong size");
        assert_eq!(deproject_into(&cam, &[0; 16], 1, (0.1, 10.0), &mut out), 0, "all invalid");
        cam.fx = f32::NAN;
        assert_eq!(deproject_into(&cam, &[1000; 16], 1, (0.1, 10.0), &mut out), 0, "NaN intrinsics");
        cam.fx = f32::INFINITY;
        assert!(!cam.is_valid());
    }

    #[test]
    fn voxels_average_and_are_deterministic() {
        let mut pts =
            vec![Vec3::new(0.01, 0.01, 0.01), Vec3::new(0.03, 0.03, 0.03), Vec3::new(0.51, 0.0, 0.0), Vec3::NAN];
        let mut s = VoxelScratch::default();
        voxel_downsample(&mut pts, 0.05, &mut s);
        assert_eq!(pts.len(), 2);
        assert!((pts[0] - Vec3::splat(0.02)).length() < 1e-6);
        let mut a: Vec<Vec3> =
            (0..1000).map(|i| Vec3::new((i % 37) as f32 * 0.013, (i % 11) as f32 * 0.07, 0.0)).collect();
        let mut b: Vec<Vec3> = a.iter().rev().copied().collect();
        voxel_downsample(&mut a, 0.05, &mut s);
        voxel_downsample(&mut b, 0.05, &mut s);
        assert_eq!(a.len(), b.len());
        for (p, q) in a.iter().zip(&b) {
            assert!((*p - *q).length() < 1e-5, "order of input does not matter");
        }
    }
}
