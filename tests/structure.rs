//! Static structure through the whole pipeline on simulator output with
//! known geometry: a wall seen at a grazing angle is one segment on its
//! line, scored as structure rather than as a row of false tracks; a walker
//! who stops beside a wall stays one track.
#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    reason = "tests, benches and examples fail loudly on a broken invariant"
)]

mod common;

use common::pedrisk;
use serde_json::Value;

fn json(path: &std::path::Path) -> Value {
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

#[test]
fn a_wall_at_a_grazing_angle_is_one_segment_on_its_line() {
    // wall_following: the wall runs 0.6 m to the left of the wearer's line.
    // `perceive` works in the vest frame, which swings with the torso's yaw
    // (±3° over a stride), so over a stride the segment must stay one, on
    // the wall near the wearer, within that swing of its direction, and on
    // the wall's line along its whole length when the torso faces ahead.
    let mut best: Option<(f64, Value)> = None;
    for frame in (56..=70).step_by(2) {
        let dir = tempfile::tempdir().unwrap();
        let args = ["perceive", "wall_following", "--frame", &frame.to_string(), "--repeats", "1", "--out"];
        let o = pedrisk(&[&args[..], &[dir.path().to_str().unwrap()]].concat());
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let p = json(&dir.path().join("perception.json"));
        let segments = p["segments"].as_array().unwrap();
        assert_eq!(segments.len(), 1, "frame {frame}: {segments:?}");
        let s = segments[0].clone();
        let xy = |v: &Value| (v[0].as_f64().unwrap(), v[1].as_f64().unwrap());
        let ((ax, ay), (bx, by), (_, ny)) = (xy(&s["a"]), xy(&s["b"]), xy(&s["nearest"]));
        assert!((ny - 0.6).abs() < 0.1, "frame {frame}: nearest point off the wall: {s}");
        assert!((bx - ax).abs() > 4.0, "frame {frame}: the segment covers the wall seen ahead: {s}");
        assert!(s["pieces"].as_u64().unwrap() > 3, "frame {frame}: it was in pieces: {s}");
        let angle = (by - ay).atan2(bx - ax).to_degrees();
        let off = if angle.abs() > 90.0 { 180.0 - angle.abs() } else { angle.abs() };
        assert!(off < 3.5, "frame {frame}: {off}° from the wall's direction: {s}");
        // Not one of its pieces is left as an object.
        let objects: Vec<&Value> =
            p["clusters"].as_array().unwrap().iter().filter(|c| c["structure"] == false).collect();
        assert!(objects.iter().all(|c| c["centroid"][1].as_f64().unwrap() < 0.3), "frame {frame}: {objects:?}");
        if best.as_ref().is_none_or(|(b, _)| off < *b) {
            best = Some((off, s));
        }
    }
    let (_, s) = best.unwrap();
    for end in [&s["a"], &s["b"]] {
        let y = end[1].as_f64().unwrap();
        assert!((y - 0.6).abs() < 0.1, "{end} is not within 0.1 m of the wall's line y = 0.6: {s}");
    }
}

#[test]
fn walls_are_scored_as_structure_not_as_false_tracks() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("run");
    let o = pedrisk(&["evaluate", "--experiment", "3", "--scene", "wall_following", "--out", out.to_str().unwrap()]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let r = json(&out.join("wall_following/report.json"));
    let t = &r["tracking"];
    // Before structure: 1 694 false positives (the wall in pieces), MOTA −35.
    assert!(t["false_positives"].as_u64().unwrap() <= 10, "{t}");
    assert!(t["mota"].as_f64().unwrap() >= 0.9, "{t}");
    let s = &t["structure"];
    let recall = s["recalled"].as_f64().unwrap() / s["truth_in_view"].as_f64().unwrap();
    assert!(recall >= 0.9, "{s}");
    assert_eq!(s["false_segments"], 0, "{s}");
    // Structure tracks are in the run files under ids from 1 000 000 000.
    let states = std::fs::read_to_string(out.join("wall_following/states.csv")).unwrap();
    assert!(states.lines().any(|l| l.split(',').nth(1).is_some_and(|id| id.starts_with("1000000"))));
    // The printed table has the structure line.
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(text.contains("structure") && text.contains("recall"), "{text}");
}

#[test]
fn a_walker_who_stops_beside_a_wall_stays_one_track() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("run");
    let scene = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/data/stops_by_wall.toml");
    let o = pedrisk(&["evaluate", "--experiment", "3", "--scene-file", scene, "--out", out.to_str().unwrap()]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let t = json(&out.join("stops_by_wall/report.json"))["tracking"].clone();
    assert_eq!(t["id_switches"], 0, "{t}");
    assert!(t["mota"].as_f64().unwrap() >= 0.85, "{t}");
    // Among the object tracks, one carries the walker: the track nearest
    // the walker's true position in each frame is always the same one.
    let (_, truth) = common::read_csv(&out.join("stops_by_wall/truth.csv"));
    let (_, states) = common::read_csv(&out.join("stops_by_wall/states.csv"));
    let mut walker_tracks = std::collections::BTreeSet::new();
    for tr in truth.iter().filter(|r| &r[1] == "1") {
        let (x, y): (f64, f64) = (tr[2].parse().unwrap(), tr[3].parse().unwrap());
        let nearest = states
            .iter()
            .filter(|s| s[0] == tr[0] && s[1].parse::<u32>().unwrap() < 1_000_000_000)
            .map(|s| (s[1].to_string(), (s[2].parse::<f64>().unwrap() - x).hypot(s[3].parse::<f64>().unwrap() - y)))
            .filter(|(_, d)| *d < 1.0)
            .min_by(|a, b| a.1.total_cmp(&b.1));
        if let Some((id, _)) = nearest {
            walker_tracks.insert(id);
        }
    }
    assert_eq!(walker_tracks.len(), 1, "the walker was carried by tracks {walker_tracks:?}");
    let s = &t["structure"];
    assert!(s["recalled"].as_f64().unwrap() / s["truth_in_view"].as_f64().unwrap() >= 0.8, "{s}");
}

#[test]
fn a_far_drop_off_is_one_hole_region_not_rows_of_them() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("run");
    let o = pedrisk(&["evaluate", "--experiment", "3", "--scene", "drop_off", "--out", out.to_str().unwrap()]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let t = json(&out.join("drop_off/report.json"))["tracking"].clone();
    // Before the rows were merged: 252 false positives, MOTA −0.93.
    assert!(t["false_positives"].as_u64().unwrap() <= 80, "{t}");
    assert!(t["mota"].as_f64().unwrap() >= 0.45, "{t}");
}

#[test]
fn a_parked_cart_is_static_and_a_crossing_walker_moving() {
    // The wearer walks at 1.2 m/s past a cart parked beside their line
    // while a walker crosses ahead. Nothing tells the vest its own speed but
    // what stands still (docs/perception.md, "Static or moving").
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("run");
    let scene = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/data/parked_cart.toml");
    let o = pedrisk(&[
        "evaluate",
        "--experiment",
        "3",
        "--no-jpdaf",
        "--scene-file",
        scene,
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let m = json(&out.join("parked_cart/report.json"))["tracking"]["motion"].clone();
    let n = |k: &str, i: usize| m[k][i].as_u64().unwrap();
    // Matched track-frames: [classed static, classed moving, not classed].
    assert!(n("still", 0) >= 40 && n("moving", 1) >= 40, "too few classed: {m}");
    assert!(n("still", 0) as f64 >= 0.85 * (n("still", 0) + n("still", 1)) as f64, "the cart: {m}");
    assert!(n("moving", 1) as f64 >= 0.9 * (n("moving", 0) + n("moving", 1)) as f64, "the walker: {m}");
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(text.contains("motion (static or moving)"), "{text}");
}
