//! Hostile input: each case runs the release binary on input an adversarial
//! user would hand it and checks the exit code, that the message names the
//! file (and line where there is one), that nothing panics or aborts, that
//! the run ends within a time bound, and that outputs already there are not
//! touched by a failed run. The first tests reproduce the reliability
//! issue's numbered defects; the last ones are generated (truncations and
//! byte flips of every text format, seeded).
#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    reason = "tests, benches and examples fail loudly on a broken invariant"
)]

mod common;

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

/// What one run did.
struct Run {
    code: Option<i32>,
    stderr: String,
    took: Duration,
}

/// Runs pedrisk with `args`, stdout to `stdout` (null if None), killing it
/// after `limit`.
fn run_with(args: &[&str], stdout: Option<Stdio>, limit: Duration) -> Run {
    let t0 = Instant::now();
    let mut child = Command::new(env!("CARGO_BIN_EXE_pedrisk"))
        .args(args)
        .stdin(Stdio::null())
        .stdout(stdout.unwrap_or_else(Stdio::null))
        .stderr(Stdio::piped())
        .spawn()
        .expect("pedrisk starts");
    let mut stderr = child.stderr.take().expect("piped");
    let reader = std::thread::spawn(move || {
        let mut s = String::new();
        std::io::Read::read_to_string(&mut stderr, &mut s).ok();
        s
    });
    let code = loop {
        if let Some(status) = child.try_wait().expect("wait") {
            break status.code();
        }
        if t0.elapsed() > limit {
            child.kill().ok();
            child.wait().ok();
            panic!("{args:?} still running after {limit:?}");
        }
        std::thread::sleep(Duration::from_millis(5));
    };
    Run { code, stderr: reader.join().unwrap_or_default(), took: t0.elapsed() }
}

fn run(args: &[&str]) -> Run {
    run_with(args, None, Duration::from_secs(60))
}

/// No panic (101), no abort (134) or signal (None), no Rust backtrace.
fn assert_clean(args: &[&str], r: &Run) {
    assert!(
        matches!(r.code, Some(0..=3)),
        "{args:?}: exit {:?} (a panic, an abort or a signal), stderr: {}",
        r.code,
        r.stderr
    );
    assert!(!r.stderr.contains("panicked") && !r.stderr.contains("RUST_BACKTRACE"), "{args:?}: {}", r.stderr);
}

/// Exit 2 with `needle` in the message.
fn expect_input_error(args: &[&str], needle: &str) -> Run {
    let r = run(args);
    assert_clean(args, &r);
    assert_eq!(r.code, Some(2), "{args:?}: stderr {}", r.stderr);
    assert!(r.stderr.contains(needle), "{args:?}: expected `{needle}` in: {}", r.stderr);
    r
}

fn write(dir: &Path, name: &str, text: &[u8]) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

/// Every file below `dir`, sorted.
fn files_below(dir: &Path) -> Vec<PathBuf> {
    let mut out = Vec::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() { stack.push(p) } else { out.push(p) }
        }
    }
    out.sort();
    out
}

/// Every file below `dir` with its bytes, to show that a failed run left
/// them alone.
fn snapshot(dir: &Path) -> Vec<(PathBuf, Vec<u8>)> {
    files_below(dir)
        .into_iter()
        .map(|p| {
            let bytes = std::fs::read(&p).unwrap();
            (p, bytes)
        })
        .collect()
}

/// The temporaries (`pedrisk_output`'s `.pedrisk-tmp-*`) left below `dir`.
fn temporaries(dir: &Path) -> Vec<PathBuf> {
    files_below(dir)
        .into_iter()
        .filter(|p| p.file_name().unwrap().to_string_lossy().starts_with(pedrisk_output::TEMP_PREFIX))
        .collect()
}

/// `run.json` of a run directory.
fn manifest(dir: &Path) -> serde_json::Value {
    serde_json::from_slice(&std::fs::read(dir.join("run.json")).expect("run.json")).expect("run.json is JSON")
}

