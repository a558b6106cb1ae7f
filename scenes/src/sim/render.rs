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
    /// Per-pixel subpixel disparity error, independent between pixels
    /// (0.08 is the datasheet's typical total; see `correlated_subpixel`).
    pub subpixel: f32,
    /// Subpixel disparity error shared by neighbouring pixels: a smooth
    /// random field of unit variance with a correlation length of
    /// `correlation_px`, drawn anew each frame. A real D435's plane
    /// residuals are 2–4× below its temporal σ (docs/simulation.md): most of
    /// its error moves whole patches, which a plane fit absorbs.
    pub correlated_subpixel: f32,
    /// How both errors grow beyond the disparity law: σ_z is
    /// z²·subpixel·(z / 1 m)^range_exponent / (f·b) (and likewise the
    /// correlated term). The real sensor's grows faster than z².
    pub range_exponent: f32,
    /// A floor under the independent error, mm (what a near surface still shows).
    pub floor_mm: f32,
    /// Grid spacing of the correlated field, px (bilinear between the nodes).
    pub correlation_px: f32,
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
            // The datasheet's independent per-pixel model, still what
            // experiments 4 and 5 run on: the fitted D435 terms
            // ([`DepthNoise::fitted_d435`]) break the perception pipeline
            // at range today (docs/simulation.md).
            subpixel: 0.08,
            correlated_subpixel: 0.0,
            range_exponent: 0.0,
            floor_mm: 0.0,
            correlation_px: FITTED.correlation_px,
            baseline_m: 0.05,
            dropout: 0.01,
            flying_pixel: 0.5,
            edge_ratio: 0.05,
            materials: true,
        }
    }
}

/// The `realsense` profile's noise terms fitted to the real D435 frames of
/// `../shared/data/realsense` by `pedrisk depth-stats --fit` (temporal σ per
/// range bin and 16 × 16-patch plane residuals; docs/simulation.md).
pub struct FittedNoise {
    pub subpixel: f32,
    pub correlated_subpixel: f32,
    pub range_exponent: f32,
    pub floor_mm: f32,
    pub correlation_px: f32,
    pub dropout: f32,
}

pub const FITTED: FittedNoise = FittedNoise {
    subpixel: 0.02,
    correlated_subpixel: 0.08,
    range_exponent: 0.3,
    floor_mm: 0.3,
    correlation_px: 32.0,
    dropout: 0.058,
};

impl DepthNoise {
    pub fn realsense() -> Self {
        Self { profile: NoiseProfile::Realsense, ..Self::default() }
    }

    /// The `realsense` profile with the terms fitted to the real D435
    /// frames ([`FITTED`]): spatially correlated error, faster growth with
    /// range, a floor, and the real share of invalid pixels.
    pub fn fitted_d435() -> Self {
        Self {
            subpixel: FITTED.subpixel,
            correlated_subpixel: FITTED.correlated_subpixel,
            range_exponent: FITTED.range_exponent,
            floor_mm: FITTED.floor_mm,
            correlation_px: FITTED.correlation_px,
            dropout: FITTED.dropout,
            ..Self::realsense()
        }
    }

    /// RMS depth error at depth z (m) for focal length f (px): both terms.
    pub fn sigma_z(&self, z: f32, f_px: f32) -> f32 {
        let (i, c) = self.sigma_parts(z, f_px);
        (i * i + c * c).sqrt()
    }

    /// The independent and the correlated RMS depth error at depth z (m).
    pub fn sigma_parts(&self, z: f32, f_px: f32) -> (f32, f32) {
        let law = z * z * z.max(0.0).powf(self.range_exponent) / (f_px * self.baseline_m);
        let independent = law * self.subpixel;
        let floor = self.floor_mm * 1e-3;
        ((independent * independent + floor * floor).sqrt(), law * self.correlated_subpixel)
    }
}

