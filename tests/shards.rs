//! Sharded runs (`--shard K/N`) merged by `pedrisk merge` give the
//! unsharded run's table byte for byte; shards of different runs are refused.
#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    reason = "tests, benches and examples fail loudly on a broken invariant"
)]

mod common;

use std::path::Path;
use std::process::Output;

use common::{pedrisk, shared_data};

fn ok(o: Output) -> String {
    let text = String::from_utf8_lossy(&o.stdout).to_string();
    assert!(o.status.success(), "{text}\n{}", String::from_utf8_lossy(&o.stderr));
    text
}

fn read(p: &Path) -> Vec<u8> {
    std::fs::read(p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

/// The table part of a command's output: from the header line on.
fn table_part(text: &str) -> &str {
    let mut at = 0;
    for line in text.split_inclusive('\n') {
        if line.starts_with("IoU %") && line["IoU %".len()..].trim_start().starts_with('|') {
            return &text[at..];
        }
        at += line.len();
    }
    panic!("no table in {text}")
}

/// Runs `args` + `--out DIR/whole`, then each shard into DIR/shardK, merges
/// them into DIR/merged, and checks table.json and the printed table.
fn check_sharded(dir: &Path, args: &[&str], shards: usize) {
    let d = |p: &str| dir.join(p).to_str().unwrap().to_string();
    let whole = ok(pedrisk(&[args, &["--out", &d("whole")]].concat()));
    let mut merge_args = vec!["merge".to_string()];
    // The shards are merged in reverse: order must not matter.
    for k in (1..=shards).rev() {
        let shard = format!("{k}/{shards}");
        let out = d(&format!("shard{k}"));
        ok(pedrisk(&[args, &["--shard", &shard, "--out", &out]].concat()));
        merge_args.push(out);
    }
    merge_args.extend(["--out".into(), d("merged")]);
    let merged = ok(pedrisk(&merge_args.iter().map(String::as_str).collect::<Vec<_>>()));
    assert!(
        read(&dir.join("whole/table.json")) == read(&dir.join("merged/table.json")),
        "{args:?}: merged table.json differs from the unsharded one"
    );
    assert_eq!(table_part(&whole), table_part(&merged), "{args:?}: printed table");
    // A shard holds only its own episodes.
    let one: serde_json::Value = serde_json::from_slice(&read(&dir.join("shard1/summary.json"))).unwrap();
    let all: serde_json::Value = serde_json::from_slice(&read(&dir.join("whole/summary.json"))).unwrap();
    assert!(one["episodes"].as_array().unwrap().len() < all["episodes"].as_array().unwrap().len());
}

#[test]
fn sharded_replay_merges_into_the_unsharded_table() {
    let dir = tempfile::tempdir().unwrap();
    let mut recordings = Vec::new();
    for scene in ["side_left", "crossing_miss", "near_miss", "head_on"] {
        let bag = dir.path().join("bags").join(scene);
        ok(pedrisk(&["simulate", scene, "--out", bag.to_str().unwrap(), "--no-masks"]));
        recordings.push(bag.to_str().unwrap().to_string());
    }
    let mut args = vec!["replay"];
    args.extend(recordings.iter().map(String::as_str));
    check_sharded(dir.path(), &args, 2);
}

#[test]
fn sharded_scenes_and_noise_sweeps_merge_exactly() {
    let dir = tempfile::tempdir().unwrap();
    check_sharded(&dir.path().join("exp1"), &["evaluate", "--noise-sigma", "0.1", "--seed", "3"], 3);
    // Several experiments in one table: the units are numbered experiment by
    // experiment, so a shard mixes them and the merge still gives the table.
    let several =
        ["evaluate", "--experiment", "1,2", "--scene", "side_left", "--scene", "near_miss", "--scene", "head_on"];
    check_sharded(&dir.path().join("exp12"), &several, 2);
    for e in ["experiment1", "experiment2"] {
        assert!(dir.path().join("exp12/whole").join(e).join("side_left/report.json").is_file(), "{e}");
    }

    // A noise sweep: the CSVs of the merge are the unsharded run's.
    let d = |p: &str| dir.path().join(p).to_str().unwrap().to_string();
    let sweep = ["noise", "--kind", "position", "--reps", "3", "--levels", "2", "--no-real"];
    ok(pedrisk(&[&sweep[..], &["--out", &d("noise_whole")]].concat()));
    for k in 1..=2 {
        ok(pedrisk(&[&sweep[..], &["--shard", &format!("{k}/2"), "--out", &d(&format!("noise{k}"))]].concat()));
    }
    ok(pedrisk(&["merge", &d("noise1"), &d("noise2"), "--out", &d("noise_merged")]));
    for f in ["noise_position.csv", "noise_position_runs.csv"] {
        assert!(
            read(&dir.path().join("noise_whole").join(f)) == read(&dir.path().join("noise_merged").join(f)),
            "{f} differs"
        );
    }
}

#[test]
fn sharded_real_trajectories_merge_exactly() {
    let Some(data) = shared_data() else { return };
    let dir = tempfile::tempdir().unwrap();
    let file = data.join("pedestrians/zara01.csv");
    let file = if file.is_file() { file } else { data.join("pedestrians") };
    let file = file.to_str().unwrap();
    check_sharded(dir.path(), &["evaluate", "--trajectories", file, "--noise-sigma", "0.1", "--no-jpdaf"], 2);
}

#[test]
fn merge_refuses_shards_of_different_runs() {
    let dir = tempfile::tempdir().unwrap();
    let d = |p: &str| dir.path().join(p).to_str().unwrap().to_string();
    let run = |extra: &[&str], shard: &str, out: &str| {
        let base =
            ["evaluate", "--experiment", "1", "--scene", "side_left", "--scene", "head_on", "--scene", "near_miss"];
        ok(pedrisk(&[&base[..], extra, &["--shard", shard, "--out", &d(out)]].concat()))
    };
    run(&[], "1/2", "a1");
    run(&[], "2/2", "a2");
    let refused = |shards: &[&str], says: &[&str]| {
        let mut args = vec!["merge".to_string()];
        args.extend(shards.iter().map(|s| d(s)));
        args.extend(["--out".into(), d(&format!("m{}", shards.join("_")))]);
        let o = pedrisk(&args.iter().map(String::as_str).collect::<Vec<_>>());
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{shards:?}: {err}");
        for s in says {
            assert!(err.contains(s), "{shards:?}: expected {s:?} in {err}");
        }
    };
    // Another config.
    let config = dir.path().join("other.toml");
    std::fs::write(&config, "[risk]\nthreshold = 0.2\n").unwrap();
    run(&["--config", config.to_str().unwrap()], "2/2", "config2");
    refused(&["a1", "config2"], &["different configs", "risk.threshold"]);
    // Other settings, other inputs.
    run(&["--seed", "5", "--noise-sigma", "0.1"], "2/2", "seed2");
    refused(&["a1", "seed2"], &["different settings", "noise_sigma"]);
    let inputs2 = ["evaluate", "--experiment=1", "--scene=side_left", "--scene=crowd", "--shard=2/2", "--out"];
    ok(pedrisk(&[&inputs2[..], &[&d("inputs2")]].concat()));
    refused(&["a1", "inputs2"], &["different input lists", "crowd"]);
    // Another version.
    let summary = dir.path().join("a2/summary.json");
    let text = std::fs::read_to_string(&summary).unwrap();
    let v2 = dir.path().join("v2");
    std::fs::create_dir(&v2).unwrap();
    std::fs::write(v2.join("summary.json"), text.replacen(env!("CARGO_PKG_VERSION"), "0.0.1-other", 1)).unwrap();
    refused(&["a1", "v2"], &["pedrisk version", "0.0.1-other"]);
    // A missing shard, a shard twice.
    refused(&["a1"], &["shard(s) 2/2 missing"]);
    refused(&["a1", "a1"], &["given twice"]);
    // The good pair merges.
    ok(pedrisk(&["merge", &d("a1"), &d("a2"), "--out", &d("good")]));
}

#[test]
fn shard_auto_reads_array_job_environments() {
    let dir = tempfile::tempdir().unwrap();
    let run = |env: &[(&str, &str)], out: &str| {
        let mut cmd = std::process::Command::new(env!("CARGO_BIN_EXE_pedrisk"));
        cmd.args(["evaluate", "--experiment=1", "--scene=side_left", "--scene=head_on", "--shard=auto", "--out"]);
        cmd.arg(dir.path().join(out));
        for k in ["SLURM_ARRAY_TASK_ID", "SLURM_ARRAY_TASK_COUNT", "SLURM_ARRAY_TASK_MIN", "JOB_COMPLETION_INDEX"] {
            cmd.env_remove(k);
        }
        cmd.env_remove("PEDRISK_SHARD").env_remove("PEDRISK_SHARD_COUNT");
        cmd.envs(env.iter().copied()).output().unwrap()
    };
    let o = run(&[("SLURM_ARRAY_TASK_ID", "1"), ("SLURM_ARRAY_TASK_COUNT", "2")], "slurm");
    ok(o);
    let s: serde_json::Value = serde_json::from_slice(&read(&dir.path().join("slurm/summary.json"))).unwrap();
    assert_eq!(s["shard"], serde_json::json!({"index": 2, "count": 2}));
    ok(run(&[("JOB_COMPLETION_INDEX", "0"), ("PEDRISK_SHARD_COUNT", "2")], "k8s"));
    ok(pedrisk(&[
        "merge",
        dir.path().join("slurm").to_str().unwrap(),
        dir.path().join("k8s").to_str().unwrap(),
        "--out",
        dir.path().join("merged").to_str().unwrap(),
    ]));
    let o = run(&[], "none");
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("no array-job environment"));
}