/// Sends SIGINT to a running child once `ready` holds (or after `max`).
fn interrupt_when(child: &std::process::Child, ready: impl Fn() -> bool, max: Duration) {
    let t0 = Instant::now();
    while !ready() && t0.elapsed() < max {
        std::thread::sleep(Duration::from_millis(20));
    }
    let ok = Command::new("kill").args(["-INT", &child.id().to_string()]).status().expect("kill runs");
    assert!(ok.success());
}

const WALK: &str = "t_s,id,x_m,y_m\n0,1,0,0\n0.4,1,0.5,0\n0.8,1,1,0\n1.2,1,1.5,0\n1.6,1,2,0\n2,1,2.5,0\n2.4,1,3,0\n\
2.8,1,3.5,0\n3.2,1,4,0\n3.6,1,4.5,0\n4,1,5,0\n0,2,8,0.2\n0.4,2,7.5,0.2\n0.8,2,7,0.2\n1.2,2,6.5,0.2\n1.6,2,6,0.2\n";

const SCENE: &str = "name = \"hostile\"\nintent = \"one walker coming head on\"\nduration_s = 4\n\
[user]\nstart = [0, 0]\npath = [{ to = [10, 0], speed = 1.2 }]\n\
[[objects]]\nid = 1\nkind = \"person\"\nstart = [8, 0.3]\npath = [{ to = [0, 0.3], speed = 1.4 }]\n";

// ---- 1. output collisions -------------------------------------------------

#[test]
fn d1_two_inputs_of_one_name_are_refused_and_outputs_are_untouched() {
    let dir = tempfile::tempdir().unwrap();
    let (a, b) = (dir.path().join("a"), dir.path().join("b"));
    std::fs::create_dir_all(&a).unwrap();
    std::fs::create_dir_all(&b).unwrap();
    let fa = write(&a, "walk.csv", WALK.as_bytes());
    let fb = write(&b, "walk.csv", WALK.replace("0.2\n", "0.4\n").as_bytes());
    let out = dir.path().join("out");
    std::fs::create_dir_all(&out).unwrap();
    write(&out, "table.json", b"{\"kept\": true}\n");
    let before = snapshot(&out);
    let r = expect_input_error(&["evaluate", "--trajectories", s(&fa), s(&fb), "--out", s(&out)], "would collide");
    assert!(r.stderr.contains(s(&fa)) && r.stderr.contains(s(&fb)), "names both inputs: {}", r.stderr);
    assert_eq!(snapshot(&out), before, "a failed run leaves the output directory as it was");
    let sa = write(&a, "scene.toml", SCENE.as_bytes());
    let sb = write(&b, "scene.toml", SCENE.replace("speed = 1.4", "speed = 1.1").as_bytes());
    let r = expect_input_error(&["evaluate", "--scene-file", s(&sa), "--scene-file", s(&sb)], "would collide");
    assert!(r.stderr.contains(s(&sa)) && r.stderr.contains(s(&sb)), "{}", r.stderr);
    expect_input_error(&["evaluate", "--scene", "crowd", "--scene", "crowd"], "would collide");
}

// ---- 2. stdout that cannot be written -------------------------------------

#[test]
fn d2_closed_or_full_stdout_is_handled_once() {
    let cases: &[&[&str]] =
        &[&["scenes"], &["config", "--print-defaults"], &["evaluate", "--experiment", "1", "--scene", "side_left"]];
    for args in cases {
        // A full disk: exit 1 with a message.
        let full = std::fs::OpenOptions::new().write(true).open("/dev/full").unwrap();
        let r = run_with(args, Some(Stdio::from(full)), Duration::from_secs(60));
        assert_clean(args, &r);
        assert_eq!(r.code, Some(1), "{args:?} into /dev/full: {}", r.stderr);
        assert!(r.stderr.contains("stdout"), "{}", r.stderr);
        // A reader that has gone: quietly, with SIGPIPE's conventional 141.
        let (reader, writer) = std::io::pipe().unwrap();
        drop(reader);
        let r = run_with(args, Some(Stdio::from(writer)), Duration::from_secs(60));
        assert_eq!(r.code, Some(141), "{args:?} into a closed pipe: {}", r.stderr);
        assert!(r.stderr.is_empty(), "quietly: {}", r.stderr);
    }
}

