//! `pedrisk evaluate` on the built-in scenes: IoU of each method, the files
//! it writes, and determinism across thread counts.
#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    reason = "tests, benches and examples fail loudly on a broken invariant"
)]

mod common;

use common::{pedrisk, read_csv};
use pedrisk::batch::{RunOut, Seed};
use pedrisk::commands::evaluate::{EvaluateArgs, evaluate};
use serde_json::Value;

#[test]
fn builtin_scenes_score_and_write_documented_files() {
    let out = tempfile::tempdir().unwrap();
    let args = EvaluateArgs {
        experiments: vec![1],
        output: RunOut { out: Some(out.path().to_path_buf()), force: false },
        run: pedrisk::batch::RunSetup { threads: Some(2), config: None },
        ..Default::default()
    };
    let text = evaluate(&args).unwrap();
    assert!(text.contains("Scene Object States"), "{text}");

    let table: Value = serde_json::from_str(&std::fs::read_to_string(out.path().join("table.json")).unwrap()).unwrap();
    let iou = |m: &str, v: &str| common::table_iou(out.path(), m, v);
    let risk_h = iou("risk", "hysteresis");
    let dist_h = iou("distance", "hysteresis");
    let ttc_h = iou("ttc", "hysteresis");
    assert!(risk_h >= 0.85, "Risk+Hysteresis IoU {risk_h}");
    assert!(risk_h > dist_h, "risk {risk_h} not above distance {dist_h}");
    for (m, v) in [("risk", "plain"), ("ttc", "plain"), ("distance", "plain"), ("ttc", "hysteresis")] {
        let x = iou(m, v);
        assert!((0.0..=1.0).contains(&x));
    }
    assert!(ttc_h > 0.8, "TTC+Hysteresis {ttc_h}");
    assert!(iou("risk", "plain") > 0.7);
    assert_eq!(table["episodes"].as_array().unwrap().len(), 15);

    for scene in ["head_on", "crowd", "wall_following"] {
        let dir = out.path().join(scene);
        let (h, truth) = read_csv(&dir.join("truth.csv"));
        assert_eq!(h, ["t_s", "id", "px_m", "py_m"]);
        let (h, states) = read_csv(&dir.join("states.csv"));
        assert_eq!(h, ["t_s", "id", "px_m", "py_m", "vx_mps", "vy_mps"]);
        let (h, warnings) = read_csv(&dir.join("warnings.csv"));
        assert_eq!(h, ["t_s", "id", "method", "variant", "warn", "value", "px_m", "py_m"]);
        assert!(!truth.is_empty());
        // Clean experiment 1: one state per true object and frame, and per
        // state three methods × two variants.
        assert_eq!(states.len(), truth.len());
        assert_eq!(warnings.len(), 6 * states.len());
        for r in &warnings {
            assert!(["risk", "ttc", "distance"].contains(&&r[2]));
            assert!(["plain", "hysteresis"].contains(&&r[3]));
            assert!(&r[4] == "0" || &r[4] == "1");
            for i in [0, 5, 6, 7] {
                assert!(r[i].parse::<f64>().unwrap().is_finite());
            }
        }
        let report: Value = serde_json::from_str(&std::fs::read_to_string(dir.join("report.json")).unwrap()).unwrap();
        assert_eq!(report["scene"], scene);
        assert_eq!(report["scores"].as_array().unwrap().len(), 6);
        assert!(report["frames"].as_u64().unwrap() > 100);
        assert!(report["timing_us_per_frame"]["assess"].as_f64().unwrap() >= 0.0);
        assert_eq!(report["config"]["risk"]["horizon_s"], 3.0);
    }
}

