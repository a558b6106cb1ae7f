//! Statistics of depth images, to ground the simulator's `realsense`
//! profile in a real sensor: the share of valid pixels, and the residual of
//! planes fitted to small patches against their range.
//!
//! Patches of `PATCH`×`PATCH` pixels with at least 90 % valid depth are
//! deprojected and fitted with a plane by least squares (the smallest
//! eigenvalue of the points' covariance is the mean squared residual). Real
//! scenes are not all planar, so each range bin reports the 25th percentile
//! of patch residuals (the planar patches) beside the median.

use std::path::Path;

use pedrisk_scenes::sim::render::{self, DepthNoise, RenderScratch, View, World};
use pedrisk_scenes::sim::rig::Intrinsics;
use pedrisk_scenes::sim::world::{Ground, LABEL_FIRST_INSTANCE, Material, Primitive, Shape};
use pedrisk_systems::perception::ground::symmetric_eigen;
use serde::Deserialize;

pub const PATCH: usize = 16;
/// Range bins, m.
pub const BINS: [(f64, f64); 5] = [(0.3, 0.75), (0.75, 1.25), (1.25, 1.75), (1.75, 2.5), (2.5, 3.5)];

/// A 16-bit depth image in millimetres.
#[derive(Clone, Debug, PartialEq)]
pub struct DepthImage {
    pub width: usize,
    pub height: usize,
    pub mm: Vec<u16>,
}

pub fn load_depth_png(path: &Path) -> Result<DepthImage, crate::InputError> {
    let err = |e: &dyn std::fmt::Display| format!("{}: {e}", path.display());
    let file = std::fs::File::open(path).map_err(|e| err(&e))?;
    let mut reader = png::Decoder::new(std::io::BufReader::new(file)).read_info().map_err(|e| err(&e))?;
    let info = reader.info();
    if info.color_type != png::ColorType::Grayscale || info.bit_depth != png::BitDepth::Sixteen {
        return Err(format!(
            "{}: expected a 16-bit greyscale PNG, found {:?} {:?}",
            path.display(),
            info.color_type,
            info.bit_depth
        )
        .into());
    }
    let (w, h) = (info.width as usize, info.height as usize);
    let mut buf = vec![0u8; reader.output_buffer_size().ok_or_else(|| err(&"image too large"))?];
    reader.next_frame(&mut buf).map_err(|e| err(&e))?;
    // PNG stores 16-bit samples big-endian.
    let mm = buf.chunks_exact(2).take(w * h).map(|b| u16::from_be_bytes([b[0], b[1]])).collect();
    Ok(DepthImage { width: w, height: h, mm })
}

/// The depth intrinsics and baseline of `camera_info.json` (as in
/// ../shared/data/realsense).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DepthCamera {
    pub intrinsics: Intrinsics,
    pub baseline_m: f32,
}

pub fn load_camera_info(path: &Path) -> Result<DepthCamera, crate::InputError> {
    #[derive(Deserialize)]
    struct Depth {
        width: u32,
        height: u32,
        fx: f32,
        fy: f32,
        cx: f32,
        cy: f32,
        stereo_baseline_mm: f32,
    }
    #[derive(Deserialize)]
    struct File {
        depth: Depth,
    }
    let text = std::fs::read_to_string(path).map_err(|e| format!("{}: {e}", path.display()))?;
    let f: File = serde_json::from_str(&text).map_err(|e| format!("{}: {e}", path.display()))?;
    let d = f.depth;
    let ok = [d.fx, d.fy, d.cx, d.cy, d.stereo_baseline_mm].iter().all(|v| v.is_finite() && *v > 0.0);
    if !ok {
        return Err(format!("{}: intrinsics and baseline must be positive and finite", path.display()).into());
    }
    Ok(DepthCamera {
        intrinsics: Intrinsics { width: d.width, height: d.height, fx: d.fx, fy: d.fy, cx: d.cx, cy: d.cy },
        baseline_m: d.stereo_baseline_mm / 1000.0,
    })
}