// ---- 3. a few lines that span a billion seconds ---------------------------

#[test]
fn d3_trajectory_spans_and_gaps_are_bounded() {
    let dir = tempfile::tempdir().unwrap();
    let f = write(dir.path(), "span.csv", b"t_s,id,x_m,y_m\n0,1,0,0\n1e9,1,1,0\n0,2,5,0\n1e9,2,6,0\n");
    let r = expect_input_error(&["evaluate", "--trajectories", s(&f)], "span.csv:1:");
    assert!(r.took < Duration::from_secs(10), "{:?}", r.took);
    let r = expect_input_error(
        &["simulate", "--trajectories", s(&f), "--wearer", "1", "--out", s(&dir.path().join("sim"))],
        "span.csv",
    );
    assert!(r.took < Duration::from_secs(10), "{:?}", r.took);
    // A long gap inside a well-sampled walk splits it; the run stays small.
    let mut text = WALK.to_string();
    text.push_str("100000,1,6,0\n100000.4,1,6.5,0\n");
    let f = write(dir.path(), "gap.csv", text.as_bytes());
    let r = run(&["evaluate", "--trajectories", s(&f)]);
    assert_clean(&["gap"], &r);
    assert_eq!(r.code, Some(0), "{}", r.stderr);
    assert!(r.took < Duration::from_secs(10), "{:?}", r.took);
    let f = write(dir.path(), "late.csv", b"t_s,id,x_m,y_m\n0,1,0,0\n1e12,1,1,0\n");
    expect_input_error(&["evaluate", "--trajectories", s(&f)], "late.csv:3:");
    // The gap limit is configurable: a walk sampled every 8 s is no
    // trajectory at the default 5 s, and is one with --max-gap-s 10.
    let mut slow = String::from("t_s,id,x_m,y_m\n");
    for k in 0..8 {
        slow.push_str(&format!("{},1,{},0\n{},2,{},0.3\n", k * 8, k * 6, k * 8, 40 - k * 5));
    }
    let f = write(dir.path(), "slow.csv", slow.as_bytes());
    expect_input_error(&["evaluate", "--trajectories", s(&f)], "gap limit");
    let r = run(&["evaluate", "--trajectories", s(&f), "--max-gap-s", "10"]);
    assert_eq!(r.code, Some(0), "{}", r.stderr);
    for bad in ["0", "nan", "-1", "1e9"] {
        let arg = format!("--max-gap-s={bad}");
        expect_input_error(&["evaluate", "--trajectories", s(&f), &arg], "--max-gap-s");
    }
}

// ---- 5. unbounded reads ---------------------------------------------------

#[test]
fn d5_devices_fifos_and_huge_files_are_refused_before_reading() {
    for args in [
        vec!["config", "--check", "/dev/zero"],
        vec!["evaluate", "--config", "/dev/zero"],
        vec!["evaluate", "--scene-file", "/dev/zero"],
        vec!["evaluate", "--trajectories", "/dev/zero"],
    ] {
        let r = expect_input_error(&args, "/dev/zero: is not a regular file");
        assert!(r.took < Duration::from_secs(5), "{args:?}: {:?}", r.took);
    }
    let dir = tempfile::tempdir().unwrap();
    let big = dir.path().join("big.toml");
    std::fs::File::create(&big).unwrap().set_len(64 << 20).unwrap();
    expect_input_error(&["config", "--check", s(&big)], "limit for a config file");
    expect_input_error(&["evaluate", "--scene-file", s(&big)], "limit for a scene file");
    let fifo = dir.path().join("fifo.csv");
    let ok = Command::new("mkfifo").arg(&fifo).status().is_ok_and(|s| s.success());
    if ok {
        expect_input_error(&["evaluate", "--trajectories", s(&fifo)], "not a regular file");
        expect_input_error(&["track", s(&fifo), "--out", s(&dir.path().join("t.csv"))], "not a regular file");
    }
}

// ---- 6. numbers that overflow ---------------------------------------------

