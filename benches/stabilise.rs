//! The Stabilise stage's particle filter + JPDA on one core: 10 tracks ×
//! 500 particles with 15 detections per frame (10 near the tracks, 5
//! clutter), the budget of 1 ms per frame. The tracks are warmed up
//! on the walkers alone, then one frame with clutter is timed (births of
//! the 5 clutter tracks included). Then the steady state of a run with
//! clutter all along, where some clutter tracks live (more than 10
//! tracks), and the Kalman tracker on the same detections for scale.
#![allow(missing_docs, reason = "criterion_group! generates undocumented functions")]
#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    reason = "tests, benches and examples fail loudly on a broken invariant"
)]

use criterion::{BatchSize, Criterion, criterion_group, criterion_main};
use glam::DVec2;
use pedrisk_systems::pf::{ParticleParams, ParticleTracker};
use pedrisk_systems::track::{Tracker, TrackerParams};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal, Uniform};

const DT: f64 = 1.0 / 15.0;

/// Frames of detections: 10 walkers on straight lines (spread over the
/// 1–8 m × ±4 m patch ahead, 5 cm noise), plus 5 clutter points per frame
/// over the same patch.
fn frames(n: usize) -> Vec<Vec<DVec2>> {
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let noise = Normal::new(0.0, 0.05).unwrap();
    let patch = Uniform::new(0.0, 1.0).unwrap();
    let walkers: Vec<(DVec2, DVec2)> = (0..10)
        .map(|i| {
            let a = i as f64 * 2.399_963;
            let p = DVec2::new(1.5 + (i as f64 * 0.7) % 6.5, -4.0 + (i as f64 * 1.7) % 8.0);
            (p, DVec2::from_angle(a) * 1.2)
        })
        .collect();
    (0..n)
        .map(|f| {
            let t = f as f64 * DT;
            let mut z: Vec<DVec2> = walkers
                .iter()
                .map(|(p, v)| *p + *v * t + DVec2::new(noise.sample(&mut rng), noise.sample(&mut rng)))
                .collect();
            z.extend(
                (0..5).map(|_| DVec2::new(1.0 + 7.0 * patch.sample(&mut rng), -4.0 + 8.0 * patch.sample(&mut rng))),
            );
            z
        })
        .collect()
}

fn stabilise(c: &mut Criterion) {
    let data = frames(600);
    let params = ParticleParams { particles: 500, ..ParticleParams::default() };
    let mut ten = ParticleTracker::new(params);
    for z in &data[..30] {
        ten.step(DT, &z[..10]);
    }
    assert_eq!((ten.tracks.len(), ten.confirmed().count()), (10, 10));
    c.bench_function("stabilise/particle_jpda_10_tracks_500_particles_15_detections", |b| {
        b.iter_batched_ref(|| ten.clone(), |pf| pf.step(DT, &data[30]), BatchSize::LargeInput)
    });
    let mut pf = ParticleTracker::new(params);
    for z in &data[..30] {
        pf.step(DT, z);
    }
    let (tracks, confirmed) = (pf.tracks.len(), pf.confirmed().count());
    // Every sample steps the same warmed-up state by the same frame (the
    // copy is set-up, not timed), so the figure is one steady-state frame.
    c.bench_function("stabilise/particle_jpda_with_clutter_all_along", |b| {
        b.iter_batched_ref(|| pf.clone(), |pf| pf.step(DT, &data[30]), BatchSize::LargeInput)
    });
    eprintln!("particle filter: {tracks} tracks ({confirmed} confirmed) before the timed frame");
    let mut kf = Tracker::new(TrackerParams::default());
    let mut f = 0;
    c.bench_function("stabilise/kalman_same_detections", |b| {
        b.iter(|| {
            kf.step(DT, &data[f % data.len()]);
            f += 1;
        })
    });
}

criterion_group!(benches, stabilise);
criterion_main!(benches);