/// (mean range, plane residual RMS) of every patch with enough valid depth.
pub fn patch_residuals(img: &DepthImage, k: &Intrinsics) -> Vec<(f64, f64)> {
    let mut out = Vec::new();
    for py in (0..img.height.saturating_sub(PATCH - 1)).step_by(PATCH) {
        for px in (0..img.width.saturating_sub(PATCH - 1)).step_by(PATCH) {
            let mut pts = Vec::with_capacity(PATCH * PATCH);
            for v in py..py + PATCH {
                for u in px..px + PATCH {
                    let d = img.mm[v * img.width + u];
                    if d > 0 {
                        let z = d as f64 * 1e-3;
                        pts.push([
                            (u as f64 - k.cx as f64) * z / k.fx as f64,
                            (v as f64 - k.cy as f64) * z / k.fy as f64,
                            z,
                        ]);
                    }
                }
            }
            if pts.len() * 10 < PATCH * PATCH * 9 {
                continue;
            }
            let n = pts.len() as f64;
            let mean = pts.iter().fold([0.0; 3], |m, p| [m[0] + p[0] / n, m[1] + p[1] / n, m[2] + p[2] / n]);
            let mut cov = [[0.0; 3]; 3];
            for p in &pts {
                let d = [p[0] - mean[0], p[1] - mean[1], p[2] - mean[2]];
                for i in 0..3 {
                    for j in 0..3 {
                        cov[i][j] += d[i] * d[j] / n;
                    }
                }
            }
            let range = (mean[0] * mean[0] + mean[1] * mean[1] + mean[2] * mean[2]).sqrt();
            let m = glam::DMat3::from_cols_array_2d(&cov).as_mat3();
            out.push((range, (symmetric_eigen(m).0[0] as f64).max(0.0).sqrt()));
        }
    }
    out
}

/// One range bin of a summary.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RangeBin {
    pub lo: f64,
    pub hi: f64,
    pub patches: usize,
    pub p25_rms_m: f64,
    pub median_rms_m: f64,
}

#[derive(Clone, Debug, PartialEq)]
pub struct DepthSummary {
    pub valid_ratio: f64,
    pub bins: Vec<RangeBin>,
}

pub fn summarize(img: &DepthImage, k: &Intrinsics) -> DepthSummary {
    let valid = img.mm.iter().filter(|&&d| d > 0).count() as f64 / img.mm.len().max(1) as f64;
    let res = patch_residuals(img, k);
    let bins = BINS
        .iter()
        .map(|&(lo, hi)| {
            let mut r: Vec<f64> = res.iter().filter(|(z, _)| *z >= lo && *z < hi).map(|x| x.1).collect();
            r.sort_by(f64::total_cmp);
            let q = |f: f64| if r.is_empty() { f64::NAN } else { r[((r.len() - 1) as f64 * f).round() as usize] };
            RangeBin { lo, hi, patches: r.len(), p25_rms_m: q(0.25), median_rms_m: q(0.5) }
        })
        .collect();
    DepthSummary { valid_ratio: valid, bins }
}

/// Per-pixel temporal noise between two frames of a static scene, per
/// range bin: σ = 1.4826 · median|d₁ − d₀| / √2 over pixels valid in both
/// (robust to the few pixels that change by a lot). `None` where a bin has
/// fewer than 100 pixels.
pub fn temporal_sigma(a: &DepthImage, b: &DepthImage) -> Vec<Option<f64>> {
    BINS.iter()
        .map(|&(lo, hi)| {
            let mut diffs: Vec<f64> =
                a.mm.iter()
                    .zip(&b.mm)
                    .filter(|(x, y)| **x > 0 && **y > 0)
                    .map(|(x, y)| (*x as f64 * 1e-3, *y as f64 * 1e-3))
                    .filter(|(x, _)| *x >= lo && *x < hi)
                    .map(|(x, y)| (x - y).abs())
                    .collect();
            if diffs.len() < 100 {
                return None;
            }
            diffs.sort_by(f64::total_cmp);
            Some(1.4826 * diffs[diffs.len() / 2] / std::f64::consts::SQRT_2)
        })
        .collect()
}