#[test]
fn d6_huge_numbers_are_refused_where_they_enter() {
    let dir = tempfile::tempdir().unwrap();
    let f = write(dir.path(), "huge.csv", b"t_s,id,x_m,y_m\n0,1,0,0\n0.4,1,0,1e308\n");
    expect_input_error(&["evaluate", "--trajectories", s(&f)], "huge.csv:3:");
    let sc = write(dir.path(), "far.toml", SCENE.replace("start = [8, 0.3]", "start = [1e308, 4]").as_bytes());
    expect_input_error(&["evaluate", "--scene-file", s(&sc)], "far.toml:");
    let d = write(dir.path(), "dets.csv", b"t_s,x_m,y_m\n0,1,1\n0.1,1e308,1\n");
    let out = dir.path().join("tracks.csv");
    expect_input_error(&["track", s(&d), "--out", s(&out)], "dets.csv:3:");
    assert!(!out.exists(), "no output for refused input");
}

// ---- 10. sizes the stages cannot afford -----------------------------------

#[test]
fn d10_scenes_and_detection_frames_have_a_size_cap() {
    let dir = tempfile::tempdir().unwrap();
    let mut big = SCENE.to_string();
    for id in 2..=pedrisk_scenes::scene::MAX_SCENE_ITEMS as u32 + 1 {
        big.push_str(&format!(
            "[[objects]]\nid = {id}\nkind = \"person\"\nstart = [8, {}]\npath = [{{ to = [0, 0.3], speed = 1.4 }}]\n",
            id as f64 * 0.01
        ));
    }
    let sc = write(dir.path(), "crowd.toml", big.as_bytes());
    expect_input_error(&["evaluate", "--scene-file", s(&sc)], "a scene holds at most 500");
    let mut dets = String::from("t_s,x_m,y_m\n");
    for k in 0..=pedrisk::commands::track::MAX_DETECTIONS_PER_FRAME {
        dets.push_str(&format!("0,{},1\n", 2.0 + k as f64 * 0.01));
    }
    let d = write(dir.path(), "dets.csv", dets.as_bytes());
    let out = dir.path().join("tracks.csv");
    expect_input_error(&["track", s(&d), "--out", s(&out)], "more than 100 detections in one frame");
    assert!(!out.exists(), "no output for refused input");
}

#[test]
fn d10_the_particle_tracker_on_crowded_frames_is_bounded() {
    use rand::{Rng, SeedableRng};
    // 150 frames of 100 detections spread over 60 m × 60 m: far detections
    // have wide gates, so every frame is one JPDA cluster of many tracks.
    // The m-best search used to take about 0.23 s a frame here (35 s in
    // all) and grew without bound with the cluster; now the frame's work
    // budget degrades the cluster to fewer events.
    let dir = tempfile::tempdir().unwrap();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(2);
    let mut text = String::from("t_s,x_m,y_m\n");
    for k in 0..150 {
        for _ in 0..100 {
            let (x, y): (f64, f64) = (rng.random_range(-30.0..30.0), rng.random_range(-30.0..30.0));
            text.push_str(&format!("{:.4},{x:.3},{y:.3}\n", k as f64 / 15.0));
        }
    }
    let d = write(dir.path(), "spread.csv", text.as_bytes());
    let out = dir.path().join("tracks.csv");
    let t0 = Instant::now();
    let o = common::pedrisk(&["track", s(&d), "--out", s(&out), "--tracker", "particle"]);
    let took = t0.elapsed();
    assert_eq!(o.status.code(), Some(0), "{}", String::from_utf8_lossy(&o.stderr));
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(stdout.contains("degraded:"), "the degraded mode is reported: {stdout}");
    assert!(took < Duration::from_secs(20), "150 crowded frames took {took:?}");
}

// ---- 7. empty work --------------------------------------------------------

