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
        seed: 7,
        ..Default::default()
    };
    let text = evaluate(&args).unwrap();
    assert!(text.contains("zara01") && text.contains("front_interaction_01") && text.contains("pooled"), "{text}");
}
