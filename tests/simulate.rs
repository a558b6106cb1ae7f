//! `pedrisk simulate`: the bag it writes reads back (mcap crate + our CDR
//! reader), matches a direct render, is byte-identical for the same seed,
//! and bad input is a clear error.
#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    reason = "tests, benches and examples fail loudly on a broken invariant"
)]

mod common;

use std::collections::BTreeMap;

use common::{SHORT_SCENE as SCENE, pedrisk};
use pedrisk_plugins::ros2::cdr::CdrReader;
use pedrisk_scenes::sim::render::DepthNoise;
use pedrisk_scenes::sim::{SimConfig, SimFrame, Simulator};

/// Writes SCENE to `dir` and simulates it into `dir/name` with the
/// realsense profile; returns the bag folder.
fn simulate_short(dir: &std::path::Path, name: &str, seed: &str, extra: &str) -> std::path::PathBuf {
    let scene = dir.join("short.toml");
    std::fs::write(&scene, SCENE).unwrap();
    let bag = dir.join(name);
    let (scene, out) = (scene.to_str().unwrap(), bag.to_str().unwrap());
    let run = pedrisk(&["simulate", scene, "--out", out, "--noise", "realsense", "--seed", seed, extra]);
    assert!(run.status.success(), "{}", String::from_utf8_lossy(&run.stderr));
    bag
}

fn read_bag(dir: &std::path::Path) -> BTreeMap<String, Vec<Vec<u8>>> {
    let file = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .find(|p| p.extension().is_some_and(|x| x == "mcap"))
        .unwrap();
    let bytes = std::fs::read(&file).unwrap();
    let mut out: BTreeMap<String, Vec<Vec<u8>>> = BTreeMap::new();
    for m in mcap::MessageStream::new(&bytes).unwrap() {
        let m = m.unwrap();
        assert_eq!(m.channel.message_encoding, "cdr");
        out.entry(m.channel.topic.clone()).or_default().push(m.data.into_owned());
    }
    out
}

#[test]
fn bag_reads_back_and_matches_a_direct_render() {
    let dir = tempfile::tempdir().unwrap();
    let bag = simulate_short(dir.path(), "bag", "3", "--preview");
    assert!(bag.join("metadata.yaml").is_file() && bag.join("preview.png").is_file());
    let (h, truth) = common::read_csv(&bag.join("truth.csv"));
    assert_eq!(h, ["t_s", "id", "px_m", "py_m"]);
    assert_eq!(truth.len(), 31 * 3, "a walker, a pole and a hole in each of 31 frames");
    let (h, poses) = common::read_csv(&bag.join("poses.csv"));
    assert_eq!(h.len(), 11);
    assert_eq!(poses.len(), 31);
    // The wearer walks +x at 1.2 m/s: at frame 15 (1 s) they are at x = 1.2.
    assert!((poses[15][1].parse::<f64>().unwrap() - 1.2).abs() < 1e-9);
    let topics = read_bag(&bag);
    assert_eq!(topics["/camera/center/depth/image_rect_raw"].len(), 31);
    assert_eq!(topics["/pedrisk/left/instance_mask"].len(), 31);
    assert_eq!(topics["/tf_static"].len(), 1);
    let imu = topics["/camera/center/imu"].len();
    assert!((412..=414).contains(&imu), "{imu} IMU samples in 2.07 s");

    // Frame 10 of the centre camera, decoded, equals a direct render.
    let mut r = CdrReader::new(&topics["/camera/center/depth/image_rect_raw"][10]).unwrap();
    let (sec, nsec) = (r.i32().unwrap(), r.u32().unwrap());
    assert_eq!((sec, nsec), (0, 666_666_667));
    assert_eq!(r.string().unwrap(), "center_depth_optical_frame");
    let (h, w) = (r.u32().unwrap(), r.u32().unwrap());
    assert_eq!((w, h), (480, 848));
    assert_eq!(r.string().unwrap(), "16UC1");
    assert_eq!(r.u8().unwrap(), 0);
    assert_eq!(r.u32().unwrap(), 960);
    let data = r.bytes().unwrap();
    let decoded: Vec<u16> = data.chunks_exact(2).map(|b| u16::from_le_bytes([b[0], b[1]])).collect();
    let cfg = SimConfig { depth: DepthNoise::realsense(), ..SimConfig::default() };
    let mut sim = Simulator::new(pedrisk_scenes::Scene::parse("short.toml", SCENE).unwrap(), cfg, 3).unwrap();
    let mut frame = SimFrame::default();
    for f in 0..=10 {
        sim.render_frame(f, &mut frame);
    }
    assert_eq!(decoded, frame.depth[1]);
    // The hole shows in the masks of some frame as its own instance.
    let hole = sim.instances.iter().find(|i| i.scene_id == 3).unwrap().label;
    assert!(frame.labels.iter().flatten().any(|&l| l == hole));
}

