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
    BINS, load_camera_info, load_depth_png, simulated_reference, summarize, temporal_sigma,
};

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

    // Per-pixel temporal noise: real and simulated agree within 30 % up to
    // 1.25 m; beyond, the real sensor is noisier (README: at most 2×).
    let real = temporal_sigma(&a, &b);
    let sim = temporal_sigma(&simulated_reference(&cam, 0, 0), &simulated_reference(&cam, 0, 1));
    for ((&(lo, hi), r), s) in BINS.iter().zip(&real).zip(&sim) {
        let (Some(r), Some(s)) = (r, s) else { continue };
        let ratio = r / s;
        if hi <= 1.25 {
            assert!((ratio - 1.0).abs() < 0.3, "{lo}–{hi} m: real {r} vs simulated {s}");
        } else {
            assert!((0.7..2.0).contains(&ratio), "{lo}–{hi} m: real {r} vs simulated {s}");
        }
    }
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
    use pedrisk_systems::perception::ground::{GroundParams, fit_ground};
    let Some(data) = common::shared_data() else { return };
    let dir = data.join("realsense");
    let cam = load_camera_info(&dir.join("camera_info.json")).unwrap();
    let k = cam.intrinsics;
    // The recording has no extrinsics: take the camera as level, in the
    // body convention (x forward, z up), at the origin.
    let model = k.depth_camera(glam::Affine3A {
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
        match fit_ground(&pts, glam::Vec3::Z, None, &GroundParams::default(), 1) {
            // A floor (or a table top) below the camera, normal near up.
            Some(plane) => {
                eprintln!("{name}: plane normal {} at {:.2} m below", plane.normal, plane.d);
                assert!(plane.normal.z > 0.96 && plane.d > 0.1 && plane.d < 2.5, "{plane:?}");
            }
            None => eprintln!("{name}: no ground in view"),
        }
    }
}
