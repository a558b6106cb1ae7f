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

/// Our `realsense` profile rendered with this camera's intrinsics and
/// baseline: a level camera facing a row of walls at 0.5, 1.0, 1.5, 2.0
/// and 3.0 m (each a vertical strip of the view) over a floor 1.3 m below.
pub fn simulated_reference(cam: &DepthCamera, seed: u64, frame: u64) -> DepthImage {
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
            },
            label: LABEL_FIRST_INSTANCE + i as u16,
            material: Material::Concrete,
        });
    }
    let mut label_material = vec![Material::Concrete; LABEL_FIRST_INSTANCE as usize + distances.len()];
    label_material[1] = Material::Concrete;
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
    let mut mm = vec![0u16; w * h];
    let noise = DepthNoise { baseline_m: cam.baseline_m, ..DepthNoise::realsense() };
    render::apply_profile(&noise, &view, &scratch.z, &labels, &world.label_material, seed, frame, 0, &mut mm);
    DepthImage { width: w, height: h, mm }
}

#[cfg(test)]
mod tests {
    use super::*;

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
            let sigma = noise.sigma_z(mid as f32, cam.intrinsics.fx) as f64;
            // Walls face the camera: the plane residual is the depth noise
            // (within the bin's spread of ranges and mm rounding).
            assert!(b.median_rms_m < 2.0 * sigma + 0.001 && b.median_rms_m > 0.4 * sigma, "{b:?} vs σ {sigma}");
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