/// A smooth random field of unit variance over one image: independent
/// normals on a grid of nodes `cell` px apart, bilinearly interpolated and
/// renormalised by the weights' norm so that its variance is 1 at every
/// pixel (plain bilinear interpolation would dip to 1/4 between nodes).
/// Separable: per column two normalised weights, per row the two node rows
/// blended once, so a pixel costs two multiply-adds.
struct NoiseField {
    cols: usize,
    nodes: Vec<f32>,
    col_node: Vec<u32>,
    col_w: Vec<(f32, f32)>,
    cell: f32,
}

impl NoiseField {
    fn new(width: usize, height: usize, cell: f32, seed: u64) -> Self {
        let cell = cell.max(1.0);
        let cols = (width as f32 / cell).ceil() as usize + 2;
        let rows = (height as f32 / cell).ceil() as usize + 2;
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let nodes = (0..cols * rows).map(|_| StandardNormal.sample(&mut rng)).collect();
        let (mut col_node, mut col_w) = (Vec::with_capacity(width), Vec::with_capacity(width));
        for u in 0..width {
            let (i, w) = Self::weights(u, cell);
            col_node.push(i as u32);
            col_w.push(w);
        }
        Self { cols, nodes, col_node, col_w, cell }
    }

    /// The node left of (above) pixel index `x`, and the two weights, normalised.
    fn weights(x: usize, cell: f32) -> (usize, (f32, f32)) {
        let g = x as f32 / cell;
        let i = g as usize;
        let a = g - i as f32;
        let n = ((1.0 - a) * (1.0 - a) + a * a).sqrt();
        (i, ((1.0 - a) / n, a / n))
    }