/// The reference scene of [`simulated_reference`], rendered exactly once:
/// a level camera facing a row of walls at 0.5, 1.0, 1.5, 2.0 and 3.0 m
/// (each a vertical strip of the view) over a floor 1.3 m below. Noise
/// profiles are then applied to it ([`Reference::with_noise`]), which is
/// what a fit varies.
pub struct Reference {
    view: View,
    z: Vec<f32>,
    labels: Vec<u16>,
    materials: Vec<Material>,
    baseline_m: f32,
}

impl Reference {
    pub fn new(cam: &DepthCamera) -> Self {
        let k = cam.intrinsics;
        let distances = [0.5f32, 1.0, 1.5, 2.0, 3.0];
        let mut primitives = Vec::new();
        // Strip i covers the image columns [i/5, (i+1)/5) of the width.
        for (i, &d) in distances.iter().enumerate() {
            let u0 = k.width as f32 * i as f32 / distances.len() as f32;
            let u1 = k.width as f32 * (i + 1) as f32 / distances.len() as f32;
            // Camera optical x (right) is world −y; columns map to y = −(u − cx)·d/fx.
            let y0 = -(u1 - k.cx) * d / k.fx;
            let y1 = -(u0 - k.cx) * d / k.fx;
            primitives.push(Primitive {
                shape: Shape::Box {
                    center: glam::Vec2::new(d + 0.05, 0.5 * (y0 + y1)),
                    half: glam::Vec2::new(0.05, 0.5 * (y1 - y0)),
                    cos: 1.0,
                    sin: 0.0,
                    z0: 0.0,
                    z1: 4.0,
                    tilt: glam::Vec2::ZERO,
                },
                label: LABEL_FIRST_INSTANCE + i as u16,
                material: Material::Concrete,
            });
        }
        let label_material = vec![Material::Concrete; LABEL_FIRST_INSTANCE as usize + distances.len()];
        let world =
            World { ground: Ground { material: Material::Concrete, ..Ground::default() }, primitives, label_material };
        let rot = pedrisk_scenes::sim::rig::body_from_optical();
        let view = View {
            intrinsics: k,
            world_from_camera: glam::Affine3A { matrix3: rot, translation: glam::Vec3A::new(0.0, 0.0, 1.3) },
            min_depth_m: 0.2,
            max_depth_m: 10.0,
        };
        let (w, h) = (k.width as usize, k.height as usize);
        let mut scratch = RenderScratch::default();
        let mut labels = vec![0u16; w * h];
        render::render_exact(&world, &view, &mut scratch, &mut labels);
        Self { view, z: scratch.z, labels, materials: world.label_material, baseline_m: cam.baseline_m }
    }

    /// Frame `frame` of the scene through `noise`, with this camera's baseline.
    pub fn with_noise(&self, noise: &DepthNoise, seed: u64, frame: u64) -> DepthImage {
        let k = self.view.intrinsics;
        let (w, h) = (k.width as usize, k.height as usize);
        let mut mm = vec![0u16; w * h];
        let noise = DepthNoise { baseline_m: self.baseline_m, ..*noise };
        render::apply_profile(&noise, &self.view, &self.z, &self.labels, &self.materials, seed, frame, 0, &mut mm);
        DepthImage { width: w, height: h, mm }
    }
}

/// Our `realsense` profile rendered with this camera's intrinsics and
/// baseline on the [`Reference`] scene.
pub fn simulated_reference(cam: &DepthCamera, seed: u64, frame: u64) -> DepthImage {
    Reference::new(cam).with_noise(&DepthNoise::realsense(), seed, frame)
}

/// How far a noise profile is from real frames: per range bin, simulated
/// over real temporal σ and 25th-percentile plane residual (the planar
/// patches: real scenes are not all planar), as ratios.
#[derive(Clone, Debug, PartialEq)]
pub struct ProfileMatch {
    pub temporal: Vec<Option<f64>>,
    pub residual: Vec<Option<f64>>,
}

impl ProfileMatch {
    /// The largest |ratio − 1| of the temporal σ and of the residuals.
    pub fn worst(&self) -> (f64, f64) {
        let worst = |v: &[Option<f64>]| v.iter().flatten().fold(0.0f64, |m, r| m.max((r - 1.0).abs()));
        (worst(&self.temporal), worst(&self.residual))
    }
}

