//! Perception on one thread, on simulated 3 × 480×848 frames (`realsense`
//! noise, the crowd scene): each stage on its own, then the Fuse, Segment
//! and Cluster systems as one schedule (the 4 ms budget) and with
//! the Track system too (5 ms). Every bench prepares its own input, so any
//! one can be run alone (`cargo bench --bench perception -- cluster`).
#![allow(missing_docs, reason = "criterion_group! generates undocumented functions")]
#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    reason = "tests, benches and examples fail loudly on a broken invariant"
)]

use bevy_ecs::prelude::*;
use bevy_ecs::schedule::SingleThreadedExecutor;
use criterion::{Criterion, criterion_group, criterion_main};
use pedrisk_components::FrameClock;
use pedrisk_components::perception::{
    Degraded, DepthFrames, DepthImageIn, Detections, ImuSamples, SceneCloud, Segmentation,
};
use pedrisk_scenes::sim::{SimFrame, Simulator};
use pedrisk_systems::perception::cluster::{ClusterParams, ClusterScratch, cluster_points};
use pedrisk_systems::perception::fusion::{FuseScratch, VoxelGrid, deproject_into, fuse_image, voxel_downsample};
use pedrisk_systems::perception::ground::{GroundScratch, PointClass, classify, fit_ground};
use pedrisk_systems::perception::stage::{
    ClusterSet, FuseBuffers, GroundEstimate, PerceptionParams, TrackEntityOrder, TrackStage, VestMotion, detect, fuse,
    segment, start_filters, track,
};

mod common;
use common::rendered_crowd as rendered;

fn stages(c: &mut Criterion) {
    let (sim, frames) = rendered();
    let frame = &frames[15];
    let k = sim.config.rig.intrinsics();
    let models: Vec<_> = sim.ego_from_camera().iter().map(|e| k.millimetre_camera(*e)).collect();
    let p = PerceptionParams::default();
    let range = (p.min_depth_m, p.max_depth_m);
    let mut pts = Vec::new();
    let mut grid = VoxelGrid::default();
    for (m, d) in models.iter().zip(&frame.depth) {
        deproject_into(m, d, p.pixel_stride, range, &mut pts);
    }
    let raw = pts.len();
    voxel_downsample(&mut pts, p.voxel_m, &mut grid);
    let mut gs = GroundScratch::default();
    let plane = fit_ground(&pts, glam::Vec3::Z, None, &p.ground, 1, &mut gs).unwrap();
    let objects: Vec<_> =
        pts.iter().copied().filter(|q| classify(*q, &plane, &p.ground) == PointClass::Object).collect();
    let (mut cs, mut clusters) = (ClusterScratch::default(), Vec::new());
    cluster_points(&objects, &ClusterParams::default(), &mut cs, &mut clusters);
    eprintln!(
        "cloud: {raw} deprojected, {} voxels, {} object points, {} clusters",
        pts.len(),
        objects.len(),
        clusters.len()
    );
    let mut buf = Vec::new();
    let mut fs = FuseScratch::default();
    c.bench_function("perception/deproject_3x480x848_stride3", |b| {
        b.iter(|| {
            buf.clear();
            for (m, d) in models.iter().zip(&frame.depth) {
                deproject_into(m, d, p.pixel_stride, range, &mut buf);
            }
        })
    });
    let sampling = pedrisk_systems::perception::fusion::FuseSampling {
        stride: p.pixel_stride,
        samples_per_voxel: p.samples_per_voxel,
        voxel_m: p.voxel_m,
    };
    c.bench_function("perception/deproject_and_voxel_grid_5cm", |b| {
        b.iter(|| {
            buf.clear();
            grid.begin(p.voxel_m, raw / 3);
            for (m, d) in models.iter().zip(&frame.depth) {
                fuse_image(m, d, sampling, range, glam::Quat::IDENTITY, &mut grid, &mut fs);
            }
            grid.finish_into(&mut buf);
        })
    });
    let mut obj = Vec::new();
    c.bench_function("perception/ground_ransac_and_classify", |b| {
        b.iter(|| {
            let plane = fit_ground(&pts, glam::Vec3::Z, Some(plane), &p.ground, 1, &mut gs).unwrap();
            obj.clear();
            obj.extend(pts.iter().copied().filter(|q| classify(*q, &plane, &p.ground) == PointClass::Object));
        })
    });
    c.bench_function("perception/cluster_voxel_components", |b| {
        b.iter(|| cluster_points(&objects, &ClusterParams::default(), &mut cs, &mut clusters))
    });
}