#[test]
fn d7_no_work_is_an_error_not_a_perfect_score() {
    let dir = tempfile::tempdir().unwrap();
    let one = write(dir.path(), "one.csv", b"t_s,id,x_m,y_m\n0,1,0,0\n");
    expect_input_error(&["evaluate", "--trajectories", s(&one)], "no wearer");
    let empty = dir.path().join("empty");
    std::fs::create_dir_all(&empty).unwrap();
    expect_input_error(&["evaluate", "--trajectories", s(&empty)], "no trajectory files");
    // A new --out directory is made, table and all.
    let walk = write(dir.path(), "walk.csv", WALK.as_bytes());
    let out = dir.path().join("new/deeper");
    let r = run(&["evaluate", "--trajectories", s(&walk), "--out", s(&out)]);
    assert_eq!(r.code, Some(0), "{}", r.stderr);
    assert!(out.join("table.json").is_file());
}

#[test]
fn d1_two_recordings_of_one_name_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    let (a, b) = (dir.path().join("a/bag"), dir.path().join("b/bag"));
    std::fs::create_dir_all(&a).unwrap();
    std::fs::create_dir_all(&b).unwrap();
    let out = dir.path().join("out");
    let r = expect_input_error(&["replay", s(&a), s(&b), "--out", s(&out)], "would collide");
    assert!(r.stderr.contains(s(&a)) && r.stderr.contains(s(&b)), "{}", r.stderr);
    assert!(!out.exists(), "nothing written");
}

// ---- 4. what is at the output path -----------------------------------------

#[test]
fn d4_cues_replace_only_regular_files() {
    let dir = tempfile::tempdir().unwrap();
    let target = write(dir.path(), "precious.txt", b"keep me\n");
    let link = dir.path().join("link.wav");
    std::os::unix::fs::symlink(&target, &link).unwrap();
    for path in [s(&link), "/dev/null"] {
        let r = run(&["cues", "side_left", "--wav", path]);
        assert_clean(&["cues"], &r);
        assert_eq!(r.code, Some(1), "{path}: {}", r.stderr);
        assert!(r.stderr.contains("not a regular file"), "{}", r.stderr);
    }
    assert!(std::fs::symlink_metadata(&link).unwrap().file_type().is_symlink(), "the link is still a link");
    assert_eq!(std::fs::read(&target).unwrap(), b"keep me\n");
    assert!(temporaries(dir.path()).is_empty(), "no temporary left behind");
    let ok = dir.path().join("cues.wav");
    let r = run(&["cues", "side_left", "--wav", s(&ok)]);
    assert_eq!(r.code, Some(0), "{}", r.stderr);
    assert!(ok.is_file() && temporaries(dir.path()).is_empty());
}

// ---- 8. outputs written whole ------------------------------------------------

#[test]
fn d8_track_output_is_renamed_into_place_and_only_over_a_regular_file() {
    let dir = tempfile::tempdir().unwrap();
    let d = write(dir.path(), "dets.csv", b"t_s,x_m,y_m\n0,2,0\n0.1,2.1,0\n0.2,2.2,0\n0.3,2.3,0\n");
    let out = dir.path().join("tracks.csv");
    let r = run(&["track", s(&d), "--out", s(&out)]);
    assert_eq!(r.code, Some(0), "{}", r.stderr);
    let text = std::fs::read_to_string(&out).unwrap();
    assert!(text.starts_with("t_s,id,") && text.ends_with('\n'), "{text}");
    assert!(temporaries(dir.path()).is_empty(), "no temporary left");
    let link = dir.path().join("link.csv");
    std::os::unix::fs::symlink(&d, &link).unwrap();
    let r = run(&["track", s(&d), "--out", s(&link)]);
    assert_eq!(r.code, Some(1), "{}", r.stderr);
    assert!(std::fs::symlink_metadata(&link).unwrap().file_type().is_symlink());
    // Refused input writes nothing over what is there.
    let bad = write(dir.path(), "bad.csv", b"t_s,x_m,y_m\n0,2\n");
    let before = std::fs::read(&out).unwrap();
    expect_input_error(&["track", s(&bad), "--out", s(&out)], "bad.csv:2:");
    assert_eq!(std::fs::read(&out).unwrap(), before);
}

