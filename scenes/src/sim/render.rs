//! Rendering depth images by ray casting with analytic intersections, rows
//! in parallel (rayon), and the depth noise profiles.

use glam::{Affine3A, Mat3A, Vec3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use super::rig::Intrinsics;
use super::world::{Ground, LABEL_NONE, Material, Primitive, Ray, bounds, intersect, intersect_ground};

/// Everything visible at one instant.
#[derive(Clone, Debug, Default)]
pub struct World {
    pub ground: Ground,
    pub primitives: Vec<Primitive>,
    /// Material of each label (index = label), for the noise profile.
    pub label_material: Vec<Material>,
}

#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum NoiseProfile {
    /// Exact depth, rounded to the millimetre.
    #[default]
    Clean,
    /// D4xx-like: range-dependent Gaussian error, dropouts, flying pixels at
    /// depth edges, and missing depth on poorly textured materials.
    Realsense,
}

/// Parameters of the `realsense` profile (BRIEF §10.1).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct DepthNoise {
    pub profile: NoiseProfile,
    /// Subpixel disparity error (0.08 typical, 0.03 in good conditions).
    pub subpixel: f32,
    /// Stereo baseline, m.
    pub baseline_m: f32,
    /// Share of valid pixels dropped at random.
    pub dropout: f32,
    /// Probability that a pixel at a depth edge takes a depth between the two sides.
    pub flying_pixel: f32,
    /// A depth step larger than this fraction of the depth, plus 5 cm, is an edge.
    pub edge_ratio: f32,
    /// Apply the per-material invalid-depth probabilities.
    pub materials: bool,
}

impl Default for DepthNoise {
    fn default() -> Self {
        Self {
            profile: NoiseProfile::Clean,
            subpixel: 0.08,
            baseline_m: 0.05,
            dropout: 0.01,
            flying_pixel: 0.5,
            edge_ratio: 0.05,
            materials: true,
        }
    }
}

impl DepthNoise {
    pub fn realsense() -> Self {
        Self { profile: NoiseProfile::Realsense, ..Self::default() }
    }

    /// RMS depth error at depth z (m) for focal length f (px).
    pub fn sigma_z(&self, z: f32, f_px: f32) -> f32 {
        z * z * self.subpixel / (f_px * self.baseline_m)
    }
}

/// One camera at one instant.
#[derive(Clone, Copy, Debug)]
pub struct View {
    pub intrinsics: Intrinsics,
    pub world_from_camera: Affine3A,
    pub min_depth_m: f32,
    pub max_depth_m: f32,
}

/// Per-camera buffers reused between frames.
#[derive(Clone, Debug, Default)]
pub struct RenderScratch {
    /// Exact depth Z per pixel (0 = nothing hit), m.
    pub z: Vec<f32>,
    /// Pixel bounds (u0, u1, v0, v1) of each primitive, for culling.
    bounds: Vec<(i32, i32, i32, i32)>,
}

/// Conservative pixel bounds of a primitive, or None when it is behind.
fn pixel_bounds(
    prim: &Primitive,
    camera_from_world: &Affine3A,
    k: &Intrinsics,
    max_depth: f32,
) -> Option<(i32, i32, i32, i32)> {
    let (lo, hi) = bounds(&prim.shape);
    let (mut u0, mut u1, mut v0, mut v1) = (f32::MAX, f32::MIN, f32::MAX, f32::MIN);
    let mut any_front = false;
    for i in 0..8 {
        let c = Vec3::new(
            if i & 1 == 0 { lo.x } else { hi.x },
            if i & 2 == 0 { lo.y } else { hi.y },
            if i & 4 == 0 { lo.z } else { hi.z },
        );
        let p = camera_from_world.transform_point3(c);
        if p.z <= 0.05 {
            // A corner behind or at the camera: the projection is unbounded.
            return if camera_from_world.transform_point3(0.5 * (lo + hi)).z > -(hi - lo).length() {
                Some((0, k.width as i32 - 1, 0, k.height as i32 - 1))
            } else {
                None
            };
        }
        any_front |= p.z < max_depth + (hi - lo).length();
        let (u, v) = (k.fx * p.x / p.z + k.cx, k.fy * p.y / p.z + k.cy);
        u0 = u0.min(u);
        u1 = u1.max(u);
        v0 = v0.min(v);
        v1 = v1.max(v);
    }
    let (w, h) = (k.width as f32, k.height as f32);
    if !any_front || u1 < -1.0 || v1 < -1.0 || u0 > w || v0 > h {
        return None;
    }
    Some((
        u0.floor().max(0.0) as i32 - 1,
        u1.ceil().min(w) as i32 + 1,
        v0.floor().max(0.0) as i32 - 1,
        v1.ceil().min(h) as i32 + 1,
    ))
}