/// A bin's residual is compared when both sides have this many patches.
pub const MIN_FIT_PATCHES: usize = 20;

/// What a comparison needs of two real frames: their temporal σ and the
/// first one's summary, computed once however many profiles are compared.
pub struct RealFrames {
    temporal: Vec<Option<f64>>,
    summary: DepthSummary,
}

impl RealFrames {
    pub fn new(real: (&DepthImage, &DepthImage), k: &Intrinsics) -> Self {
        Self { temporal: temporal_sigma(real.0, real.1), summary: summarize(real.0, k) }
    }
}

/// Compares two frames of `noise` on the reference scene with two real frames.
pub fn compare_profile(
    reference: &Reference,
    noise: &DepthNoise,
    real: (&DepthImage, &DepthImage),
    k: &Intrinsics,
    seed: u64,
) -> ProfileMatch {
    compare_with(reference, noise, &RealFrames::new(real, k), k, seed)
}

fn compare_with(
    reference: &Reference,
    noise: &DepthNoise,
    real: &RealFrames,
    k: &Intrinsics,
    seed: u64,
) -> ProfileMatch {
    let (s0, s1) = (reference.with_noise(noise, seed, 0), reference.with_noise(noise, seed, 1));
    let ratio = |s: Option<f64>, r: &Option<f64>| match (s, *r) {
        (Some(s), Some(r)) if r > 0.0 => Some(s / r),
        _ => None,
    };
    let temporal = temporal_sigma(&s0, &s1).into_iter().zip(&real.temporal).map(|(s, r)| ratio(s, r));
    let sim = summarize(&s0, k);
    let residual = sim.bins.iter().zip(&real.summary.bins).map(|(s, r)| {
        (s.patches >= MIN_FIT_PATCHES && r.patches >= MIN_FIT_PATCHES).then(|| s.p25_rms_m / r.p25_rms_m)
    });
    ProfileMatch { temporal: temporal.collect(), residual: residual.collect() }
}