/// A world holding the perception resources and one frame's inputs.
fn world_with(sim: &Simulator) -> World {
    let mut world = World::new();
    world.insert_resource(PerceptionParams::default());
    world.init_resource::<VestMotion>();
    world.init_resource::<GroundEstimate>();
    world.init_resource::<FuseBuffers>();
    world.init_resource::<ClusterSet>();
    world.init_resource::<TrackStage>();
    world.init_resource::<TrackEntityOrder>();
    world.init_resource::<pedrisk_systems::perception::stage::Stabiliser>();
    world.init_resource::<SceneCloud>();
    world.init_resource::<Detections>();
    world.init_resource::<Degraded>();
    world.insert_resource(Segmentation::Clusters);
    world.init_resource::<ImuSamples>();
    world.init_resource::<FrameClock>();
    world.init_resource::<pedrisk_components::EgoHeading>();
    let k = sim.config.rig.intrinsics();
    world.insert_resource(DepthFrames {
        cameras: sim
            .ego_from_camera()
            .iter()
            .map(|e| DepthImageIn { model: Some(k.millimetre_camera(*e)), present: true, ..Default::default() })
            .collect(),
        imu_camera: sim.config.rig.cameras.iter().position(|c| c.imu),
    });
    world
}

/// Runs `schedule` on the frames in a loop, time and IMU clock running on.
fn run_frames(c: &mut Criterion, name: &str, mut schedule: Schedule) {
    let (sim, mut frames) = rendered();
    let mut world = world_with(&sim);
    let dt = 1.0 / sim.config.rig.fps as f64;
    let period = frames.len() as f64 * dt;
    let mut n = 0usize;
    // Warm up the attitude filter (it levels over 2.2 s) and the tracks.
    let mut step = |world: &mut World, frames: &mut Vec<SimFrame>| {
        let i = n % frames.len();
        let lap = (n / frames.len()) as f64 * period;
        let f = &mut frames[i];
        {
            let mut dfs = world.resource_mut::<DepthFrames>();
            for (cam, d) in dfs.cameras.iter_mut().zip(f.depth.iter_mut()) {
                std::mem::swap(&mut cam.depth, d);
            }
        }
        world.resource_mut::<ImuSamples>().samples.clear();
        let imu: Vec<_> = f.imu.iter().map(|s| (s.t_s + lap, s.gyro, s.accel)).collect();
        world.resource_mut::<ImuSamples>().samples.extend(imu);
        *world.resource_mut::<FrameClock>() =
            FrameClock { index: n as u64, t_ns: ((n as f64 * dt) * 1e9) as u64, dt_s: dt };
        schedule.run(world);
        let mut dfs = world.resource_mut::<DepthFrames>();
        for (cam, d) in dfs.cameras.iter_mut().zip(f.depth.iter_mut()) {
            std::mem::swap(&mut cam.depth, d);
        }
        n += 1;
    };
    for _ in 0..60 {
        step(&mut world, &mut frames);
    }
    c.bench_function(name, |b| b.iter(|| step(&mut world, &mut frames)));
    let d = world.resource::<Detections>().positions.len();
    eprintln!("{name}: {d} detections in the last frame, {:?}", world.resource::<Degraded>());
}

fn schedules(c: &mut Criterion) {
    let mut perception = Schedule::default();
    perception.set_executor(SingleThreadedExecutor::new());
    perception.add_systems((start_filters.run_if(resource_changed::<PerceptionParams>), fuse, segment, detect).chain());
    run_frames(c, "perception/frame_fuse_segment_cluster", perception);
    let mut with_tracking = Schedule::default();
    with_tracking.set_executor(SingleThreadedExecutor::new());
    with_tracking.add_systems(
        (start_filters.run_if(resource_changed::<PerceptionParams>), fuse, segment, detect, track).chain(),
    );
    run_frames(c, "perception/frame_with_tracking", with_tracking);
}

criterion_group!(benches, stages, schedules);
criterion_main!(benches);
