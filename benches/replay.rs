//! Replay speed: a simulated 60 s recording (benches/data/long_walk.toml,
//! `realsense` depth noise, zstd chunks, 901 frames × 3 cameras + IMU)
//! replayed through the whole pipeline, single pass, as `pedrisk replay
//! --single-pass` runs it (target: ≥ 10× real time on this machine).
//!
//! Prints medians of `PEDRISK_BENCH_REPS` runs (default 3) of:
//! * read: the MCAP file streamed, chunks decompressed, records parsed;
//! * read + decode: also every depth image, CameraInfo and IMU message
//!   decoded from CDR;
//! * replay: the whole `pedrisk replay` of the file (reader thread and
//!   pipeline overlap, so this is less than the sum of the parts);
//!
//! and per frame: decompression + parsing, CDR decoding, and the pipeline's
//! own stages (the engine's per-stage timing).
//!
//!     cargo bench --bench replay
//!
//! `cargo bench --bench replay -- --test` runs it once (CI does).
//!
//! The recording is simulated once into target/bench-data/ and reused.
#![allow(missing_docs, reason = "criterion_group! generates undocumented functions")]
#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    reason = "tests, benches and examples fail loudly on a broken invariant"
)]

use std::path::{Path, PathBuf};
use std::time::Instant;

use pedrisk::commands::replay::{ReplayArgs, replay};
use pedrisk_plugins::bag_reader::read_messages;
use pedrisk_plugins::ros2::decode::{self, ImageU16};

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn recording() -> PathBuf {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let dir = root.join("target/bench-data/long_walk");
    if !dir.join("metadata.yaml").is_file() {
        let _ = std::fs::remove_dir_all(&dir);
        let scene = root.join("benches/data/long_walk.toml");
        let o = std::process::Command::new(env!("CARGO_BIN_EXE_pedrisk"))
            .args(["simulate", scene.to_str().unwrap(), "--out", dir.to_str().unwrap()])
            .args(["--noise", "realsense", "--no-masks", "--seed", "1", "--compression", "zstd"])
            .output()
            .expect("runs pedrisk simulate");
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    }
    dir
}

fn main() {
    // `cargo bench` passes --bench; `-- --test` (criterion's check that a
    // bench runs, which CI uses) asks for one repetition; any other argument
    // is a filter we do not use.
    let test = std::env::args().any(|a| a == "--test");
    let reps: usize = if test {
        1
    } else {
        std::env::var("PEDRISK_BENCH_REPS").ok().and_then(|s| s.parse().ok()).unwrap_or(3).max(1)
    };
    let bag = recording();
    let bytes: u64 = std::fs::read_dir(&bag).unwrap().filter_map(|e| e.ok()?.metadata().ok()).map(|m| m.len()).sum();

    let mut read_s = Vec::new();
    let mut decode_s = Vec::new();
    let mut frames = 0u64;
    for _ in 0..reps {
        let t = Instant::now();
        let n = read_messages(&bag, |m| {
            std::hint::black_box(m.data.len());
        })
        .unwrap();
        read_s.push(t.elapsed().as_secs_f64());
        assert!(n > 0);

        let t = Instant::now();
        let mut img = ImageU16::default();
        let mut depth = 0u64;
        read_messages(&bag, |m| {
            if m.topic.ends_with("/depth/image_rect_raw") {
                decode::image_u16(m.data, &mut img).unwrap();
                depth += 1;
            } else if m.topic.ends_with("/camera_info") {
                std::hint::black_box(decode::camera_info(m.data).unwrap());
            } else if m.topic.ends_with("/imu") {
                std::hint::black_box(decode::imu(m.data).unwrap());
            }
        })
        .unwrap();
        decode_s.push(t.elapsed().as_secs_f64());
        frames = depth / 3;
    }

    let mut replay_s = Vec::new();
    let mut stages = String::new();
    let out = tempfile::tempdir().unwrap();
    for i in 0..reps {
        let dir = out.path().join(format!("run{i}"));
        let args = ReplayArgs {
            recordings: vec![bag.clone()],
            single_pass: true,
            output: pedrisk::batch::RunOut { out: Some(dir.clone()), force: false },
            run: pedrisk::batch::RunSetup { threads: Some(1), config: None },
            ..Default::default()
        };
        let t = Instant::now();
        let (text, error) = replay(&args).unwrap();
        replay_s.push(t.elapsed().as_secs_f64());
        assert!(error.is_none(), "{text}");
        let report: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(dir.join("long_walk/report.json")).unwrap()).unwrap();
        stages = report["timing_us_per_frame"]
            .as_object()
            .map(|m| {
                m.iter()
                    .filter(|(_, v)| v.as_f64().unwrap_or(0.0) > 0.0)
                    .map(|(k, v)| format!("{k} {:.2}", v.as_f64().unwrap() / 1000.0))
                    .collect::<Vec<_>>()
                    .join(", ")
            })
            .unwrap_or_default();
    }

    let data_s = frames as f64 / 15.0;
    let (read, decode, whole) = (median(read_s), median(decode_s), median(replay_s));
    let per = |s: f64| s * 1000.0 / frames as f64;
    println!(
        "replay bench: {} ({:.0} MB, {frames} frames, {data_s:.1} s of data), medians of {reps}",
        bag.display(),
        bytes as f64 / 1e6
    );
    println!("  read (decompress + parse)   {read:7.3} s  {:6.2} ms/frame", per(read));
    println!(
        "  read + CDR decode           {decode:7.3} s  {:6.2} ms/frame (decode {:.2})",
        per(decode),
        per(decode - read)
    );
    println!(
        "  replay, whole pipeline      {whole:7.3} s  {:6.2} ms/frame  = {:.1}× real time",
        per(whole),
        data_s / whole
    );
    println!("  pipeline stages, ms/frame:  {stages}");
}