/// Fits the `realsense` profile's noise terms to two real frames of a
/// static scene: the dropout from the share of valid pixels, then the
/// independent and correlated subpixel errors, their growth with range, the
/// independent floor and the correlation length, by coordinate descent over fixed grids
/// (each term in turn over its whole grid, the others held, until a round
/// changes nothing), minimising the worse of the temporal σ's largest error
/// over 20 % and the residuals' over 30 % (the bounds the sensor-model issue
/// asks for). Deterministic: fixed grids and start, ties to the first.
pub fn fit_noise(cam: &DepthCamera, real: (&DepthImage, &DepthImage), seed: u64) -> (DepthNoise, ProfileMatch) {
    let reference = Reference::new(cam);
    let k = &cam.intrinsics;
    let base = DepthNoise { dropout: 0.0, ..DepthNoise::fitted_d435() };
    let valid0 = summarize(&reference.with_noise(&base, seed, 0), k).valid_ratio;
    let real_frames = RealFrames::new(real, k);
    let real_valid = real_frames.summary.valid_ratio;
    let dropout =
        if valid0 > 0.0 { ((1.0 - real_valid / valid0).clamp(0.0, 1.0) * 1000.0).round() / 1000.0 } else { 0.0 };
    // Exact decimals, so that the printed fragment reads as the grid.
    let grid =
        |from: u32, to: u32, step: u32, scale: f32| (from..=to).step_by(step as usize).map(move |v| v as f32 / scale);
    let grids: [Vec<f32>; 5] = [
        grid(10, 40, 2, 1000.0).collect(),
        grid(40, 160, 10, 1000.0).collect(),
        grid(0, 10, 1, 10.0).collect(),
        grid(0, 6, 1, 10.0).collect(),
        grid(16, 64, 16, 1.0).collect(),
    ];
    let with = |n: DepthNoise, term: usize, v: f32| match term {
        0 => DepthNoise { subpixel: v, ..n },
        1 => DepthNoise { correlated_subpixel: v, ..n },
        2 => DepthNoise { range_exponent: v, ..n },
        3 => DepthNoise { floor_mm: v, ..n },
        _ => DepthNoise { correlation_px: v, ..n },
    };
    let score = |n: &DepthNoise| {
        let m = compare_with(&reference, n, &real_frames, k, seed);
        let (t, r) = m.worst();
        ((t / 0.2).max(r / 0.3), m)
    };
    let start = DepthNoise {
        subpixel: 0.02,
        correlated_subpixel: 0.08,
        range_exponent: 0.5,
        floor_mm: 0.3,
        correlation_px: 32.0,
        dropout: dropout as f32,
        ..base
    };
    let (mut best_score, mut best_match) = score(&start);
    let mut best = start;
    for _round in 0..8 {
        let before = best;
        for (term, values) in grids.iter().enumerate() {
            for &v in values {
                let candidate = with(best, term, v);
                let (s, m) = score(&candidate);
                if s < best_score {
                    (best_score, best_match, best) = (s, m, candidate);
                }
            }
        }
        if best == before {
            break;
        }
    }
    (best, best_match)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The fitted profile's correlated error is smooth over a 16-pixel
    /// patch, so a plane absorbs it: the residual is the independent part,
    /// well below the temporal σ (as the real sensor's is).
    #[test]
    fn a_plane_absorbs_the_correlated_error() {
        let cam = DepthCamera {
            intrinsics: Intrinsics { width: 640, height: 480, fx: 390.4, fy: 390.4, cx: 331.4, cy: 242.2 },
            baseline_m: 0.05017,
        };
        let reference = Reference::new(&cam);
        let noise = DepthNoise::fitted_d435();
        let (a, b) = (reference.with_noise(&noise, 3, 0), reference.with_noise(&noise, 3, 1));
        let s = summarize(&a, &cam.intrinsics);
        let t = temporal_sigma(&a, &b);
        for (bin, sd) in s.bins.iter().zip(&t) {
            let (Some(sd), true) = (sd, bin.patches > 20 && bin.lo >= 1.25) else { continue };
            assert!(bin.p25_rms_m < 0.5 * sd, "{bin:?} against temporal σ {sd}");
        }
        // Deterministic per (seed, frame); a new frame draws a new field.
        assert_eq!(a, reference.with_noise(&noise, 3, 0));
        assert_ne!(a, b);
    }

    #[test]
    fn simulated_reference_residual_follows_the_formula() {
        let cam = DepthCamera {
            intrinsics: Intrinsics { width: 640, height: 480, fx: 390.4, fy: 390.4, cx: 331.4, cy: 242.2 },
            baseline_m: 0.05017,
        };
        let s = summarize(&simulated_reference(&cam, 1, 0), &cam.intrinsics);
        assert!(s.valid_ratio > 0.9, "{}", s.valid_ratio);
        let noise = DepthNoise { baseline_m: cam.baseline_m, ..DepthNoise::realsense() };
        for b in s.bins.iter().filter(|b| b.patches > 20) {
            let mid = 0.5 * (b.lo + b.hi);
            let (independent, correlated) = noise.sigma_parts(mid as f32, cam.intrinsics.fx);
            let (sigma, correlated) = (independent as f64, correlated as f64);
            // Walls face the camera: the plane residual is the independent
            // part of the noise (within the bin's spread of ranges and mm
            // rounding); the correlated part is smooth over a patch, so a
            // plane absorbs most of it.
            assert!(b.median_rms_m < 2.0 * sigma + 0.001 && b.median_rms_m > 0.4 * sigma, "{b:?} vs σ {sigma}");
            assert_eq!(correlated, 0.0, "the default profile draws pixels independently");
        }
        // Two frames of the reference: the temporal σ is the formula's.
        let t = temporal_sigma(&simulated_reference(&cam, 1, 0), &simulated_reference(&cam, 1, 1));
        for (&(lo, hi), sd) in BINS.iter().zip(&t) {
            if let Some(sd) = sd {
                let sigma = noise.sigma_z((0.5 * (lo + hi)) as f32, cam.intrinsics.fx) as f64;
                if sigma > 0.003 {
                    assert!((sd / sigma - 1.0).abs() < 0.5, "{lo}-{hi} m: temporal σ {sd} vs {sigma}");
                }
            }
        }
    }
}
