//! Bad input gets a clear error naming the file and line, exit code 2, and
//! no panic.
#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    reason = "tests, benches and examples fail loudly on a broken invariant"
)]

mod common;

use common::pedrisk;

fn expect_input_error(args: &[&str], needle: &str) {
    let out = pedrisk(args);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "args {args:?}: stderr {err}");
    assert!(err.contains(needle), "args {args:?}: expected `{needle}` in {err}");
    assert!(!err.contains("panicked"), "{err}");
}

#[test]
fn malformed_scene_file() {
    let dir = tempfile::tempdir().unwrap();
    let f = dir.path().join("broken.toml");
    std::fs::write(
        &f,
        "name = \"b\"\nintent = \"x\"\nduration_s = 5\n[user]\nstart = [0, 0]\npath = [{ to = [5, 0], speed = 0 }]\n",
    )
    .unwrap();
    expect_input_error(&["evaluate", "--scene-file", f.to_str().unwrap()], "broken.toml:6:");
    std::fs::write(&f, "name = \"b\"\nintent = \"x\"\nduration_s = 5\n[user\n").unwrap();
    expect_input_error(&["evaluate", "--scene-file", f.to_str().unwrap()], "broken.toml:4:");
    expect_input_error(&["evaluate", "--scene", "no_such_scene"], "no_such_scene");
}

#[test]
fn nan_and_malformed_trajectory_csv() {
    let dir = tempfile::tempdir().unwrap();
    let f = dir.path().join("walk.csv");
    std::fs::write(&f, "t_s,id,x_m,y_m\n0,1,0,0\n0.4,1,0.5,0\n0.8,1,nan,0\n").unwrap();
    expect_input_error(&["evaluate", "--trajectories", f.to_str().unwrap()], "walk.csv:4:");
    std::fs::write(&f, "t_s,id,x_m,y_m\n0,1,0,0\n0.4,1,0.5\n").unwrap();
    expect_input_error(&["evaluate", "--trajectories", f.to_str().unwrap()], "walk.csv:3:");
    std::fs::write(&f, "time,id,x,y\n").unwrap();
    expect_input_error(&["evaluate", "--trajectories", f.to_str().unwrap()], "walk.csv:1:");
    expect_input_error(&["evaluate", "--trajectories", "/no/such/file.csv"], "no such file");
}

#[test]
fn unknown_config_key_and_absurd_values() {
    let dir = tempfile::tempdir().unwrap();
    let f = dir.path().join("pedrisk.toml");
    std::fs::write(&f, "[risk]\nthreshold = 0.05\nescape_rate = 2\n").unwrap();
    expect_input_error(&["evaluate", "--config", f.to_str().unwrap()], "pedrisk.toml:3:");
    std::fs::write(&f, "[ttc]\n\ntime_threshold_s = -1\n").unwrap();
    expect_input_error(&["evaluate", "--config", f.to_str().unwrap()], "pedrisk.toml:3:");
    std::fs::write(&f, "[risk]\ninterval_s = 1e-9\n").unwrap();
    expect_input_error(&["config", "--check", f.to_str().unwrap()], "pedrisk.toml:2:");
    expect_input_error(&["evaluate", "--noise-sigma", "nan"], "--noise-sigma");
    expect_input_error(&["evaluate", "--id-swap", "1.5"], "--id-swap");
    expect_input_error(&["evaluate", "--experiment", "6"], "--experiment must be 1 to 5");
    expect_input_error(&["evaluate", "--experiment", "3", "--trajectories", f.to_str().unwrap()], "experiments 2–5");
    std::fs::write(&f, "[perception]\npixel_stride = 0\n").unwrap();
    expect_input_error(&["evaluate", "--config", f.to_str().unwrap()], "pedrisk.toml:2:");
}

