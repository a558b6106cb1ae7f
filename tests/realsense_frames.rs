//! The real D435 frames in ../shared/data/realsense against the
//! simulator's `realsense` profile. Skipped with a notice when the data is
//! absent, except under CI.
#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    reason = "tests, benches and examples fail loudly on a broken invariant"
)]

mod common;

use pedrisk_plugins::depth_stats::{
    BINS, Reference, compare_profile, fit_noise, load_camera_info, load_depth_png, summarize,
};
use pedrisk_scenes::sim::render::DepthNoise;

#[test]
fn real_frames_load_and_ground_the_noise_profile() {
    let Some(data) = common::shared_data() else { return };
    let dir = data.join("realsense");
    let cam = load_camera_info(&dir.join("camera_info.json")).unwrap();
    assert_eq!((cam.intrinsics.width, cam.intrinsics.height), (640, 480));
    assert!((cam.baseline_m - 0.05017).abs() < 1e-4);
    let a = load_depth_png(&dir.join("depth_0.png")).unwrap();
    let b = load_depth_png(&dir.join("depth_1.png")).unwrap();
    // The README of the data says 93.3 % valid, 0.34–3.18 m.
    let s = summarize(&a, &cam.intrinsics);
    assert!((s.valid_ratio - 0.933).abs() < 0.002, "{}", s.valid_ratio);
    let max = *a.mm.iter().max().unwrap();
    assert!((3000..=3300).contains(&max), "{max}");

    // The fitted D435 terms: within 20 % of these frames' temporal σ in
    // every range bin and within 30 % of their planar patches' residual,
    // and the fit, run again, gives them.
    let reference = Reference::new(&cam);
    let m = compare_profile(&reference, &DepthNoise::fitted_d435(), (&a, &b), &cam.intrinsics, 0);
    assert_eq!(m.temporal.iter().flatten().count(), BINS.len(), "every bin compared: {m:?}");
    assert!(m.residual.iter().flatten().count() >= 4, "{m:?}");
    let (t, r) = m.worst();
    assert!(t <= 0.2 && r <= 0.3, "temporal off by {t:.3}, residual by {r:.3}: {m:?}");
    let (fit, _) = fit_noise(&cam, (&a, &b), 0);
    let f = pedrisk_scenes::sim::render::FITTED;
    assert_eq!(
        (fit.subpixel, fit.correlated_subpixel, fit.range_exponent, fit.floor_mm, fit.correlation_px, fit.dropout),
        (f.subpixel, f.correlated_subpixel, f.range_exponent, f.floor_mm, f.correlation_px, f.dropout),
        "`pedrisk depth-stats --fit` no longer gives the profile's FITTED terms"
    );
    // The default profile draws every pixel independently (subpixel 0.08,
    // no correlated term): its plane residual is its whole σ, more than
    // twice the real sensor's.
    let (_, r_default) = compare_profile(&reference, &DepthNoise::realsense(), (&a, &b), &cam.intrinsics, 0).worst();
    assert!(r_default > 1.0, "{r_default}");
}

#[test]
fn bad_depth_files_are_errors() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("x.png");
    std::fs::write(&p, b"not a png").unwrap();
    assert!(load_depth_png(&p).is_err());
    let j = dir.path().join("c.json");
    std::fs::write(
        &j,
        r#"{"depth": {"width": 640, "height": 480, "fx": 0, "fy": 1, "cx": 1, "cy": 1, "stereo_baseline_mm": 50}}"#,
    )
    .unwrap();
    assert!(load_camera_info(&j).unwrap_err().0.contains("positive"));
    let out = common::pedrisk(&["depth-stats", p.to_str().unwrap(), "--camera-info", j.to_str().unwrap()]);
    assert_eq!(out.status.code(), Some(2));
}

#[test]
fn real_frames_deproject_and_give_a_plausible_ground_or_none() {
    use pedrisk_systems::perception::fusion::{VoxelGrid, deproject_into, voxel_downsample};
    use pedrisk_systems::perception::ground::{GroundParams, GroundScratch, fit_ground};
    let Some(data) = common::shared_data() else { return };
    let dir = data.join("realsense");
    let cam = load_camera_info(&dir.join("camera_info.json")).unwrap();
    let k = cam.intrinsics;
    // The recording has no extrinsics: take the camera as level, in the
    // body convention (x forward, z up), at the origin.
    let model = k.millimetre_camera(glam::Affine3A {
        matrix3: pedrisk_scenes::sim::rig::body_from_optical(),
        translation: glam::Vec3A::ZERO,
    });
    for name in ["depth_0.png", "depth_1.png"] {
        let img = load_depth_png(&dir.join(name)).unwrap();
        let mut pts = Vec::new();
        let n = deproject_into(&model, &img.mm, 1, (0.2, 10.0), &mut pts);
        assert!(n > 250_000, "{name}: {n} points");
        // Depth 0.34–3.18 m: every point is within that range of the camera.
        assert!(pts.iter().all(|p| p.length() > 0.3 && p.length() < 4.0));
        voxel_downsample(&mut pts, 0.05, &mut VoxelGrid::default());
        match fit_ground(&pts, glam::Vec3::Z, None, &GroundParams::default(), 1, &mut GroundScratch::default()) {
            // A floor (or a table top) below the camera, normal near up.
            Some(plane) => {
                eprintln!("{name}: plane normal {} at {:.2} m below", plane.normal, plane.d);
                assert!(plane.normal.z > 0.96 && plane.d > 0.1 && plane.d < 2.5, "{plane:?}");
            }
            None => eprintln!("{name}: no ground in view"),
        }
    }
}
