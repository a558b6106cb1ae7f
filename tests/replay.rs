//! Recorded data: `pedrisk simulate` → MCAP → `pedrisk replay` against the
//! direct run, and damaged recordings.
#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    reason = "tests, benches and examples fail loudly on a broken invariant"
)]

mod common;

use common::pedrisk;

#[test]
fn replay_of_a_simulated_bag_equals_the_direct_run_bit_for_bit() {
    let dir = tempfile::tempdir().unwrap();
    let d = |p: &str| dir.path().join(p).to_str().unwrap().to_string();
    let o = pedrisk(&["simulate", "side_left", "--out", &d("bags/side_left")]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let o = pedrisk(&["evaluate", "--experiment", "3", "--scene", "side_left", "--out", &d("direct")]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let o = pedrisk(&["replay", &d("bags/side_left"), "--out", &d("replay")]);
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "{text}\n{}", String::from_utf8_lossy(&o.stderr));
    assert!(text.contains("side_left") && text.contains("Hyst+JPDAF"), "{text}");
    for f in ["warnings.csv", "states.csv", "truth.csv", "jpdaf/warnings.csv", "jpdaf/states.csv"] {
        let a = std::fs::read(dir.path().join("direct/side_left").join(f)).unwrap();
        let b = std::fs::read(dir.path().join("replay/side_left").join(f)).unwrap();
        assert!(a == b, "{f} differs between the direct run and the replay");
    }
}

#[test]
fn damaged_recordings_fail_alone_and_clearly() {
    let dir = tempfile::tempdir().unwrap();
    let bag = dir.path().join("bag");
    let o = pedrisk(&["simulate", "pole_in_path", "--out", bag.to_str().unwrap(), "--no-masks"]);
    assert!(o.status.success());
    let file = std::fs::read_dir(&bag)
        .unwrap()
        .filter_map(|e| e.ok())
        .find(|e| e.path().extension().is_some_and(|x| x == "mcap"))
        .unwrap()
        .path();
    let bytes = std::fs::read(&file).unwrap();
    let truncated = dir.path().join("truncated.mcap");
    std::fs::write(&truncated, &bytes[..bytes.len() * 2 / 3]).unwrap();
    let empty = dir.path().join("empty.mcap");
    std::fs::write(&empty, b"").unwrap();
    let missing = dir.path().join("missing");
    let o = pedrisk(&[
        "replay",
        bag.to_str().unwrap(),
        truncated.to_str().unwrap(),
        empty.to_str().unwrap(),
        missing.to_str().unwrap(),
    ]);
    let (out, err) = (String::from_utf8_lossy(&o.stdout), String::from_utf8_lossy(&o.stderr));
    assert_eq!(o.status.code(), Some(2), "{out}\n{err}");
    assert!(!err.contains("panicked") && !out.contains("panicked"), "{err}");
    assert!(out.contains("3 of 4 recordings failed"), "{out}");
    for name in ["truncated.mcap", "empty.mcap", "missing"] {
        assert!(out.lines().any(|l| l.contains(name) && l.contains("FAILED")), "{name}: {out}");
    }
    assert!(out.lines().any(|l| l.starts_with("bag ") || l.starts_with("pole_in_path")), "the good one ran: {out}");
    // One pass: no stabilised run, no jpdaf files.
    let runs = dir.path().join("runs");
    let o = pedrisk(&["replay", bag.to_str().unwrap(), "--single-pass", "--out", runs.to_str().unwrap()]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(runs.join("bag/warnings.csv").is_file() && !runs.join("bag/jpdaf").exists());
    // Camera poses are the /tf_static chain from the base frame: asked for
    // a base frame the recording does not have, the replay says which chain
    // ends where instead of running with wrong (or no) poses.
    let o = pedrisk(&["replay", bag.to_str().unwrap(), "--single-pass", "--base-frame", "vest_mount"]);
    let out = String::from_utf8_lossy(&o.stdout);
    assert_eq!(o.status.code(), Some(2), "{out}");
    assert!(
        out.contains("no transform from vest_mount to left_depth_optical_frame") && out.contains("ends at base_link"),
        "{out}"
    );
}

/// A recording written by an independent writer (the Python `rosbags`
/// package, rosbag2 version 9 MCAP): every message decodes and the box in
/// it is tracked. Skips with a notice when `rosbags` is not installed,
/// except under CI, where scripts/setup.sh installs it.
/// Whether the Python package rosbags is there (always under CI).
fn have_rosbags() -> bool {
    let has = std::process::Command::new("python3").args(["-c", "import rosbags"]).output();
    if !has.is_ok_and(|o| o.status.success()) {
        assert!(std::env::var("CI").is_err(), "CI must have the Python package rosbags (scripts/setup.sh)");
        eprintln!("skipped: the Python package rosbags is not installed");
        return false;
    }
    true
}

/// Writes a rosbags recording of `frames` frames into `out` with the script's `extra` options.
fn rosbags_recording(out: &std::path::Path, frames: u32, extra: &[&str]) {
    let script = concat!(env!("CARGO_MANIFEST_DIR"), "/scripts/make_rosbags_recording.py");
    let o = std::process::Command::new("python3")
        .args([script, out.to_str().unwrap(), "--frames", &frames.to_string()])
        .args(extra)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
}

#[test]
fn a_recording_written_by_rosbags_replays() {
    if !have_rosbags() {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let rec = dir.path().join("rec");
    rosbags_recording(&rec, 45, &[]);
    let out = dir.path().join("out");
    let o = pedrisk(&["replay", rec.to_str().unwrap(), "--out", out.to_str().unwrap()]);
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "{text}\n{}", String::from_utf8_lossy(&o.stderr));
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("rec/report.json")).unwrap()).unwrap();
    assert_eq!(report["frames"], 45, "{report}");
    assert_eq!(report["replay"]["undecodable"], 0, "every message decoded");
    assert_eq!(report["replay"]["out_of_order"], 0);
    assert_eq!(report["replay"]["frames_missing_a_camera"], 0);
    // No ground truth in it, but the box comes within 0.5 m: the summary counts its warning.
    assert!(report["warning_onsets"].as_u64().unwrap() >= 1, "{report}");
    assert!(report["warned_track_frames"].as_u64().unwrap() >= 5, "{report}");
    // The box ahead (its front face 2 m → 0.5 m away, 0.6 m wide) is a track.
    let (_, states) = common::read_csv(&out.join("rec/states.csv"));
    let near_box = states.iter().filter(|r| {
        let (x, y): (f64, f64) = (r[2].parse().unwrap(), r[3].parse().unwrap());
        (0.4..2.3).contains(&x) && y.abs() < 0.4
    });
    assert!(near_box.count() >= 20, "the box was tracked: {} state rows", states.len());
}