#[test]
fn d8_a_used_run_directory_is_refused_and_force_leaves_no_stale_episode() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out");
    let r = run(&["evaluate", "--experiment", "1", "--scene", "head_on", "--out", s(&out)]);
    assert_eq!(r.code, Some(0), "{}", r.stderr);
    let m = manifest(&out);
    assert_eq!(m["complete"], serde_json::json!(true));
    assert_eq!(m["command"], serde_json::json!("evaluate"));
    let listed: Vec<&str> = m["files"].as_array().unwrap().iter().map(|f| f["path"].as_str().unwrap()).collect();
    assert!(listed.contains(&"head_on/warnings.csv") && listed.contains(&"table.json"), "{listed:?}");

    // A re-run into it is refused, and nothing there changes.
    let before = snapshot(&out);
    let r = expect_input_error(
        &["evaluate", "--experiment", "1", "--scene", "side_left", "--out", s(&out)],
        "holds an earlier run (complete",
    );
    assert!(r.stderr.contains("--force"), "{}", r.stderr);
    assert_eq!(snapshot(&out), before);
    // --force replaces it whole: the earlier episode is not left beside the new table.
    let r = run(&["evaluate", "--experiment", "1", "--scene", "side_left", "--out", s(&out), "--force"]);
    assert_eq!(r.code, Some(0), "{}", r.stderr);
    assert!(!out.join("head_on").exists(), "the stale episode is gone");
    assert!(out.join("side_left/warnings.csv").is_file());

    // A directory of someone else's files is never written into, not even with --force.
    let mine = dir.path().join("mine");
    std::fs::create_dir_all(&mine).unwrap();
    write(&mine, "notes.txt", b"mine\n");
    for force in [false, true] {
        let mut args = vec!["evaluate", "--experiment", "1", "--scene", "head_on", "--out", s(&mine)];
        if force {
            args.push("--force");
        }
        expect_input_error(&args, "holds no pedrisk run.json");
    }
    assert_eq!(snapshot(&mine), vec![(mine.join("notes.txt"), b"mine\n".to_vec())]);

    // simulate into an existing bag folder, replay and perceive into a used directory: the same.
    let bag = dir.path().join("bag");
    let r = run(&["simulate", "stops_short", "--out", s(&bag)]);
    assert_eq!(r.code, Some(0), "{}", r.stderr);
    let recorded = snapshot(&bag);
    expect_input_error(&["simulate", "head_on", "--out", s(&bag)], "holds an earlier run");
    let runs = dir.path().join("runs");
    let r = run(&["replay", s(&bag), "--out", s(&runs), "--single-pass"]);
    assert_eq!(r.code, Some(0), "{}", r.stderr);
    expect_input_error(&["replay", s(&bag), "--out", s(&runs)], "holds an earlier run");
    assert_eq!(snapshot(&bag), recorded, "the recording is untouched");
    let cloud = dir.path().join("cloud");
    assert_eq!(run(&["perceive", "crowd", "--repeats", "1", "--out", s(&cloud)]).code, Some(0));
    expect_input_error(&["perceive", "crowd", "--repeats", "1", "--out", s(&cloud)], "holds an earlier run");
    assert!(temporaries(dir.path()).is_empty());
}

