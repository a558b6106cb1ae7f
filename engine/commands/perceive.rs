//! `pedrisk perceive`: one simulated frame through fusion, ground and
//! clustering, with the cloud written out so that an independent tool
//! (Open3D, `scripts/check_open3d.py`) can fit the same plane and count the
//! same clusters, and with our per-step times for the comparison.

use std::path::Path;
use std::time::Instant;

use clap::Args;
use glam::Vec3;
use pedrisk_scenes::sim::{SimFrame, Simulator};
use pedrisk_systems::perception::cluster::{ClusterScratch, cluster_points};
use pedrisk_systems::perception::fusion::{FuseScratch, VoxelGrid, deproject_into, fuse_image};
use pedrisk_systems::perception::ground::{GroundScratch, PointClass, classify, fit_ground};
use serde_json::json;

use crate::commands::simulate::{SimOptions, busiest_frame};
use crate::error::EngineError;
use crate::inputs::load_scene;

#[derive(Args, Debug)]
pub struct PerceiveArgs {
    /// A built-in scene name or a scene file.
    pub scene: String,
    /// The frame (default: the first with the most objects in view).
    #[arg(long)]
    pub frame: Option<usize>,
    #[command(flatten)]
    pub output: pedrisk_lab::batch::OutDir,
    #[command(flatten)]
    pub sim: SimOptions,
    /// Timed repetitions; the medians are reported.
    #[arg(long, default_value_t = 31, value_parser = clap::value_parser!(u32).range(1..=10_000))]
    pub repeats: u32,
}

fn write_f32(path: &Path, points: &[Vec3]) -> Result<(), EngineError> {
    let bytes: Vec<u8> = points.iter().flat_map(|p| p.to_array()).flat_map(f32::to_le_bytes).collect();
    Ok(pedrisk_output::write_atomic(path, &bytes)?)
}

fn median_ms(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2] * 1e3
}

