//! Tuning: captured object states score exactly like the direct run, the
//! GA is deterministic and never worse than the defaults on the training
//! split, and its fragment is a config `evaluate` accepts.
#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    reason = "tests, benches and examples fail loudly on a broken invariant"
)]

mod common;

use common::{pedrisk, table_iou};
use pedrisk::Config;
use pedrisk::optimize::{capture, score};
use pedrisk_components::{Method, Variant};
use pedrisk_scenes::catalogue::builtin_scene;

fn scenes(names: &[&str]) -> Vec<pedrisk_scenes::Scene> {
    names.iter().map(|n| builtin_scene(n).unwrap().unwrap()).collect()
}

/// Scores from captured states equal the direct run's, for every method
/// and variant, in experiment 1 and through perception (experiment 3,
/// with the stabilised pass).
#[test]
fn captured_states_score_exactly_like_the_direct_run() {
    let config = Config::default();
    for (experiment, names) in [(1, vec!["head_on", "crowd", "wall_following"]), (3, vec!["side_left", "pole_in_path"])]
    {
        let dir = tempfile::tempdir().unwrap();
        let mut args = vec!["evaluate".to_string(), "--experiment".into(), experiment.to_string()];
        for n in &names {
            args.extend(["--scene".to_string(), n.to_string()]);
        }
        args.extend(["--out".to_string(), dir.path().to_str().unwrap().to_string()]);
        let o = pedrisk(&args.iter().map(String::as_str).collect::<Vec<_>>());
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let captured = capture(&config, experiment, &scenes(&names), experiment > 1).unwrap();
        let variants: &[Variant] = if experiment == 1 { &[Variant::Plain, Variant::Hysteresis] } else { &Variant::ALL };
        for m in Method::ALL {
            for &v in variants {
                let direct = table_iou(dir.path(), m.as_str(), v.as_str());
                let cached = score(&config, &captured, m, v).unwrap();
                assert!(
                    (direct - cached).abs() < 1e-9,
                    "exp {experiment} {m:?} {v:?}: direct {direct}, cached {cached}"
                );
            }
        }
    }
}

#[test]
fn the_ga_is_deterministic_beats_the_defaults_and_writes_a_usable_config() {
    let dir = tempfile::tempdir().unwrap();
    let run = |name: &str, threads: &str, search: &str| {
        let out = dir.path().join(name);
        let o = pedrisk(&[
            "optimize",
            "--search",
            search,
            "--method",
            "ttc",
            "--variant",
            "hysteresis",
            "--population",
            "8",
            "--generations",
            "3",
            "--seed",
            "7",
            "--threads",
            threads,
            "--out",
            out.to_str().unwrap(),
        ]);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        std::fs::read_to_string(out).unwrap()
    };
    let a = run("a.toml", "1", "ga");
    let b = run("b.toml", "2", "ga");
    assert_eq!(a, b, "same seed, same result, with 1 or 2 threads");
    let (c, d) = (run("c.toml", "1", "cmaes"), run("d.toml", "2", "cmaes"));
    assert_eq!(c, d, "CMA-ES: same seed, same result, with 1 or 2 threads");
    assert!(c.contains("--search cmaes"), "{c}");
    // "# IoU, default → tuned: training split X → Y %, test split (...) Z → W %"
    let line = a.lines().find(|l| l.starts_with("# IoU")).unwrap();
    let nums: Vec<f64> = line
        .split(|c: char| !(c.is_ascii_digit() || c == '.'))
        .filter(|s| s.contains('.'))
        .map(|s| s.parse().unwrap())
        .collect();
    let (train_default, train_tuned, test_tuned) = (nums[0], nums[1], nums[3]);
    assert!(train_tuned >= train_default, "{line}");
    assert!(a.contains("[ttc]") && a.contains("[hysteresis.ttc]") && a.contains("on_frames = "), "{a}");
    // evaluate accepts the fragment, and on the test scenes gives the reported IoU.
    let cfg = dir.path().join("a.toml");
    let out = dir.path().join("eval");
    let mut args =
        vec!["evaluate", "--experiment", "1", "--config", cfg.to_str().unwrap(), "--out", out.to_str().unwrap()];
    for s in pedrisk::optimize::TEST_SCENES {
        args.extend(["--scene", s]);
    }
    let o = pedrisk(&args);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let iou = table_iou(&out, "ttc", "hysteresis") * 100.0;
    assert!((iou - test_tuned).abs() < 0.006, "evaluate {iou} vs reported {test_tuned}");
}

#[test]
fn bad_optimize_arguments_are_clear_errors() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("x.toml");
    let out = out.to_str().unwrap();
    for (args, want) in [
        (vec!["--method", "risk", "--variant", "jpdaf", "--experiment", "1"], "needs --experiment 2"),
        (vec!["--method", "risk", "--experiment", "9"], "--experiment must be 1–5"),
        (vec!["--method", "risk", "--population", "2"], "--population"),
        (vec!["--method", "risk", "--confidence", "1.5"], "is not in [0, 1]"),
    ] {
        let o = pedrisk(&[&["optimize", "--out", out][..], &args[..]].concat());
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
        assert!(err.contains(want), "{args:?}: {err}");
    }
}