#[test]
fn unwritable_output_is_a_runtime_error() {
    let dir = tempfile::tempdir().unwrap();
    let blocker = dir.path().join("file");
    std::fs::write(&blocker, "not a directory").unwrap();
    let out = pedrisk(&["evaluate", "--scene", "head_on", "--out", blocker.join("sub").to_str().unwrap()]);
    assert_eq!(out.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&out.stderr).contains("writing output"));
}

#[test]
fn track_reads_detections_and_rejects_bad_files() {
    let dir = tempfile::tempdir().unwrap();
    let f = dir.path().join("det.csv");
    let out = dir.path().join("tracks.csv");
    let (fs, os) = (f.to_str().unwrap(), out.to_str().unwrap());
    // One walker at 1 m/s, 15 Hz.
    let rows: String = (0..30).map(|i| format!("{},{},0.5\n", i as f64 / 15.0, 3.0 + i as f64 / 15.0)).collect();
    std::fs::write(&f, format!("t_s,x_m,y_m\n{rows}")).unwrap();
    for tracker in ["particle", "kalman"] {
        let o = pedrisk(&["track", fs, "--out", os, "--tracker", tracker]);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let (h, r) = common::read_csv(&out);
        assert_eq!(h, ["t_s", "id", "px_m", "py_m", "vx_mps", "vy_mps"]);
        let last = r.last().unwrap();
        assert_eq!(&last[1], "1", "{tracker}: one id all along");
        let vx: f64 = last[4].parse().unwrap();
        assert!((vx - 1.0).abs() < 0.2, "{tracker}: vx {vx}");
    }
    std::fs::write(&f, "t,x,y\n0,1,2\n").unwrap();
    expect_input_error(&["track", fs, "--out", os], "det.csv:1:");
    std::fs::write(&f, "t_s,x_m,y_m\n0.1,1,2\n0.0,1,2\n").unwrap();
    expect_input_error(&["track", fs, "--out", os], "det.csv:3: time goes backwards");
    std::fs::write(&f, "t_s,x_m,y_m\n0.1,1,NaN\n").unwrap();
    expect_input_error(&["track", fs, "--out", os], "det.csv:2:");
    std::fs::write(&f, "t_s,x_m,y_m\n0.1,1\n").unwrap();
    expect_input_error(&["track", fs, "--out", os], "det.csv:2:");
}

#[test]
fn predict_and_generated_scenes_refuse_what_they_cannot_use() {
    let dir = tempfile::tempdir().unwrap();
    // One short walk: no window of 20 positions, so no scene to leave out.
    let f = dir.path().join("walk.csv");
    std::fs::write(&f, "t_s,id,x_m,y_m\n0,1,0,0\n0.4,1,0.5,0\n0.8,1,1.0,0\n").unwrap();
    expect_input_error(&["predict", "--trajectories", f.to_str().unwrap()], "at least two scenes");
    expect_input_error(&["predict", "--trajectories", "/no/such/dir"], "no such");
    expect_input_error(&["predict", "--neighbours"], "--neighbours chooses the model --save-model writes");
    // An empty directory of scene files, and a corpus without its splits.
    let empty = dir.path().join("empty");
    std::fs::create_dir(&empty).unwrap();
    expect_input_error(&["evaluate", "--scene-file", empty.to_str().unwrap()], "no .toml scene files");
    let out = dir.path().join("t.toml");
    expect_input_error(
        &["optimize", "--method", "risk", "--corpus", empty.to_str().unwrap(), "--out", out.to_str().unwrap()],
        "train",
    );
    expect_input_error(
        &["scenes", "--generate", "1000000", "--out", dir.path().join("g").to_str().unwrap()],
        "--generate must be 1 to",
    );
}

/// A check the user asked for that fails is its own exit code (4), not an
/// output error.
#[test]
fn a_failed_memory_check_exits_4() {
    let out = pedrisk(&["bench", "side_left", "--frames", "20", "--max-rss-mb", "1"]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(4), "{err}");
    assert!(err.contains("memory check failed") && !err.contains("writing output"), "{err}");
}