#[test]
fn same_seed_same_bag_bytes() {
    let dir = tempfile::tempdir().unwrap();
    let run = |name: &str, seed: &str| {
        let bag = simulate_short(dir.path(), name, seed, "--no-masks");
        std::fs::read(bag.join(format!("{name}_0.mcap"))).unwrap()
    };
    let (a, b, c) = (run("a", "1"), run("b", "1"), run("c", "2"));
    assert!(a == b, "same seed, different bytes");
    assert!(a != c);
}

#[test]
fn bad_simulation_input_is_a_clear_error() {
    let dir = tempfile::tempdir().unwrap();
    let bag = dir.path().join("bag");
    let check = |args: &[&str], needle: &str| {
        let out = pedrisk(args);
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{args:?}: {err}");
        assert!(err.contains(needle) && !err.contains("panicked"), "{args:?}: {err}");
    };
    // An object that starts inside the wearer.
    let inside = dir.path().join("inside.toml");
    std::fs::write(&inside, SCENE.replace("start = [5, 0.3]", "start = [0.1, 0.0]")).unwrap();
    check(&["simulate", inside.to_str().unwrap(), "--out", bag.to_str().unwrap()], "inside the wearer");
    // An unknown shape.
    let shape = dir.path().join("shape.toml");
    std::fs::write(&shape, SCENE.replace("kind = \"pole\"", "kind = \"tree\"")).unwrap();
    check(&["simulate", shape.to_str().unwrap(), "--out", bag.to_str().unwrap()], "shape.toml:14:");
    let kind = dir.path().join("kind.toml");
    std::fs::write(&kind, SCENE.replace("id = 1\n", "id = 1\nkind = \"robot\"\n")).unwrap();
    check(&["simulate", kind.to_str().unwrap(), "--out", bag.to_str().unwrap()], "kind.toml:");
    // A camera with zero field of view.
    let cfg = dir.path().join("pedrisk.toml");
    std::fs::write(&cfg, "[sim.rig]\nfov_long_deg = 0\n").unwrap();
    check(
        &["simulate", "head_on", "--out", bag.to_str().unwrap(), "--config", cfg.to_str().unwrap()],
        "pedrisk.toml:2:",
    );
    check(&["simulate", "no_such_scene", "--out", bag.to_str().unwrap()], "no built-in scene");
}

#[test]
fn the_bag_reader_decodes_every_message_of_a_simulated_bag() {
    use pedrisk_plugins::bag_reader::read_messages;
    use pedrisk_plugins::ros2::decode;
    use std::collections::BTreeMap;
    let dir = tempfile::tempdir().unwrap();
    let bag = dir.path().join("bag");
    let o = common::pedrisk(&["simulate", "side_left", "--out", bag.to_str().unwrap(), "--noise", "realsense"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let mut counts: BTreeMap<String, u64> = BTreeMap::new();
    let mut img = decode::ImageU16::default();
    let mut last_imu = 0;
    let n = read_messages(&bag, |m| {
        assert_eq!(m.encoding, "cdr");
        *counts.entry(m.topic.to_string()).or_default() += 1;
        match m.schema {
            "sensor_msgs/msg/Image" => {
                decode::image_u16(m.data, &mut img).unwrap();
                assert_eq!((img.width, img.height), (480, 848), "{}", m.topic);
            }
            "sensor_msgs/msg/CameraInfo" => {
                let ci = decode::camera_info(m.data).unwrap();
                assert!(ci.k[0] > 100.0 && ci.is_undistorted());
            }
            "sensor_msgs/msg/Imu" => {
                let imu = decode::imu(m.data).unwrap();
                assert!(imu.t_ns >= last_imu, "IMU in time order");
                last_imu = imu.t_ns;
            }
            "tf2_msgs/msg/TFMessage" => assert!(!decode::tf_message(m.data).unwrap().is_empty()),
            "pedrisk_msgs/msg/GroundTruth" => {
                decode::ground_truth(m.data).unwrap();
            }
            other => panic!("unexpected schema {other} on {}", m.topic),
        }
    })
    .unwrap();
    assert_eq!(n, counts.values().sum::<u64>());
    let depth: Vec<_> = counts.iter().filter(|(t, _)| t.ends_with("/depth/image_rect_raw")).collect();
    assert_eq!(depth.len(), 3, "{counts:?}");
    assert!(depth.iter().all(|(_, c)| **c == 166), "{counts:?}");
    // A truncated file: an error naming it, no panic.
    let file = pedrisk_plugins::bag_reader::mcap_file(&bag).unwrap();
    let bytes = std::fs::read(&file).unwrap();
    let cut = dir.path().join("cut.mcap");
    std::fs::write(&cut, &bytes[..bytes.len() / 2]).unwrap();
    let err = read_messages(&cut, |_| {}).unwrap_err();
    assert!(err.0.contains("cut.mcap"), "{err}");
    std::fs::write(&cut, b"").unwrap();
    assert!(read_messages(&cut, |_| {}).is_err());
    let empty = dir.path().join("empty");
    std::fs::create_dir(&empty).unwrap();
    assert!(read_messages(&empty, |_| {}).unwrap_err().0.contains("no .mcap"));
}
