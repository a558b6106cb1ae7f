//! Experiment 1 on real human motion (../shared/data/pedestrians). Skipped
//! with a notice when the data is absent, except under CI.
#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    reason = "tests, benches and examples fail loudly on a broken invariant"
)]

mod common;

use pedrisk::commands::evaluate::{EvaluateArgs, evaluate};
use pedrisk_scenes::TrajectorySet;

#[test]
fn eth_ucy_and_citr_files_become_episodes() {
    let Some(data) = common::shared_data() else {
        return;
    };
    let ped = data.join("pedestrians");
    let zara = TrajectorySet::load(&ped.join("zara01.csv")).unwrap();
    assert_eq!(zara.segments.iter().map(|s| s.id).collect::<std::collections::BTreeSet<_>>().len(), 148);
    assert!(zara.users.len() > 100, "{} wearers", zara.users.len());
    let ep = zara.episode(0);
    assert!((ep.fps - 15.0).abs() < 1e-12);
    for f in &ep.frames {
        for o in &f.objects {
            assert!(o.p.is_finite() && o.v.is_finite());
            // Pedestrians, relative to a walking wearer: below 6 m/s.
            assert!(o.v.length() < 6.0, "{}", o.v);
        }
    }
    // students003 has one track with a 0.8 s gap: it is split, not bridged.
    let s3 = TrajectorySet::load(&ped.join("students003.csv")).unwrap();
    let ids = s3.segments.iter().map(|s| s.id).collect::<std::collections::BTreeSet<_>>();
    assert_eq!(s3.segments.len(), ids.len() + 1);
    let citr = TrajectorySet::load(&ped.join("citr/back_interaction_01.csv")).unwrap();
    assert!((citr.segments[0].dt - 1.0 / 29.97).abs() < 1e-4);
}

#[test]
fn evaluate_on_real_files_with_noise() {
    let Some(data) = common::shared_data() else {
        return;
    };
    let ped = data.join("pedestrians");
    let args = EvaluateArgs {
        trajectories: vec![ped.join("zara01.csv"), ped.join("citr/front_interaction_01.csv")],
        noise_sigma: 0.1,
        random: pedrisk::batch::Seed { seed: 7 },
        ..Default::default()
    };
    let text = evaluate(&args).unwrap();
    assert!(text.contains("zara01") && text.contains("front_interaction_01") && text.contains("pooled"), "{text}");
}

#[test]
fn predict_scores_every_scene_and_learned_is_below_constant_velocity() {
    let Some(data) = common::shared_data() else {
        return;
    };
    let args = pedrisk_lab::predict::PredictArgs {
        trajectories: vec![data.join("pedestrians")],
        out: None,
        save_model: None,
        neighbours: false,
        relative: false,
        run: Default::default(),
    };
    let text = pedrisk_lab::predict::predict(&args).unwrap();
    for scene in ["ETH", "HOTEL", "UNIV", "ZARA1", "ZARA2"] {
        assert!(text.lines().any(|l| l.starts_with(scene)), "{scene} missing:\n{text}");
    }
    // The mean row: ADE / FDE of constant velocity, constant turn, learned.
    let mean = text.lines().find(|l| l.starts_with("mean")).unwrap();
    let nums: Vec<f64> = mean.split(['|', '/']).skip(2).filter_map(|x| x.trim().parse().ok()).collect();
    assert_eq!(nums.len(), 8, "{mean}");
    let (cv_ade, learned_ade) = (nums[0], nums[4]);
    assert!(learned_ade < cv_ade, "learned {learned_ade} vs constant velocity {cv_ade}\n{text}");
    // Sane magnitudes for 4.8 s ahead on ETH/UCY.
    assert!((0.2..1.0).contains(&cv_ade), "{mean}");
}