/// Casts one ray per pixel: exact depth Z into `scratch.z` and labels into
/// `labels` (row-major, width × height).
pub fn render_exact(world: &World, view: &View, scratch: &mut RenderScratch, labels: &mut [u16]) {
    let k = view.intrinsics;
    let (w, h) = (k.width as usize, k.height as usize);
    scratch.z.resize(w * h, 0.0);
    let camera_from_world = view.world_from_camera.inverse();
    scratch.bounds.clear();
    scratch.bounds.extend(
        world
            .primitives
            .iter()
            .map(|p| pixel_bounds(p, &camera_from_world, &k, view.max_depth_m).unwrap_or((1, 0, 1, 0))),
    );
    let rot: Mat3A = view.world_from_camera.matrix3;
    let origin: Vec3 = view.world_from_camera.translation.into();
    let bounds = &scratch.bounds;
    scratch.z.par_chunks_mut(w).zip(labels.par_chunks_mut(w)).enumerate().for_each(|(v, (zrow, lrow))| {
        let yn = (v as f32 - k.cy) / k.fy;
        let row_base: Vec3 = (rot.y_axis * yn + rot.z_axis).into();
        let col: Vec3 = rot.x_axis.into();
        // The primitives that can appear in this row.
        let mut cand: [u16; 64] = [0; 64];
        let mut n_cand = 0;
        for (i, b) in bounds.iter().enumerate() {
            if (b.2..=b.3).contains(&(v as i32)) && n_cand < cand.len() {
                cand[n_cand] = i as u16;
                n_cand += 1;
            }
        }
        let overflow = bounds.iter().filter(|b| (b.2..=b.3).contains(&(v as i32))).count() > cand.len();
        for u in 0..w {
            let xn = (u as f32 - k.cx) / k.fx;
            let ray = Ray { o: origin, d: row_base + col * xn };
            let (mut t, mut label) = intersect_ground(&world.ground, &ray, 0.0).unwrap_or((f32::INFINITY, LABEL_NONE));
            let mut test = |i: usize| {
                let b = bounds[i];
                if (u as i32) < b.0 || (u as i32) > b.1 {
                    return;
                }
                let p = &world.primitives[i];
                if let Some(ti) = intersect(&p.shape, &ray, 0.0)
                    && ti < t
                {
                    t = ti;
                    label = p.label;
                }
            };
            if overflow {
                (0..bounds.len()).for_each(&mut test);
            } else {
                cand[..n_cand].iter().for_each(|&i| test(i as usize));
            }
            zrow[u] = if t.is_finite() { t } else { 0.0 };
            lrow[u] = label;
        }
    });
}

fn row_seed(seed: u64, frame: u64, camera: usize, row: usize) -> u64 {
    // SplitMix64 of the packed coordinates: independent streams per row, so
    // the result is the same whichever thread renders which row.
    let mut z = seed ^ (frame << 24) ^ ((camera as u64) << 16) ^ row as u64;
    z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// Turns exact depth into a RealSense-like u16 image in millimetres
/// (0 = invalid), by the configured profile.
#[allow(clippy::too_many_arguments)]
pub fn apply_profile(
    noise: &DepthNoise,
    view: &View,
    z: &[f32],
    labels: &[u16],
    materials: &[Material],
    seed: u64,
    frame: u64,
    camera: usize,
    out: &mut [u16],
) {
    let k = view.intrinsics;
    let w = k.width as usize;
    let f_px = k.fx.max(k.fy);
    let (zmin, zmax) = (view.min_depth_m, view.max_depth_m);
    let to_mm =
        |z: f32| -> u16 { if z >= zmin && z <= zmax { (z * 1000.0).round().clamp(1.0, 65535.0) as u16 } else { 0 } };
    out.par_chunks_mut(w).enumerate().for_each(|(v, orow)| {
        let zrow = &z[v * w..(v + 1) * w];
        if noise.profile == NoiseProfile::Clean {
            for (o, &zz) in orow.iter_mut().zip(zrow) {
                *o = if zz > 0.0 { to_mm(zz) } else { 0 };
            }
            return;
        }
        let mut rng = ChaCha8Rng::seed_from_u64(row_seed(seed, frame, camera, v));
        let below = if (v + 1) * w < z.len() { Some(&z[(v + 1) * w..(v + 2) * w]) } else { None };
        let lrow = &labels[v * w..(v + 1) * w];
        for u in 0..w {
            let zz = zrow[u];
            // Draw every random number for every pixel, so that one pixel's
            // outcome never shifts another's stream.
            let (r_drop, r_mat, r_fly, r_mix): (f32, f32, f32, f32) =
                (rng.random(), rng.random(), rng.random(), rng.random());
            let gauss: f32 = StandardNormal.sample(&mut rng);
            if zz <= 0.0 || r_drop < noise.dropout {
                orow[u] = 0;
                continue;
            }
            if noise.materials && materials.get(lrow[u] as usize).is_some_and(|m| r_mat < m.invalid_probability()) {
                orow[u] = 0;
                continue;
            }
            let mut zn = zz;
            let right = if u + 1 < w { zrow[u + 1] } else { 0.0 };
            let down = below.map_or(0.0, |b| b[u]);
            for nb in [right, down] {
                if nb > 0.0 && (nb - zz).abs() > noise.edge_ratio * zz + 0.05 && r_fly < noise.flying_pixel {
                    zn = zz + (nb - zz) * r_mix;
                    break;
                }
            }
            zn += gauss * noise.sigma_z(zn, f_px);
            orow[u] = to_mm(zn);
        }
    });
}