#[allow(clippy::expect_used, reason = "invariants: json values serialize")]
pub fn perceive(args: &PerceiveArgs) -> Result<String, EngineError> {
    let config = args.sim.load_config()?;
    let scene = load_scene(&args.scene)?;
    let mut sim = Simulator::new(scene, config.sim.clone(), args.sim.random.seed)?;
    let f = args.frame.unwrap_or_else(|| busiest_frame(&sim));
    if f >= sim.frames() {
        return Err(EngineError::Usage(format!("perceive: frame {f} is past the scene's {} frames", sim.frames())));
    }
    let mut frame = SimFrame::default();
    sim.render_frame(f, &mut frame);
    let k = sim.config.rig.intrinsics();
    let models: Vec<_> = sim.ego_from_camera().iter().map(|e| k.millimetre_camera(*e)).collect();
    let p = &config.perception;
    let range = (p.min_depth_m, p.max_depth_m);
    let run_dir = crate::batch::begin_run_dir(
        &args.output.out,
        args.output.force,
        "perceive",
        vec![args.scene.clone()],
        &config,
    )?;
    let mut full = Vec::new();
    for (m, d) in models.iter().zip(&frame.depth) {
        deproject_into(m, d, 1, range, &mut full);
    }
    write_f32(&args.output.out.join("cloud_full.f32"), &full)?;
    // The same steps as the Fuse, Segment and Cluster systems on one frame
    // (no IMU levelling: a single frame in the vest frame).
    let (mut grid, mut voxels, mut objects) = (VoxelGrid::default(), Vec::new(), Vec::new());
    let mut fs = FuseScratch::default();
    let mut gs = GroundScratch::default();
    let (mut cs, mut clusters) = (ClusterScratch::default(), Vec::new());
    let (mut t_fuse, mut t_ground, mut t_cluster) = (Vec::new(), Vec::new(), Vec::new());
    let mut plane = None;
    let sampling = pedrisk_systems::perception::fusion::FuseSampling {
        stride: p.pixel_stride,
        samples_per_voxel: p.samples_per_voxel,
        voxel_m: p.voxel_m,
    };
    for _ in 0..args.repeats {
        let t0 = Instant::now();
        voxels.clear();
        grid.begin(p.voxel_m, full.len() / p.pixel_stride.pow(2) / 3);
        for (m, d) in models.iter().zip(&frame.depth) {
            fuse_image(m, d, sampling, range, glam::Quat::IDENTITY, &mut grid, &mut fs);
        }
        grid.finish_into(&mut voxels);
        let t1 = Instant::now();
        plane = fit_ground(&voxels, Vec3::Z, None, &p.ground, f as u64, &mut gs);
        objects.clear();
        if let Some(pl) = plane {
            objects.extend(voxels.iter().copied().filter(|q| classify(*q, &pl, &p.ground) == PointClass::Object));
        }
        let t2 = Instant::now();
        cluster_points(&objects, &p.cluster, &mut cs, &mut clusters);
        let t3 = Instant::now();
        t_fuse.push((t1 - t0).as_secs_f64());
        t_ground.push((t2 - t1).as_secs_f64());
        t_cluster.push((t3 - t2).as_secs_f64());
    }
    write_f32(&args.output.out.join("cloud_voxels.f32"), &voxels)?;
    // Static structure among the clusters, as the Cluster stage finds it
    // on a first frame (no segments of an earlier frame to continue).
    let (mut segments, mut absorbed) = (Vec::new(), Vec::new());
    let mut ss = pedrisk_systems::perception::structure::StructureScratch::default();
    pedrisk_systems::perception::structure::find_segments(
        &clusters,
        &p.structure,
        0.0,
        &mut ss,
        &mut segments,
        &mut absorbed,
    );
    let (fuse, ground, cluster) = (median_ms(t_fuse), median_ms(t_ground), median_ms(t_cluster));
    let value = json!({
        "scene": sim.scene.name,
        "frame": f,
        "noise": format!("{:?}", config.sim.depth.profile).to_lowercase(),
        "points_full": full.len(),
        "points_voxels": voxels.len(),
        "object_points": objects.len(),
        "plane": plane.map(|pl| json!({"normal": pl.normal.to_array(), "d": pl.d})),
        "clusters": clusters.iter().zip(&absorbed).map(|(c, &structure)| json!({
            "centroid": c.centroid.to_array(), "points": c.points, "extent_m": c.extent_m(),
            "structure": structure,
        })).collect::<Vec<_>>(),
        "segments": segments.iter().map(|g| json!({
            "a": g.a.to_array(), "b": g.b.to_array(), "nearest": g.nearest.to_array(),
            "pieces": g.pieces, "points": g.points,
        })).collect::<Vec<_>>(),
        "params": {
            "pixel_stride": p.pixel_stride, "voxel_m": p.voxel_m, "inlier_m": p.ground.inlier_m,
            "ground_band_m": p.ground.ground_band_m, "max_height_m": p.ground.max_height_m,
            "cluster_voxel_m": p.cluster.voxel_m, "cluster_min_points": p.cluster.min_points,
        },
        "timing_ms": {"fuse": fuse, "ground": ground, "cluster": cluster, "total": fuse + ground + cluster,
                      "repeats": args.repeats},
    });
    let path = args.output.out.join("perception.json");
    let text = serde_json::to_string_pretty(&value).expect("json values serialize");
    pedrisk_output::write_atomic(&path, (text + "\n").as_bytes())?;
    run_dir.finish()?;
    Ok(format!(
        "{} frame {f}: {} points ({} after the voxel grid), ground {}, {} clusters, {} structure segments\n\
         median of {}: fuse {fuse:.2} ms, ground {ground:.2} ms, clusters {cluster:.2} ms, total {:.2} ms (one thread)\n{}\n",
        sim.scene.name,
        full.len(),
        voxels.len(),
        plane.map_or("none".to_string(), |pl| format!("n = {:.4?}, d = {:.3} m", pl.normal.to_array(), pl.d)),
        clusters.len(),
        segments.len(),
        args.repeats,
        fuse + ground + cluster,
        path.display()
    ))
}