/// The Table I command on experiment 1 with a tiny GA: markdown, JSON with
/// the paper's numbers, and one fragment per cell that is a valid config.
#[test]
fn table_writes_markdown_json_and_valid_fragments() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().to_str().unwrap();
    let o = pedrisk(&["table", "--experiments", "1", "--population", "4", "--generations", "1", "--out", out]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let md = std::fs::read_to_string(dir.path().join("table.md")).unwrap();
    assert!(
        md.contains("| 1 Scene Object States | Plain |") && md.contains("| 1 Scene Object States | Hysteresis |"),
        "{md}"
    );
    assert!(md.contains("paper 86.78"), "{md}");
    let j: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.path().join("table.json")).unwrap()).unwrap();
    let cells = j["cells"].as_array().unwrap();
    assert_eq!(cells.len(), 6, "3 methods × plain, hysteresis");
    for c in cells {
        let iou = c["test_iou_tuned"].as_f64().unwrap();
        assert!((0.0..=1.0).contains(&iou) && c["paper_iou"].as_f64().unwrap() > 0.0, "{c}");
        let f = dir.path().join(format!(
            "tuned/exp1_{}_{}.toml",
            c["method"].as_str().unwrap(),
            c["variant"].as_str().unwrap()
        ));
        let check = pedrisk(&["config", "--check", f.to_str().unwrap()]);
        assert!(check.status.success(), "{}: {}", f.display(), String::from_utf8_lossy(&check.stderr));
    }
}

/// A generated corpus: `scenes --generate` writes the three splits,
/// `evaluate --scene-file DIR` reads one, and `optimize --corpus` chooses on
/// the validation split and reports the test split.
#[test]
fn generated_corpus_splits_evaluate_and_tune_with_a_validation_choice() {
    let dir = tempfile::tempdir().unwrap();
    let corpus = dir.path().join("corpus");
    let o = pedrisk(&["scenes", "--generate", "25", "--seed", "3", "--out", corpus.to_str().unwrap()]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let text = String::from_utf8(o.stdout).unwrap();
    assert!(text.contains("train 15, validation 5, test 5"), "{text}");
    let again = dir.path().join("again");
    let o = pedrisk(&["scenes", "--generate", "25", "--seed", "3", "--out", again.to_str().unwrap()]);
    assert!(o.status.success());
    let read = |d: &std::path::Path| std::fs::read(d.join("test/gen_3_00024.toml")).unwrap();
    assert_eq!(read(&corpus), read(&again), "same seed, same files");
    let o = pedrisk(&["evaluate", "--experiment", "1", "--scene-file", corpus.join("test").to_str().unwrap()]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(String::from_utf8(o.stdout).unwrap().contains("scene files (5)"));
    let out = dir.path().join("tuned.toml");
    let o = pedrisk(&[
        "optimize",
        "--method",
        "risk",
        "--variant",
        "hysteresis",
        "--population",
        "4",
        "--generations",
        "1",
        "--corpus",
        corpus.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let fragment = std::fs::read_to_string(&out).unwrap();
    assert!(fragment.contains("# validation split (5 scenes)"), "{fragment}");
    assert!(fragment.contains("test split (10 built-in and generated scenes)"), "{fragment}");
    let o = pedrisk(&["config", "--check", out.to_str().unwrap()]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    // The tuned table by the same protocol, searched by CMA-ES: every cell
    // chosen on validation, the tally of the test split consistent with the cells.
    let table = dir.path().join("table");
    let o = pedrisk(&[
        "table",
        "--experiments",
        "1",
        "--population",
        "4",
        "--generations",
        "1",
        "--search",
        "cmaes",
        "--corpus",
        corpus.to_str().unwrap(),
        "--out",
        table.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let j: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(table.join("table.json")).unwrap()).unwrap();
    assert_eq!((j["test_scene_count"].as_u64(), j["validation_scene_count"].as_u64()), (Some(10), Some(5)), "{j}");
    assert_eq!(j["ga"]["search"], "cmaes");
    let cells = j["cells"].as_array().unwrap();
    assert_eq!(cells.len(), 6);
    let (mut better, mut worse) = (0, 0);
    for c in cells {
        let (chosen, default) =
            (c["validation_iou_chosen"].as_f64().unwrap(), c["validation_iou_default"].as_f64().unwrap());
        assert!(chosen >= default, "the choice never scores below the defaults on validation: {c}");
        let (trained, train_default) =
            (c["train_iou_tuned"].as_f64().unwrap(), c["train_iou_default"].as_f64().unwrap());
        assert!(trained >= train_default, "the search starts from the defaults: {c}");
        let choice = c["validation_choice"].as_str().unwrap();
        let (tuned, at_default) = (c["test_iou_tuned"].as_f64().unwrap(), c["test_iou_default"].as_f64().unwrap());
        // The defaults (best outright, or a best that did not hold up in the
        // bootstrap: then the defaults' scores) or a best that did.
        if choice.starts_with("the defaults") {
            assert_eq!(tuned, at_default, "{c}");
            assert_eq!(chosen, default, "{c}");
            assert!(choice == "the defaults" || choice.contains("% of the resamples"), "{c}");
        } else {
            assert!(choice.contains("ahead in") && choice.ends_with("% of the resamples"), "{c}");
        }
        better += (tuned > at_default) as u64;
        worse += (tuned < at_default) as u64;
    }
    assert_eq!((j["cells_better"].as_u64(), j["cells_worse"].as_u64()), (Some(better), Some(worse)), "{j}");
    let md = std::fs::read_to_string(table.join("table.md")).unwrap();
    assert!(md.contains(&format!("better in {better} of 6 cells, worse in {worse}")), "{md}");
    // --generate without --out is refused by the parser; zero scenes by the command.
    assert!(!pedrisk(&["scenes", "--generate", "3"]).status.success());
    let o = pedrisk(&["scenes", "--generate", "0", "--out", dir.path().join("z").to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2));
}