    /// Row v of the field into `out` (one value per column).
    fn row(&self, v: usize, line: &mut Vec<f32>, out: &mut [f32]) {
        let (j, (b0, b1)) = Self::weights(v, self.cell);
        let (r0, r1) =
            (&self.nodes[j * self.cols..(j + 1) * self.cols], &self.nodes[(j + 1) * self.cols..(j + 2) * self.cols]);
        line.clear();
        line.extend(r0.iter().zip(r1).map(|(a, b)| b0 * a + b1 * b));
        for ((o, &i), &(a0, a1)) in out.iter_mut().zip(&self.col_node).zip(&self.col_w) {
            *o = a0 * line[i as usize] + a1 * line[i as usize + 1];
        }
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

/// Pixel bounds of a primitive's world AABB, clipped at the near plane
/// (corners in front, plus where the box's edges cross the near plane), or
/// None when nothing of it is in front within range.
fn pixel_bounds(
    prim: &Primitive,
    camera_from_world: &Affine3A,
    k: &Intrinsics,
    max_depth: f32,
) -> Option<(i32, i32, i32, i32)> {
    const NEAR: f32 = 0.05;
    let (lo, hi) = bounds(&prim.shape);
    let corners: [Vec3; 8] = std::array::from_fn(|i| {
        camera_from_world.transform_point3(Vec3::new(
            if i & 1 == 0 { lo.x } else { hi.x },
            if i & 2 == 0 { lo.y } else { hi.y },
            if i & 4 == 0 { lo.z } else { hi.z },
        ))
    });
    if corners.iter().all(|c| c.z <= NEAR) || corners.iter().all(|c| c.z > max_depth + (hi - lo).length()) {
        return None;
    }
    let (mut u0, mut u1, mut v0, mut v1) = (f32::MAX, f32::MIN, f32::MAX, f32::MIN);
    let mut add = |p: Vec3| {
        let (u, v) = (k.fx * p.x / p.z + k.cx, k.fy * p.y / p.z + k.cy);
        u0 = u0.min(u);
        u1 = u1.max(u);
        v0 = v0.min(v);
        v1 = v1.max(v);
    };
    for (i, c) in corners.iter().enumerate() {
        if c.z > NEAR {
            add(*c);
        }
        // The three edges from this corner to corners differing in one bit.
        for bit in [1, 2, 4] {
            let j = i | bit;
            if j == i {
                continue;
            }
            let (a, b) = (*c, corners[j]);
            if (a.z > NEAR) != (b.z > NEAR) {
                add(a + (b - a) * ((NEAR - a.z) / (b.z - a.z)));
            }
        }
    }
    let (w, h) = (k.width as f32, k.height as f32);
    if u1 < -1.0 || v1 < -1.0 || u0 > w || v0 > h {
        return None;
    }
    let clamp = |x: f32, hi: f32| x.clamp(-2.0, hi + 2.0) as i32;
    Some((clamp(u0.floor(), w) - 1, clamp(u1.ceil(), w) + 1, clamp(v0.floor(), h) - 1, clamp(v1.ceil(), h) + 1))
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
    let (zmin, zmax) = (view.min_depth_m, view.max_depth_m);
    scratch.z.par_chunks_mut(w).zip(labels.par_chunks_mut(w)).enumerate().for_each(|(v, (zrow, lrow))| {
        let yn = (v as f32 - k.cy) / k.fy;
        let row_base: Vec3 = (rot.y_axis * yn + rot.z_axis).into();
        let col: Vec3 = rot.x_axis.into();
        let ray_at = |u: usize| Ray { o: origin, d: row_base + col * ((u as f32 - k.cx) / k.fx) };
        // Z-buffer per row: the ground everywhere, then each primitive only
        // over its own pixel span.
        for u in 0..w {
            let (t, label) = intersect_ground(&world.ground, &ray_at(u), 0.0).unwrap_or((f32::INFINITY, LABEL_NONE));
            zrow[u] = t;
            lrow[u] = label;
        }
        let vi = v as i32;
        for (p, b) in world.primitives.iter().zip(bounds.iter()) {
            if vi < b.2 || vi > b.3 {
                continue;
            }
            let (u0, u1) = (b.0.max(0) as usize, (b.1.min(w as i32 - 1)).max(-1));
            if u1 < 0 {
                continue;
            }
            for u in u0..=u1 as usize {
                if let Some(t) = intersect(&p.shape, &ray_at(u), 0.0)
                    && t < zrow[u]
                {
                    zrow[u] = t;
                    lrow[u] = p.label;
                }
            }
        }
        // Labels only where the camera can measure, so that the mask and the
        // depth agree (objects beyond range are culled anyway).
        for (z, l) in zrow.iter_mut().zip(lrow.iter_mut()) {
            if !(*z >= zmin && *z <= zmax) {
                *l = LABEL_NONE;
            }
            if !z.is_finite() {
                *z = 0.0;
            }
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
    // The correlated field has its own stream, so the per-pixel draws are
    // those of a profile without it.
    let field = (noise.profile == NoiseProfile::Realsense && noise.correlated_subpixel > 0.0).then(|| {
        NoiseField::new(w, z.len() / w.max(1), noise.correlation_px, row_seed(seed, frame, camera, usize::MAX >> 1))
    });
    out.par_chunks_mut(w).enumerate().for_each_init(
        // Sized on first use: the clean profile needs neither buffer.
        || (Vec::new(), Vec::new()),
        |(line, frow), (v, orow)| {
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
            // Without a field the row stays the zeros it was sized with.
            frow.resize(w, 0.0);
            if let Some(f) = &field {
                f.row(v, line, frow);
            }
            for u in 0..w {
                let zz = zrow[u];
                // Every pixel draws the same amount of randomness (one u64 split
                // into four 16-bit uniforms, and one normal), so that one pixel's
                // outcome never shifts another's stream.
                let bits: u64 = rng.random();
                let unit = |k: u32| ((bits >> (16 * k)) & 0xffff) as f32 * (1.0 / 65536.0);
                let (r_drop, r_mat, r_fly, r_mix) = (unit(0), unit(1), unit(2), unit(3));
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
                let (ind, cor) = noise.sigma_parts(zn, f_px);
                zn += gauss * ind + frow[u] * cor;
                orow[u] = to_mm(zn);
            }
        },
    );
}
