//! `pedrisk replay --rerun FILE` (feature `rerun`): a simulated recording
//! (the shared two-second scene) replayed into a Rerun `.rrd`, read back with Rerun's own decoder. CI runs
//! it in a separate debug build (`.ci/run`), since the rerun SDK is large.
#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    reason = "tests, benches and examples fail loudly on a broken invariant"
)]

mod common;

use common::{SHORT_SCENE, pedrisk};
use pedrisk_plugins::rerun_sink::read_back;

#[test]
fn a_replay_writes_a_rerun_recording_that_reads_back() {
    let dir = tempfile::tempdir().unwrap();
    let scene = dir.path().join("short.toml");
    std::fs::write(&scene, SHORT_SCENE).unwrap();
    let bag = dir.path().join("bag");
    let s = |p: &std::path::Path| p.to_str().unwrap().to_string();
    let run = pedrisk(&["simulate", &s(&scene), "--out", &s(&bag), "--seed", "1"]);
    assert!(run.status.success(), "{}", String::from_utf8_lossy(&run.stderr));
    let rrd = dir.path().join("run.rrd");
    let run = pedrisk(&["replay", &s(&bag), "--single-pass", "--rerun", &s(&rrd)]);
    assert!(run.status.success(), "{}", String::from_utf8_lossy(&run.stderr));

    let rows = read_back(&rrd).unwrap();
    let frames = 31; // two seconds at 15 Hz, both ends
    for leaf in ["cloud", "obstacles", "holes", "ground", "clusters", "tracks", "tracks/velocity"] {
        assert_eq!(rows.get(&format!("/base_link/{leaf}")), Some(&frames), "{leaf}: {rows:?}");
    }
    for camera in ["left", "center", "right"] {
        let frame = format!("/base_link/{camera}_depth_optical_frame");
        assert_eq!(rows.get(&frame), Some(&frames), "{frame}: {rows:?}");
    }
    // The walker is tracked: its risk, TTC and distance are series.
    assert!(rows.keys().any(|k| k.starts_with("/tracks/") && k.ends_with("/risk")), "{rows:?}");

    // Never over an existing file, and the refusal leaves it as it was.
    let before = std::fs::read(&rrd).unwrap();
    let run = pedrisk(&["replay", &s(&bag), "--single-pass", "--rerun", &s(&rrd)]);
    assert_eq!(run.status.code(), Some(2), "{}", String::from_utf8_lossy(&run.stderr));
    assert_eq!(std::fs::read(&rrd).unwrap(), before);
}
