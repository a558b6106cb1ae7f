//! Recorded data: `pedrisk simulate` → MCAP → `pedrisk replay` against the
//! direct run, and damaged recordings.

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
}