#[test]
fn d8_ctrl_c_leaves_no_file_cut_short_and_the_run_marked_unfinished() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out");
    let mut child = Command::new(env!("CARGO_BIN_EXE_pedrisk"))
        .args(["evaluate", "--experiment", "3", "--threads", "2", "--out", s(&out)])
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    // Interrupted once some episode files are in place and others are being written.
    interrupt_when(&child, || out.read_dir().is_ok_and(|d| d.count() > 2), Duration::from_secs(60));
    let status = child.wait().unwrap();
    assert_eq!(status.code(), Some(130), "exit status of an interrupted run");
    assert!(temporaries(&out).is_empty(), "no temporary left: {:?}", temporaries(&out));
    assert_eq!(manifest(&out)["complete"], serde_json::json!(false));
    // Every CSV that is there is whole: a header and rows of as many fields, ending in a newline.
    for (path, bytes) in snapshot(&out) {
        if path.extension().is_some_and(|e| e == "csv") {
            let text = String::from_utf8(bytes).unwrap();
            assert!(text.ends_with('\n'), "{}: cut short", path.display());
            let fields = text.lines().next().unwrap().split(',').count();
            assert!(text.lines().all(|l| l.split(',').count() == fields), "{}: a row cut short", path.display());
        }
    }
    assert!(!out.join("table.json").exists(), "no table of an unfinished run");
    expect_input_error(
        &["evaluate", "--experiment", "1", "--scene", "head_on", "--out", s(&out)],
        "holds an earlier run (unfinished",
    );

    // An interrupted simulate leaves no partial recording.
    let bag = dir.path().join("bag");
    let mut child = Command::new(env!("CARGO_BIN_EXE_pedrisk"))
        .args(["simulate", "crowd", "--out", s(&bag)])
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    interrupt_when(&child, || !temporaries(dir.path()).is_empty(), Duration::from_secs(30));
    assert_eq!(child.wait().unwrap().code(), Some(130));
    assert!(temporaries(&bag).is_empty());
    let mcaps = std::fs::read_dir(&bag)
        .unwrap()
        .filter(|e| e.as_ref().unwrap().path().extension().is_some_and(|x| x == "mcap"))
        .count();
    assert_eq!(mcaps, 0, "no partial .mcap");
}

#[test]
fn d8_a_killed_track_leaves_the_old_output_or_none() {
    let dir = tempfile::tempdir().unwrap();
    // Long enough to be killed mid-write (about a second): 300 000 frames of 3 walkers.
    let mut text = String::from("t_s,x_m,y_m\n");
    for k in 0..300_000 {
        let t = k as f64 * 0.1;
        for j in 0..3 {
            text.push_str(&format!("{t},{},{}\n", 2.0 + (t * 0.3).sin() + j as f64 * 2.0, j as f64 - 1.0));
        }
    }
    let d = write(dir.path(), "dets.csv", text.as_bytes());
    let out = write(dir.path(), "tracks.csv", b"t_s,id,px_m,py_m,vx_mps,vy_mps\n0,1,2,0,0,0\n");
    let before = std::fs::read(&out).unwrap();
    let mut child = Command::new(env!("CARGO_BIN_EXE_pedrisk"))
        .args(["track", s(&d), "--out", s(&out), "--tracker", "kalman"])
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let t0 = Instant::now();
    while temporaries(dir.path()).is_empty() && t0.elapsed() < Duration::from_secs(30) {
        std::thread::sleep(Duration::from_millis(2));
    }
    child.kill().unwrap();
    let status = child.wait().unwrap();
    assert!(!status.success(), "killed while writing");
    assert_eq!(std::fs::read(&out).unwrap(), before, "a killed run leaves the old file as it was");
}

// ---- 9. exit codes ---------------------------------------------------------

#[test]
fn d9_an_output_that_cannot_be_written_exits_1() {
    let dir = tempfile::tempdir().unwrap();
    let bag = dir.path().join("bag");
    std::fs::create_dir_all(&bag).unwrap();
    let file = write(dir.path(), "not_a_dir", b"kept\n");
    let r = run(&["replay", s(&bag), "--out", s(&file)]);
    assert_clean(&["replay"], &r);
    assert_eq!(r.code, Some(1), "{}", r.stderr);
    assert!(r.stderr.contains("not_a_dir"), "{}", r.stderr);
    assert_eq!(std::fs::read(&file).unwrap(), b"kept\n");
}

// ---- 11. messages ---------------------------------------------------------