#[test]
fn hysteresis_warnings_follow_raw_counts_in_files() {
    // The written hysteresis column is the raw column filtered with the
    // configured counts: recompute it from the raw rows.
    let out = tempfile::tempdir().unwrap();
    let args = EvaluateArgs {
        experiments: vec![1],
        output: RunOut { out: Some(out.path().to_path_buf()), force: false },
        scenes: vec!["crowd".into()],
        ..Default::default()
    };
    evaluate(&args).unwrap();
    let (_, rows) = read_csv(&out.path().join("crowd/warnings.csv"));
    let hp = pedrisk_components::HysteresisParams::default();
    for m in pedrisk_components::Method::ALL {
        let mut by_id: std::collections::BTreeMap<u32, (Vec<bool>, Vec<bool>)> = Default::default();
        for r in rows.iter().filter(|r| &r[2] == m.as_str()) {
            let e = by_id.entry(r[1].parse().unwrap()).or_default();
            if &r[3] == "plain" { e.0.push(&r[4] == "1") } else { e.1.push(&r[4] == "1") }
        }
        for (raw, filtered) in by_id.values() {
            let mut c = pedrisk_components::HysteresisCounter::default();
            let expect: Vec<bool> =
                raw.iter().map(|&x| pedrisk_systems::hysteresis::step(&mut c, x, hp.for_method(m))).collect();
            assert_eq!(&expect, filtered);
        }
    }
}

/// Runs `evaluate` with `--out` in a fresh directory; returns what it
/// printed and the bytes of `files` of each of `scenes`, in order.
fn evaluate_and_read(mut args: EvaluateArgs, scenes: &[&str], files: &[&str]) -> (String, Vec<Vec<u8>>) {
    let out = tempfile::tempdir().unwrap();
    args.output.out = Some(out.path().to_path_buf());
    let text = evaluate(&args).unwrap();
    let mut bytes = Vec::new();
    for scene in scenes {
        for f in files {
            bytes.push(std::fs::read(out.path().join(scene).join(f)).unwrap());
        }
    }
    (text, bytes)
}

#[test]
fn same_seed_same_bytes_with_one_or_two_threads() {
    let scenes: Vec<&str> = pedrisk_scenes::catalogue::BUILTIN.iter().map(|(n, _)| *n).collect();
    let run = |threads: usize| {
        let args = EvaluateArgs {
            run: pedrisk::batch::RunSetup { threads: Some(threads), config: None },
            noise_sigma: 0.1,
            id_swap: 0.05,
            random: Seed { seed: 42 },
            ..Default::default()
        };
        evaluate_and_read(args, &scenes, &["truth.csv", "states.csv", "warnings.csv"])
    };
    let (t1, f1) = run(1);
    let (t2, f2) = run(2);
    assert_eq!(t1, t2);
    assert!(f1 == f2, "files differ between 1 and 2 threads");
    // And the noise is really there: a different seed changes the states.
    let out = tempfile::tempdir().unwrap();
    let args = EvaluateArgs {
        output: RunOut { out: Some(out.path().to_path_buf()), force: false },
        noise_sigma: 0.1,
        id_swap: 0.05,
        random: Seed { seed: 43 },
        scenes: vec!["head_on".into()],
        ..Default::default()
    };
    evaluate(&args).unwrap();
    let other = std::fs::read(out.path().join("head_on/states.csv")).unwrap();
    assert_ne!(other, f1[1]);
}

#[test]
fn noise_degrades_and_multi_threaded_executor_agrees() {
    let clean = evaluate(&EvaluateArgs { experiments: vec![1], ..Default::default() }).unwrap();
    let noisy = evaluate(&EvaluateArgs { noise_sigma: 0.3, random: Seed { seed: 1 }, ..Default::default() }).unwrap();
    assert_ne!(clean, noisy);
    let dir = tempfile::tempdir().unwrap();
    let cfg = dir.path().join("multi.toml");
    std::fs::write(&cfg, "[engine]\nexecutor = \"multi\"\ncompute_threads = 2\n").unwrap();
    let multi = evaluate(&EvaluateArgs {
        experiments: vec![1],
        run: pedrisk::batch::RunSetup { config: Some(cfg), threads: None },
        ..Default::default()
    })
    .unwrap();
    assert_eq!(clean, multi);
}