/// A camera's topic missing runs degraded on the others and says so; a
/// depth topic with the wrong schema fails that file alone, naming the
/// topic and both schemas; out-of-order images are dropped and counted.
#[test]
fn missing_camera_wrong_schema_and_out_of_order_stamps() {
    if !have_rosbags() {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let p = |n: &str| dir.path().join(n);
    rosbags_recording(&p("no_right"), 30, &["--drop-camera", "right"]);
    rosbags_recording(&p("compressed"), 30, &["--wrong-schema", "center"]);
    rosbags_recording(&p("swapped"), 30, &["--swap-frames"]);
    let out = p("out");
    let args = ["replay", "--single-pass", "--out", out.to_str().unwrap()];
    let bags = [p("no_right"), p("compressed"), p("swapped")];
    let bags: Vec<&str> = bags.iter().map(|b| b.to_str().unwrap()).collect();
    let o = pedrisk(&[&args[..], &bags[..]].concat());
    let (text, err) = (String::from_utf8_lossy(&o.stdout), String::from_utf8_lossy(&o.stderr));
    assert_eq!(o.status.code(), Some(2), "{text}\n{err}");
    assert!(!err.contains("panicked"), "{err}");
    assert!(text.contains("1 of 3 recordings failed"), "{text}");
    assert!(
        text.lines().any(|l| l.contains("compressed")
            && l.contains("FAILED")
            && l.contains("/camera/center/depth/image_rect_raw")
            && l.contains("sensor_msgs/msg/CameraInfo")
            && l.contains("expected sensor_msgs/msg/Image")),
        "{text}"
    );
    assert!(text.contains("no depth topic for camera(s) right"), "{text}");
    let report = |n: &str| -> serde_json::Value {
        serde_json::from_str(&std::fs::read_to_string(out.join(n).join("report.json")).unwrap()).unwrap()
    };
    let r = report("no_right");
    assert_eq!(r["frames"], 30);
    assert_eq!(r["replay"]["missing_cameras"], serde_json::json!(["right"]));
    assert_eq!(r["replay"]["frames_missing_a_camera"], 30);
    // The box ahead is in the centre camera's view: still tracked.
    let (_, states) = common::read_csv(&out.join("no_right/states.csv"));
    assert!(states.len() >= 10, "{} state rows", states.len());
    let r = report("swapped");
    // Frames 5, 15 and 25 came after their successors: their 3 images each are dropped.
    assert_eq!(r["replay"]["out_of_order"], 9, "{r}");
    assert_eq!(r["frames"], 27);
    assert!(text.contains("9 depth image(s) older than the frame being read were dropped"), "{text}");
}

/// `pedrisk inspect` lists what is in a recording and what a replay would
/// take from it: on the simulator's bag, on one written by rosbags, and on
/// one whose tf chain does not reach the base frame.
#[test]
fn inspect_lists_topics_the_tf_tree_and_what_a_replay_would_use() {
    let dir = tempfile::tempdir().unwrap();
    let bag = dir.path().join("side_left");
    let o = pedrisk(&["simulate", "side_left", "--out", bag.to_str().unwrap(), "--no-masks"]);
    assert!(o.status.success());
    let o = pedrisk(&["inspect", bag.to_str().unwrap()]);
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "{text}");
    for want in [
        "base_link\n    center_depth_optical_frame",
        "camera right\n    depth     /camera/right/depth/image_rect_raw: 166 images, 480 × 848 16UC1",
        "frame     right_depth_optical_frame: xyz (-0.068, -0.126, 1.300) m",
        "truth      /pedrisk/ground_truth: 166 frames",
    ] {
        assert!(text.contains(want), "expected {want:?} in\n{text}");
    }
    let line = |topic: &str| text.lines().find(|l| l.trim_start().starts_with(topic)).unwrap_or_default().to_string();
    let cols = |l: String| l.split_whitespace().map(str::to_string).collect::<Vec<_>>();
    assert_eq!(cols(line("/camera/left/depth/image_rect_raw"))[1..4], ["sensor_msgs/msg/Image", "166", "15.0"]);
    assert_eq!(cols(line("/camera/center/imu"))[1..4], ["sensor_msgs/msg/Imu", "2214", "200.0"]);
    // Another base frame: the chain is named, nothing runs.
    let o = pedrisk(&["inspect", bag.to_str().unwrap(), "--base-frame", "vest_mount"]);
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success());
    assert!(text.contains("ERROR no transform from vest_mount to left_depth_optical_frame"), "{text}");
    // Not a recording.
    let o = pedrisk(&["inspect", dir.path().join("absent").to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2));
    if have_rosbags() {
        let rec = dir.path().join("rec");
        rosbags_recording(&rec, 10, &["--drop-camera", "right"]);
        let o = pedrisk(&["inspect", rec.to_str().unwrap()]);
        let text = String::from_utf8_lossy(&o.stdout);
        assert!(o.status.success(), "{text}");
        assert!(text.contains("/camera/right/depth/image_rect_raw: absent"), "{text}");
        assert!(text.contains("camera left\n    depth     /camera/left/depth/image_rect_raw: 10 images"), "{text}");
        assert!(!text.contains("ERROR"), "{text}");
    }
}