#[test]
fn d11_messages_say_what_is_wrong() {
    let dir = tempfile::tempdir().unwrap();
    // No `FILE:0:` for an I/O error.
    let r = expect_input_error(&["evaluate", "--config", s(&dir.path().join("missing.toml"))], "missing.toml: ");
    assert!(!r.stderr.contains(":0:"), "{}", r.stderr);
    // A UTF-8 byte-order mark is accepted by every CSV reader.
    let d = write(dir.path(), "bom.csv", "\u{feff}t_s,x_m,y_m\n0,1,1\n0.1,1,1.1\n".as_bytes());
    let r = run(&["track", s(&d), "--out", s(&dir.path().join("t.csv"))]);
    assert_eq!(r.code, Some(0), "{}", r.stderr);
    // A third coordinate is an error, not dropped.
    let sc = write(dir.path(), "three.toml", SCENE.replace("start = [8, 0.3]", "start = [4, 4, 4]").as_bytes());
    expect_input_error(&["evaluate", "--scene-file", s(&sc)], "two numbers [x, y]");
    // An id past u32 says so.
    let big = write(dir.path(), "bigid.csv", b"t_s,id,x_m,y_m\n0,4294967296,0,0\n");
    expect_input_error(&["evaluate", "--trajectories", s(&big)], "larger than the largest id");
    let w = write(dir.path(), "bomwalk.csv", format!("\u{feff}{WALK}").as_bytes());
    let r = run(&["evaluate", "--trajectories", s(&w)]);
    assert_eq!(r.code, Some(0), "{}", r.stderr);
}

// ---- generated cases ------------------------------------------------------

/// A small deterministic generator (xorshift), so the cases are the same
/// on every run.
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> u64 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        self.0
    }
    fn below(&mut self, n: usize) -> usize {
        (self.next() % n.max(1) as u64) as usize
    }
}

/// Truncations at `cuts` offsets and `flips` single-byte corruptions of
/// `valid`, each run by `args(path)`: a clean exit 0, or exit 2 naming the
/// file. Returns how many cases ran.
fn mutate(name: &str, valid: &[u8], cuts: usize, flips: usize, seed: u64, args: &dyn Fn(&str) -> Vec<String>) -> usize {
    let dir = tempfile::tempdir().unwrap();
    let mut rng = Rng(seed);
    let mut inputs: Vec<Vec<u8>> = (0..cuts).map(|k| valid[..k * valid.len() / cuts].to_vec()).collect();
    const NASTY: &[u8] = b"\0\xff,\n\"=[]{}-9e.nan";
    for _ in 0..flips {
        let mut v = valid.to_vec();
        let i = rng.below(v.len());
        v[i] = if rng.below(2) == 0 { NASTY[rng.below(NASTY.len())] } else { rng.next() as u8 };
        inputs.push(v);
    }
    for (k, input) in inputs.iter().enumerate() {
        let f = write(dir.path(), name, input);
        let a = args(s(&f));
        let a: Vec<&str> = a.iter().map(String::as_str).collect();
        let r = run_with(&a, None, Duration::from_secs(30));
        assert_clean(&a, &r);
        assert!(matches!(r.code, Some(0 | 2)), "case {k} of {name}: exit {:?}: {}", r.code, r.stderr);
        if r.code == Some(2) {
            assert!(r.stderr.contains(name), "case {k} of {name}: the message names the file: {}", r.stderr);
        }
    }
    inputs.len()
}

#[test]
fn generated_truncations_and_flips_of_every_text_format() {
    let mut n = 0;
    n +=
        mutate("walk.csv", WALK.as_bytes(), 30, 30, 1, &|f| vec!["evaluate".into(), "--trajectories".into(), f.into()]);
    n += mutate("scene.toml", SCENE.as_bytes(), 25, 30, 2, &|f| {
        vec!["evaluate".into(), "--experiment=1".into(), "--scene-file".into(), f.into()]
    });
    let config = "[risk]\nthreshold = 0.05\n[distance]\nthreshold_m = 4.0\n[perception]\npixel_stride = 3\n";
    n += mutate("pedrisk.toml", config.as_bytes(), 15, 20, 3, &|f| vec!["config".into(), "--check".into(), f.into()]);
    let dets = "t_s,x_m,y_m\n0,2,0\n0,3,1\n0.1,2.1,0\n0.1,3,1.1\n0.2,2.2,0\n0.2,3,1.2\n0.3,2.3,0\n";
    let out = tempfile::tempdir().unwrap();
    let t = out.path().join("tracks.csv");
    let t = t.to_str().unwrap().to_string();
    n += mutate("dets.csv", dets.as_bytes(), 15, 20, 4, &|f| vec!["track".into(), f.into(), "--out".into(), t.clone()]);
    assert!(n >= 150, "{n} generated cases");
    eprintln!("{n} generated hostile cases");
}