/// `[risk] predictor`: the turn and learned predictors change the risk
/// model's warnings on real motion through the tracker, the learned one
/// from a file `predict --save-model` wrote (fitted on other scenes than
/// the one evaluated), and an absent model is a config error.
#[test]
fn risk_model_runs_each_predictor_on_real_motion() {
    let Some(data) = common::shared_data() else {
        return;
    };
    let ped = data.join("pedestrians");
    let dir = tempfile::tempdir().unwrap();
    let model = dir.path().join("ridge.json");
    let fit = pedrisk_lab::predict::PredictArgs {
        trajectories: vec![ped.join("seq_eth.csv"), ped.join("seq_hotel.csv")],
        out: None,
        save_model: Some(model.clone()),
        neighbours: false,
        relative: false,
        run: Default::default(),
    };
    let said = pedrisk_lab::predict::predict(&fit).unwrap();
    assert!(said.contains("fitted on ETH, HOTEL"), "{said}");
    let read = pedrisk_lab::predict::load_model(&model).unwrap();
    assert_eq!(read.trained_on, ["ETH", "HOTEL"]);
    // The same fit with neighbours (`--neighbours`): a larger model.
    let social = dir.path().join("social.json");
    let fit_social = pedrisk_lab::predict::PredictArgs {
        save_model: Some(social.clone()),
        neighbours: true,
        trajectories: fit.trajectories.clone(),
        out: None,
        relative: false,
        run: Default::default(),
    };
    assert!(pedrisk_lab::predict::predict(&fit_social).unwrap().contains("with neighbours fitted on ETH, HOTEL"));
    assert!(pedrisk_lab::predict::load_model(&social).unwrap().model.reads_neighbours());
    assert!(!read.model.reads_neighbours() && !read.relative);
    // And on paths relative to each wearer (`--relative`).
    let relative = dir.path().join("relative.json");
    let fit_relative = pedrisk_lab::predict::PredictArgs {
        save_model: Some(relative.clone()),
        neighbours: false,
        relative: true,
        ..fit
    };
    let said = pedrisk_lab::predict::predict(&fit_relative).unwrap();
    assert!(said.contains("on relative paths fitted on ETH, HOTEL") && said.starts_with("paths relative"), "{said}");
    let read_relative = pedrisk_lab::predict::load_model(&relative).unwrap();
    assert!(read_relative.relative && !read_relative.model.reads_neighbours());
    let run_with = |predictor: &str, model: &str| {
        let config = dir.path().join(format!("{predictor}_{model}.toml"));
        std::fs::write(&config, format!("[risk]\npredictor = \"{predictor}\"\n[predictor]\nmodel = \"{model}\"\n"))
            .unwrap();
        let args = EvaluateArgs {
            trajectories: vec![ped.join("zara01.csv")],
            noise_sigma: 0.1,
            no_jpdaf: true,
            run: pedrisk_lab::batch::RunSetup { config: Some(config), ..Default::default() },
            ..Default::default()
        };
        evaluate(&args).unwrap()
    };
    let run = |predictor: &str| run_with(predictor, "ridge.json");
    let (linear, turn, learned) = (run("linear"), run("turn"), run("learned"));
    assert_ne!(linear, turn, "the turn predictor changed nothing");
    assert_ne!(linear, learned, "the learned predictor changed nothing");
    assert_eq!(learned, run("learned"), "not deterministic");
    let with_neighbours = run_with("learned", "social.json");
    assert_ne!(with_neighbours, learned, "the neighbours changed nothing");
    assert_eq!(with_neighbours, run_with("learned", "social.json"), "not deterministic");
    assert_ne!(run_with("learned", "relative.json"), learned, "the relative fit changed nothing");
    // Without a model file the learned predictor is refused, naming the key.
    let bad = dir.path().join("bad.toml");
    std::fs::write(&bad, "[risk]\npredictor = \"learned\"\n").unwrap();
    let err = pedrisk_lab::config::Config::load(&bad).unwrap_err().to_string();
    assert!(err.contains("predictor.model") || err.contains("[predictor] model"), "{err}");
}

/// Risk + Hysteresis IoU of the row of `label` in `evaluate`'s table.
fn risk_hysteresis(text: &str, label: &str) -> f64 {
    let row = text.lines().find(|l| l.starts_with(label)).unwrap_or_else(|| panic!("no row {label}: {text}"));
    let block = row.split('|').nth(2).unwrap();
    block.split_whitespace().next().unwrap().trim_end_matches('*').parse().unwrap()
}

#[test]
fn oracle_paths_bound_the_predictors_and_need_true_states() {
    let Some(data) = common::shared_data() else {
        return;
    };
    let files = vec![data.join("pedestrians/zara01.csv")];
    let run = |oracle_paths: bool| {
        evaluate(&EvaluateArgs { trajectories: files.clone(), oracle_paths, ..Default::default() }).unwrap()
    };
    let (linear, oracle) = (run(false), run(true));
    let (l, o) = (risk_hysteresis(&linear, "1 zara01"), risk_hysteresis(&oracle, "1 zara01"));
    // Measured 63.69 → 71.05 pooled over ETH/UCY; on zara01 a few points.
    assert!(o > l + 2.0, "the true future paths are worth {l} → {o} only");
    let refused =
        evaluate(&EvaluateArgs { trajectories: files, oracle_paths: true, noise_sigma: 0.1, ..Default::default() })
            .unwrap_err()
            .to_string();
    assert!(refused.contains("--oracle-paths"), "{refused}");
}
