//! Perception on one thread: deprojection + fusion + voxel grid, ground,
//! and clustering of one simulated 3 × 480×848 frame (`realsense` noise,
//! the crowd scene at 3 s), against the budget of 4 ms for the three.

use criterion::{Criterion, criterion_group, criterion_main};
use pedrisk_scenes::catalogue::builtin_scene;
use pedrisk_scenes::sim::render::DepthNoise;
use pedrisk_scenes::sim::{SimConfig, SimFrame, Simulator};
use pedrisk_systems::perception::cluster::{ClusterParams, ClusterScratch, cluster_points};
use pedrisk_systems::perception::fusion::{VoxelScratch, deproject_into, voxel_downsample};
use pedrisk_systems::perception::ground::{PointClass, classify, fit_ground};
use pedrisk_systems::perception::stage::PerceptionParams;

fn perception(c: &mut Criterion) {
    let cfg = SimConfig { depth: DepthNoise::realsense(), ..SimConfig::default() };
    let mut sim = Simulator::new(builtin_scene("crowd").unwrap().unwrap(), cfg, 1).unwrap();
    let mut frame = SimFrame::default();
    sim.render_cameras(45, &mut frame);
    let k = sim.config.rig.intrinsics();
    let models: Vec<_> = sim.ego_from_camera().iter().map(|e| k.depth_camera(*e)).collect();
    let p = PerceptionParams::default();
    let (mut pts, mut objects, mut clusters) = (Vec::new(), Vec::new(), Vec::new());
    let (mut vs, mut cs) = (VoxelScratch::default(), ClusterScratch::default());
    let raw: usize = models
        .iter()
        .zip(&frame.depth)
        .map(|(m, d)| deproject_into(m, d, p.pixel_stride, (p.min_depth_m, p.max_depth_m), &mut Vec::new()))
        .sum();
    // These functions are sequential: one thread by construction.
    {
        c.bench_function("perception/deproject_3x480x848_stride3", |b| {
            b.iter(|| {
                pts.clear();
                for (m, d) in models.iter().zip(&frame.depth) {
                    deproject_into(m, d, p.pixel_stride, (p.min_depth_m, p.max_depth_m), &mut pts);
                }
            })
        });
        c.bench_function("perception/fuse_3x480x848_stride3_voxel5cm", |b| {
            b.iter(|| {
                pts.clear();
                for (m, d) in models.iter().zip(&frame.depth) {
                    deproject_into(m, d, p.pixel_stride, (p.min_depth_m, p.max_depth_m), &mut pts);
                }
                voxel_downsample(&mut pts, p.voxel_m, &mut vs);
            })
        });
        c.bench_function("perception/ground_ransac_and_classify", |b| {
            b.iter(|| {
                let plane = fit_ground(&pts, glam::Vec3::Z, None, &p.ground, 1).unwrap();
                objects.clear();
                objects.extend(pts.iter().copied().filter(|q| classify(*q, &plane, &p.ground) == PointClass::Object));
            })
        });
        c.bench_function("perception/cluster_voxel_components", |b| {
            b.iter(|| cluster_points(&objects, &ClusterParams::default(), &mut cs, &mut clusters))
        });
    }
    eprintln!(
        "cloud: {raw} deprojected, {} points after the voxel grid, {} object points, {} clusters",
        pts.len(),
        objects.len(),
        clusters.len()
    );
}

criterion_group!(benches, perception);
criterion_main!(benches);
