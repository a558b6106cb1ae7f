//! The Assess stage: the risk model alone (50 objects × 30 prediction
//! steps, the budget case) and the three method systems together
//! through bevy_ecs on one thread.
#![allow(missing_docs, reason = "criterion_group! generates undocumented functions")]
#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    reason = "tests, benches and examples fail loudly on a broken invariant"
)]

use std::hint::black_box;

use bevy_app::Update;
use bevy_ecs::prelude::*;
use criterion::{Criterion, criterion_group, criterion_main};
use glam::DMat2;
use pedrisk_components::{ObjectState, PosVelCovariance, RiskParams, TrackId, Uncertainty};
use pedrisk_systems::assess::risk::{RiskScratch, assess_all};

/// 50 walkers spread over a 12 m × 10 m patch ahead, moving in varied
/// directions at walking speed, deterministic.
fn objects(n: usize) -> Vec<ObjectState> {
    (0..n)
        .map(|i| {
            let a = i as f64 * 2.399_963; // golden angle
            let r = 1.0 + (i as f64 * 0.37) % 11.0;
            let heading = a * 1.7;
            ObjectState::new(r * a.cos().abs(), r * a.sin(), 1.3 * heading.cos(), 1.3 * heading.sin())
        })
        .collect()
}

fn risk_model(c: &mut Criterion) {
    let params = RiskParams { horizon_s: 3.0, interval_s: 0.1, ..RiskParams::default() };
    assert_eq!(params.steps(), 30);
    let mut scratch = RiskScratch::default();
    scratch.states = objects(50);
    assess_all(&params, &mut scratch); // warm the buffers
    c.bench_function("assess/risk_model_50x30", |b| {
        b.iter(|| {
            assess_all(black_box(&params), &mut scratch);
            black_box(&scratch.risks);
        })
    });
    // The same objects with a Kalman-like covariance each and
    // `uncertainty = "track"`: the general 2×2 overlap at every step.
    let track = RiskParams { uncertainty: Uncertainty::Track, ..params };
    scratch.covariances = (0..50)
        .map(|i| {
            let s = 0.01 + 0.002 * i as f64;
            Some(PosVelCovariance {
                pp: DMat2::from_cols_array(&[s, 0.2 * s, 0.2 * s, s]),
                pv: DMat2::from_diagonal(glam::DVec2::splat(0.5 * s)),
                vv: DMat2::from_diagonal(glam::DVec2::splat(10.0 * s)),
            })
        })
        .collect();
    // `collision = "disk"` on the fixed growth: three error functions per
    // step instead of one `exp`.
    let disk = RiskParams { collision: pedrisk_components::CollisionTerm::Disk, ..params };
    assess_all(&disk, &mut scratch);
    c.bench_function("assess/risk_model_50x30_disk", |b| {
        b.iter(|| {
            assess_all(black_box(&disk), &mut scratch);
            black_box(&scratch.risks);
        })
    });
    assess_all(&track, &mut scratch);
    c.bench_function("assess/risk_model_50x30_track_covariance", |b| {
        b.iter(|| {
            assess_all(black_box(&track), &mut scratch);
            black_box(&scratch.risks);
        })
    });
    // `predictor = "turn"`: every object on a bent path (the turn
    // predictor's, from a window turning 0.1 rad per step), the mean and
    // the growth's direction read off the path at each step; with the
    // track covariance too.
    use pedrisk_systems::predict::{OBSERVED, STEP_S, bent_path, constant_turn};
    scratch.paths = scratch
        .states
        .iter()
        .map(|st| {
            let mut step = -st.v * STEP_S;
            let mut p = st.p;
            let mut obs = [p; OBSERVED];
            for o in obs.iter_mut().rev().skip(1) {
                step = glam::DVec2::from_angle(-0.1).rotate(step);
                p += step;
                *o = p;
            }
            Some(bent_path(&constant_turn(&obs, 0.0), &obs, st.p, st.v))
        })
        .collect();
    let turn = RiskParams { predictor: pedrisk_components::PathPredictor::Turn, ..track };
    assess_all(&turn, &mut scratch);
    c.bench_function("assess/risk_model_50x30_turn_path_track_covariance", |b| {
        b.iter(|| {
            assess_all(black_box(&turn), &mut scratch);
            black_box(&scratch.risks);
        })
    });
    scratch.paths.clear();
}

/// The predictors on one observed window: constant velocity, constant turn
/// and the learned ridge models (weights of the right size; their values do
/// not change the cost), the one with neighbours among 50 walkers (the
/// nearest two of them read).
fn predictors(c: &mut Criterion) {
    use pedrisk_systems::predict::{FEATURES, LinearModel, Neighbour, OBSERVED, OUTPUTS, Predictor, SOCIAL_FEATURES};
    let obs: [glam::DVec2; OBSERVED] = std::array::from_fn(|k| glam::DVec2::new(0.5 * k as f64, 0.02 * (k * k) as f64));
    let weights = |n: usize| (0..n * OUTPUTS).map(|i| (i as f64 * 0.37).sin() * 0.01).collect();
    let learned = LinearModel { weights: weights(FEATURES) };
    let social = LinearModel { weights: weights(SOCIAL_FEATURES) };
    let walkers: Vec<Neighbour> = objects(50).iter().map(|s| Neighbour { p: s.p, v: s.v }).collect();
    for (name, p) in [
        ("constant_velocity", Predictor::ConstantVelocity),
        ("constant_turn", Predictor::ConstantTurn { damping: 0.8 }),
        ("learned", Predictor::Learned(learned)),
        ("learned_neighbours", Predictor::Learned(social)),
    ] {
        c.bench_function(&format!("predict/{name}_one_object"), |b| {
            b.iter(|| black_box(p.predict_among(black_box(&obs), black_box(&walkers))))
        });
    }
}

fn assess_stage(c: &mut Criterion) {
    let mut app = pedrisk::engine_app(&pedrisk::Config::default(), None);
    for (i, st) in objects(50).into_iter().enumerate() {
        app.world_mut().spawn((TrackId(i as u32), st));
    }
    // Only the Assess and Warn stages have work here (no source, no truth).
    app.update();
    c.bench_function("assess/schedule_50_objects_all_methods_and_hysteresis", |b| {
        b.iter(|| app.world_mut().run_schedule(Update))
    });
    let mut world = World::new();
    world.insert_resource(RiskParams::default());
    world.insert_resource(pedrisk_components::DistanceParams::default());
    world.insert_resource(pedrisk_components::TtcParams::default());
    world.init_resource::<RiskScratch>();
    world.init_resource::<pedrisk_components::FrameClock>();
    world.init_resource::<pedrisk_components::EgoHeading>();
    for (i, st) in objects(50).into_iter().enumerate() {
        world.spawn((TrackId(i as u32), st));
    }
    let mut schedule = Schedule::default();
    schedule.set_executor(bevy_ecs::schedule::SingleThreadedExecutor::new());
    schedule.add_systems((
        pedrisk_systems::assess::assess_distance,
        pedrisk_systems::assess::assess_ttc,
        pedrisk_systems::assess::assess_risk,
    ));
    schedule.run(&mut world);
    c.bench_function("assess/systems_50_objects_3_methods", |b| b.iter(|| schedule.run(&mut world)));
}

criterion_group!(benches, risk_model, predictors, assess_stage);
criterion_main!(benches);