#[test]
fn cli_prints_table_and_defaults() {
    let out = pedrisk(&["evaluate", "--experiment", "1", "--scene", "head_on", "--per-scene"]);
    assert!(out.status.success());
    let text = String::from_utf8(out.stdout).unwrap();
    assert!(text.contains("head_on") && text.contains("paper"), "{text}");
    let out = pedrisk(&["config", "--print-defaults"]);
    assert!(out.status.success());
    let text = String::from_utf8(out.stdout).unwrap();
    assert!(text.contains("[risk]") && text.contains("escape_rate_hz = 0.5"), "{text}");
    let out = pedrisk(&["scenes"]);
    assert_eq!(String::from_utf8(out.stdout).unwrap().lines().count(), 15);
}

#[test]
fn tracker_states_are_deterministic_refuse_id_swaps_and_fill_the_jpdaf_block() {
    use pedrisk::commands::evaluate::VelocityArg;
    let scenes: Vec<String> = ["head_on", "crowd", "side_right"].map(String::from).to_vec();
    let names: Vec<&str> = scenes.iter().map(String::as_str).collect();
    let run = |threads: usize| {
        let args = EvaluateArgs {
            run: pedrisk::batch::RunSetup { threads: Some(threads), config: None },
            noise_sigma: 0.1,
            random: Seed { seed: 5 },
            scenes: scenes.clone(),
            ..Default::default()
        };
        evaluate_and_read(args, &names, &["states.csv", "warnings.csv", "jpdaf/states.csv", "jpdaf/warnings.csv"])
    };
    let (t1, f1) = run(1);
    let (t2, f2) = run(2);
    assert_eq!(t1, t2);
    assert!(f1 == f2, "files differ between 1 and 2 threads");
    // `auto` with position noise is the tracker: its stabilised pass fills the
    // third block and reports its own tracking scores.
    assert!(!t1.contains("(not run)") && t1.contains("particle filter & JPDA"), "{t1}");
    let explicit = evaluate(&EvaluateArgs {
        noise_sigma: 0.1,
        random: Seed { seed: 5 },
        scenes: scenes.clone(),
        velocity: VelocityArg::Tracker,
        ..Default::default()
    })
    .unwrap();
    assert_eq!(explicit, t1);
    // The paper's protocol is still there, and differs.
    let differenced = evaluate(&EvaluateArgs {
        noise_sigma: 0.1,
        random: Seed { seed: 5 },
        scenes,
        velocity: VelocityArg::Differenced,
        ..Default::default()
    })
    .unwrap();
    assert_ne!(differenced, t1);
    assert!(differenced.contains("(not run)"));
    let err = evaluate(&EvaluateArgs { id_swap: 0.1, velocity: VelocityArg::Tracker, ..Default::default() });
    assert!(matches!(err, Err(pedrisk::EngineError::Usage(_))), "{err:?}");
}

/// report.json and run.json say which pedrisk wrote them: version and commit.
#[test]
fn run_files_record_the_version_and_commit() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("run");
    let o = common::pedrisk(&["evaluate", "--experiment", "1", "--scene", "side_left", "--out", out.to_str().unwrap()]);
    assert!(o.status.success());
    let read = |p: std::path::PathBuf| -> serde_json::Value {
        serde_json::from_str(&std::fs::read_to_string(p).unwrap()).unwrap()
    };
    let report = read(out.join("side_left/report.json"));
    let run = read(out.join("run.json"));
    assert_eq!(report["pedrisk_version"], env!("CARGO_PKG_VERSION"));
    let commit = report["commit"].as_str().unwrap();
    assert!(commit == "unknown" || (commit.len() == 40 && commit.chars().all(|c| c.is_ascii_hexdigit())), "{commit}");
    assert_eq!(run["commit"], report["commit"]);
}