/// The positions of the box ahead in a run's states.csv, by frame.
fn box_track(states: &std::path::Path) -> std::collections::BTreeMap<String, Vec<(f64, f64)>> {
    let (_, rows) = common::read_csv(states);
    let mut by = std::collections::BTreeMap::new();
    for r in rows {
        let (x, y): (f64, f64) = (r[2].parse().unwrap(), r[3].parse().unwrap());
        if (0.3..2.4).contains(&x) && y.abs() < 0.5 {
            by.entry(r[0].to_string()).or_insert_with(Vec::new).push((x, y));
        }
    }
    by
}

/// A vest recorded the way realsense-ros 4.x records it (cameras found by
/// their topics' suffix in another namespace and under other names,
/// landscape 848 × 480 sensors mounted rolled 90°, tf chains in several
/// messages) replays with no config and puts the box where the flat layout
/// of the same world puts it; `--camera` picks cameras by hand.
#[test]
fn a_realsense_ros_layout_replays_with_no_config() {
    if !have_rosbags() {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let p = |n: &str| dir.path().join(n);
    rosbags_recording(&p("flat"), 45, &[]);
    rosbags_recording(&p("ros"), 45, &["--layout", "realsense-ros"]);
    rosbags_recording(&p("ros_png"), 45, &["--layout", "realsense-ros", "--compressed-depth"]);
    rosbags_recording(&p("ros1.bag"), 45, &["--layout", "realsense-ros", "--ros1"]);
    let out = p("out");
    let o = pedrisk(&[
        "replay",
        p("flat").to_str().unwrap(),
        p("ros").to_str().unwrap(),
        p("ros_png").to_str().unwrap(),
        p("ros1.bag").to_str().unwrap(),
        "--single-pass",
        "--out",
        out.to_str().unwrap(),
    ]);
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "{text}\n{}", String::from_utf8_lossy(&o.stderr));
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("ros/report.json")).unwrap()).unwrap();
    assert_eq!(report["frames"], 45);
    assert_eq!(report["replay"]["frames_missing_a_camera"], 0, "{report}");
    let (flat, ros) = (box_track(&out.join("flat/states.csv")), box_track(&out.join("ros/states.csv")));
    let mut compared = 0;
    for (t, a) in &flat {
        let Some(b) = ros.get(t) else { continue };
        let d = a.iter().flat_map(|p| b.iter().map(move |q| ((p.0 - q.0).powi(2) + (p.1 - q.1).powi(2)).sqrt()));
        let d = d.fold(f64::INFINITY, f64::min);
        assert!(d < 0.10, "t = {t}: the box is {d} m from where the flat layout puts it");
        compared += 1;
    }
    assert!(compared >= 30, "the box was tracked in both ({compared} frames)");
    // compressedDepth (PNG by Pillow) decodes to the same depth: the same states.
    let states = |n: &str| std::fs::read(out.join(n).join("states.csv")).unwrap();
    assert!(states("ros") == states("ros_png"), "compressedDepth gives other states than raw depth");
    // The same recording as a ROS 1 bag (rosbags' ROS 1 writer): the same states.
    assert!(states("ros") == states("ros1"), "the ROS 1 bag gives other states than the ROS 2 one");
    let o = pedrisk(&["inspect", p("ros1.bag").to_str().unwrap()]);
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "{text}");
    assert!(
        text.contains("sensor_msgs/msg/Image (ros1)") && text.contains("cameras: discovered by topic name"),
        "{text}"
    );
    // A ROS 1 bag cut short: an error naming it, never a panic.
    let bytes = std::fs::read(p("ros1.bag")).unwrap();
    for cut in [13, 4096, bytes.len() / 2] {
        std::fs::write(p("cut.bag"), &bytes[..cut]).unwrap();
        let o = pedrisk(&["replay", p("cut.bag").to_str().unwrap(), "--single-pass"]);
        let (out, err) = (String::from_utf8_lossy(&o.stdout), String::from_utf8_lossy(&o.stderr));
        assert!(!err.contains("panicked") && !out.contains("panicked"), "{cut}: {err}");
        if cut < bytes.len() / 2 {
            assert_eq!(o.status.code(), Some(2), "{cut}: {out}");
            assert!(out.contains("cut.bag"), "{cut}: {out}");
        }
    }
    let o = pedrisk(&["inspect", p("ros_png").to_str().unwrap()]);
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(
        text.contains("depth     /vest/left_cam/depth/image_rect_raw/compressedDepth: 45 images, 848 × 480 16UC1"),
        "{text}"
    );
    assert!(text.contains("info      /vest/left_cam/depth/camera_info: 848 × 480"), "{text}");
    let o = pedrisk(&["inspect", p("ros").to_str().unwrap()]);
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(text.contains("cameras: discovered by topic name"), "{text}");
    assert!(text.contains("camera left_cam\n    depth     /vest/left_cam/depth/image_rect_raw: 45 images, 848 × 480"));
    assert!(
        text.contains(
            "imu        /vest/center_cam/gyro/sample + /vest/center_cam/accel/sample (united by interpolation)"
        ),
        "{text}"
    );
    // Gyro and accel apart, united: one sample per gyro reading once images flow (13 per frame).
    assert!(report["replay"]["imu_samples"].as_u64().unwrap() >= 44 * 13, "{report}");
    // By hand: one camera only, named as the user likes.
    let o = pedrisk(&[
        "replay",
        p("ros").to_str().unwrap(),
        "--single-pass",
        "--camera",
        "front=/vest/center_cam/depth/image_rect_raw",
    ]);
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "{text}\n{}", String::from_utf8_lossy(&o.stderr));
    assert!(text.contains("ros ") && text.contains(" 45 "), "{text}");
    for bad in ["front", "front=vest/x", "=/vest/x"] {
        let o = pedrisk(&["replay", p("ros").to_str().unwrap(), "--camera", bad]);
        assert_eq!(o.status.code(), Some(2), "--camera {bad}");
    }
    // A topic that is not there: that camera is missing, and with none left the file fails.
    let o = pedrisk(&["replay", p("ros").to_str().unwrap(), "--camera", "x=/nothing/depth/image_rect_raw"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stdout).contains("no depth images on any of /nothing/depth/image_rect_raw"));
    // The same camera from `[replay]` in a config: the same run as --camera.
    let cfg = p("replay.toml");
    std::fs::write(&cfg, "[replay]\ncameras = [\"front=/vest/center_cam/depth/image_rect_raw\"]\n").unwrap();
    let by_config =
        pedrisk(&["replay", p("ros").to_str().unwrap(), "--single-pass", "--config", cfg.to_str().unwrap()]);
    // Everything but the wall time and the speed it gives.
    let untimed = |s: &str| -> Vec<String> {
        s.lines()
            .map(|l| {
                l.split_whitespace()
                    .enumerate()
                    .filter(|(i, _)| *i != 3 && *i != 4)
                    .map(|(_, w)| w.to_string())
                    .collect()
            })
            .collect()
    };
    assert_eq!(untimed(&String::from_utf8_lossy(&by_config.stdout)), untimed(&text), "[replay] cameras = --camera");
    let shown = pedrisk(&["inspect", p("ros").to_str().unwrap(), "--config", cfg.to_str().unwrap()]);
    assert!(String::from_utf8_lossy(&shown.stdout).contains("front"), "inspect shows the config's camera");
    // `[replay] base_frame` is the ego frame; one the tf tree lacks is named.
    std::fs::write(&cfg, "[replay]\nbase_frame = \"vest_root\"\n").unwrap();
    let o = pedrisk(&["replay", p("ros").to_str().unwrap(), "--single-pass", "--config", cfg.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stdout).contains("vest_root"), "{}", String::from_utf8_lossy(&o.stdout));
    // A bad entry is refused with the config's line, before any work.
    std::fs::write(&cfg, "[replay]\n\ncameras = [\"front\"]\n").unwrap();
    let o = pedrisk(&["replay", p("ros").to_str().unwrap(), "--config", cfg.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("replay.toml:3:") && err.contains("NAME=/depth/topic"), "{err}");
}
