//! Perception building blocks on simulator output: fusion of the three
//! cameras and the ground plane under the `realsense` profile, and a step
//! down reported as a hole.
#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    reason = "tests, benches and examples fail loudly on a broken invariant"
)]

mod common;

use glam::Vec3;
use pedrisk_scenes::catalogue::builtin_scene;
use pedrisk_scenes::sim::render::DepthNoise;
use pedrisk_scenes::sim::{SimConfig, SimFrame, Simulator};
use pedrisk_systems::perception::cluster::{Cluster, ClusterParams, ClusterScratch, cluster_points};
use pedrisk_systems::perception::fusion::{VoxelGrid, deproject_into, voxel_downsample};
use pedrisk_systems::perception::ground::{GroundParams, GroundScratch, PointClass, classify, fit_ground};

/// Clusters of the object points of a vest-frame cloud, in the walking
/// (ego) frame of the ground truth via the true vest pose.
fn clusters(sim: &Simulator, f: usize, pts: &[Vec3]) -> Option<Vec<Cluster>> {
    let plane = fit_ground(pts, Vec3::Z, None, &GroundParams::default(), 1, &mut GroundScratch::default())?;
    let ego_from_vest = sim.body().ego_from_vest(f as f64 / 15.0);
    let to_ego = pedrisk_scenes::sim::pose_affine(&ego_from_vest);
    let objects: Vec<Vec3> = pts
        .iter()
        .filter(|p| classify(**p, &plane, &GroundParams::default()) == PointClass::Object)
        .map(|p| to_ego.transform_point3(*p))
        .collect();
    let mut out = Vec::new();
    cluster_points(&objects, &ClusterParams::default(), &mut ClusterScratch::default(), &mut out);
    Some(out)
}

/// Frame `f` of a built-in scene as one cloud in the vest frame (the
/// cameras' nominal extrinsics), voxel-downsampled at 5 cm.
fn cloud(scene: &str, f: usize) -> (Simulator, Vec<Vec3>) {
    cloud_of(builtin_scene(scene).unwrap().unwrap(), f)
}

fn cloud_with_labels(scene: &str, f: usize) -> (Simulator, Vec<Vec3>, Vec<u16>) {
    let (sim, pts, frame) = render(builtin_scene(scene).unwrap().unwrap(), f);
    (sim, pts, frame.labels.concat())
}

fn cloud_of(scene: pedrisk_scenes::Scene, f: usize) -> (Simulator, Vec<Vec3>) {
    let (sim, pts, _) = render(scene, f);
    (sim, pts)
}

fn render(scene: pedrisk_scenes::Scene, f: usize) -> (Simulator, Vec<Vec3>, SimFrame) {
    let cfg = SimConfig { depth: DepthNoise::realsense(), ..SimConfig::default() };
    let mut sim = Simulator::new(scene, cfg, 7).unwrap();
    let mut frame = SimFrame::default();
    sim.render_cameras(f, &mut frame);
    let k = sim.config.rig.intrinsics();
    let mut pts = Vec::new();
    for (c, depth) in frame.depth.iter().enumerate() {
        let cam = k.millimetre_camera(sim.ego_from_camera()[c]);
        deproject_into(&cam, depth, 2, (0.2, 10.0), &mut pts);
    }
    voxel_downsample(&mut pts, 0.05, &mut VoxelGrid::default());
    (sim, pts, frame)
}

#[test]
fn ground_plane_within_1_degree_and_3_cm_under_realsense_noise() {
    for (scene, f) in [("head_on", 30), ("crowd", 45), ("corner_turn", 90), ("head_height_sign", 60)] {
        let (sim, pts) = cloud(scene, f);
        let t = f as f64 / 15.0;
        // The true ground in the vest frame: world up and the vest's height
        // above the ground, both seen from the vest (gait included).
        let vest = sim.body().world_from_vest(t);
        let slope = sim.body().slope;
        let up_world = glam::DVec3::new(-slope.x, -slope.y, 1.0).normalize();
        let n_true = (vest.rot.inverse() * up_world).as_vec3();
        let ground_z = slope.dot(vest.trans.truncate());
        let h_true = ((vest.trans.z - ground_z) * up_world.z) as f32;
        let plane = fit_ground(&pts, Vec3::Z, None, &GroundParams::default(), 1, &mut GroundScratch::default())
            .expect("ground in view");
        let angle = plane.normal.angle_between(n_true).to_degrees();
        let h = plane.d;
        assert!(angle < 1.0, "{scene}: normal off by {angle:.2}°");
        assert!((h - h_true).abs() < 0.03, "{scene}: height {h:.3} vs {h_true:.3}");
    }
}

#[test]
fn step_down_of_15_cm_at_2_m_is_a_hole() {
    // drop_off: the step starts at x = 4.5 m; at 2.5 s the wearer is at 2.5 m.
    let (_, pts) = cloud("drop_off", 37);
    let plane = fit_ground(&pts, Vec3::Z, None, &GroundParams::default(), 1, &mut GroundScratch::default()).unwrap();
    let params = GroundParams::default();
    let holes: Vec<Vec3> = pts.iter().copied().filter(|p| classify(*p, &plane, &params) == PointClass::Hole).collect();
    let beyond_step = holes.iter().filter(|p| p.x > 1.9 && p.x < 4.0 && p.y.abs() < 2.0).count();
    assert!(beyond_step > 100, "{beyond_step} hole points beyond the step");
    // The flat pavement before the step (the missing slab is behind the
    // wearer by now) has only isolated noise outliers: under 1 % of its
    // points. Hole *regions* (≥ 20 × 20 cm, BRIEF §1a) come with clustering.
    let window = |p: &&Vec3| p.x > 0.5 && p.x < 1.8 && p.y.abs() < 2.0;
    let before = holes.iter().filter(window).count();
    let all = pts.iter().filter(window).count();
    assert!(all > 500 && (before as f64) < 0.01 * all as f64, "{before} of {all} pavement points read as hole");
}

#[test]
fn two_people_0_8_m_apart_at_3_m_are_not_merged() {
    let scene = pedrisk_scenes::Scene::parse(
        "pair.toml",
        r#"
name = "pair"
intent = "two people side by side, 0.8 m apart, 3 m ahead"
duration_s = 1
[user]
start = [0, 0]
heading_deg = 0
path = [{ pause_s = 1 }]
[[objects]]
id = 1
start = [3, 0.4]
path = [{ pause_s = 1 }]
[[objects]]
id = 2
start = [3, -0.4]
path = [{ pause_s = 1 }]
"#,
    )
    .unwrap();
    let (sim, pts) = cloud_of(scene, 5);
    let cl = clusters(&sim, 5, &pts).expect("ground in view");
    let near = |y: f32| cl.iter().filter(|c| (c.centroid.truncate() - glam::Vec2::new(3.0, y)).length() < 0.4).count();
    assert_eq!((near(0.4), near(-0.4)), (1, 1), "{cl:?}");
    assert!(cl.iter().all(|c| c.max.y - c.min.y < 0.6), "no cluster spans both people: {cl:?}");
}

#[test]
fn recall_of_visible_people_within_5_m_is_at_least_95_percent() {
    let (mut seen, mut found) = (0, 0);
    for (scene, frames) in [
        ("crowd", 15..120),
        ("converging", 15..110),
        ("corner_turn", 90..200),
        ("side_left", 15..95),
        ("head_on", 15..110),
    ] {
        for f in frames.step_by(3) {
            let (sim, pts, labels) = cloud_with_labels(scene, f);
            // A frame with no ground in view is one where a walker passing
            // through the wearer covers the lenses: nothing is visible.
            let Some(cl) = clusters(&sim, f, &pts) else { continue };
            // One-to-one: a cluster found for one person cannot count for another.
            let mut used = vec![false; cl.len()];
            for inst in sim.instances.iter().filter(|i| i.class == pedrisk_scenes::sim::InstanceClass::Object) {
                let Some(o) = sim.episode.frames[f].objects.iter().find(|o| o.id == inst.scene_id) else { continue };
                let d = o.p.length();
                // Visible: enough of the person is in the masks (not occluded, in view).
                let pixels = labels.iter().filter(|&&l| l == inst.label).count();
                if d > 5.0 || pixels < 500 {
                    continue;
                }
                seen += 1;
                let p = o.p.as_vec2();
                let best = cl
                    .iter()
                    .enumerate()
                    .filter(|(i, c)| !used[*i] && (c.centroid.truncate() - p).length() < 0.5)
                    .min_by(|a, b| {
                        (a.1.centroid.truncate() - p).length().total_cmp(&(b.1.centroid.truncate() - p).length())
                    });
                if let Some((i, _)) = best {
                    used[i] = true;
                    found += 1;
                } else {
                    eprintln!("{scene} frame {f}: person {} at {d:.2} m ({pixels} px) not found", o.id);
                }
            }
        }
    }
    let recall = found as f64 / seen as f64;
    eprintln!("recall {found}/{seen} = {recall:.3}");
    assert!(seen >= 100 && recall >= 0.95, "recall {found}/{seen}");
}

#[test]
fn imu_attitude_is_a_tight_gravity_prior_while_walking() {
    use pedrisk_scenes::sim::body::{ImuGenerator, ImuParams};
    use pedrisk_systems::imu::{AttitudeFilter, AttitudeParams};
    let sim = Simulator::new(builtin_scene("corner_turn").unwrap().unwrap(), SimConfig::default(), 3).unwrap();
    let vest_from_imu = sim.vest_from_imu();
    let world_from_imu = |t: f64| sim.body().world_from_vest(t).mul(&vest_from_imu);
    let mut samples = Vec::new();
    ImuGenerator::new(ImuParams::default(), 11).samples_until(14.0, &world_from_imu, &mut samples);
    let mut filter = AttitudeFilter::new(AttitudeParams::default());
    let (mut worst, mut worst_t): (f64, f64) = (0.0, 0.0);
    for s in &samples {
        filter.update(s.t_s, s.gyro, s.accel);
        if s.t_s > 3.0 {
            let truth = world_from_imu(s.t_s).rot.inverse() * glam::DVec3::Z;
            let e = filter.up_in_imu().angle_between(truth).to_degrees();
            if e > worst {
                (worst, worst_t) = (e, s.t_s);
            }
        }
    }
    eprintln!("worst {worst:.2}° at {worst_t:.2} s");
    // The attitude is the ground fit's prior (a 15° window) and levels the
    // cloud; the fit itself gets the normal within 1°. Measured: 1.48° at
    // worst, at the end of the 1.5 m-radius turn, where the centripetal
    // acceleration (0.67 m/s²) reads as a 3.9° tilt of gravity.
    assert!(worst < 2.0, "gravity off by up to {worst:.2}° (at {worst_t:.2} s) over a walk round a corner");
    // The rotation between two frames (what the tracker must undo) is the
    // true one to within 0.1°.
    let mut f3 = AttitudeFilter::new(AttitudeParams::default());
    let (mut q_prev, mut t_prev) = (None, 0.0);
    let mut worst_step: f64 = 0.0;
    for s in &samples {
        f3.update(s.t_s, s.gyro, s.accel);
        if f3.is_level() && s.t_s - t_prev >= 1.0 / 15.0 - 1e-9 {
            if let Some(q0) = q_prev {
                let est: glam::DQuat = f3.q * glam::DQuat::inverse(q0);
                let truth = world_from_imu(s.t_s).rot * world_from_imu(t_prev).rot.inverse();
                // Compare the rotation angles of the frame-to-frame steps.
                let (_, a_est) = est.to_axis_angle();
                let (_, a_true) = truth.to_axis_angle();
                worst_step = worst_step.max((a_est - a_true).abs().to_degrees());
            }
            (q_prev, t_prev) = (Some(f3.q), s.t_s);
        }
    }
    assert!(worst_step < 0.1, "frame-to-frame rotation off by {worst_step:.3}°");
    assert_eq!(filter.gaps, 0);

    // A 1 s gap re-levels and is counted; the filter keeps working.
    let mut f2 = AttitudeFilter::new(AttitudeParams::default());
    // On the straight after the corner (re-levelling inside a turn inherits
    // its centripetal tilt, as above).
    for s in samples.iter().filter(|s| !(9.0..10.0).contains(&s.t_s)) {
        f2.update(s.t_s, s.gyro, s.accel);
    }
    assert_eq!(f2.gaps, 1);
    let t_end = samples.last().unwrap().t_s;
    let truth = world_from_imu(t_end).rot.inverse() * glam::DVec3::Z;
    assert!(f2.is_level() && f2.up_in_imu().angle_between(truth).to_degrees() < 1.0);
    // NaN samples and a clock jump backwards do not break it.
    f2.update(f64::NAN, glam::DVec3::ZERO, glam::DVec3::Z);
    f2.update(t_end - 5.0, glam::DVec3::ZERO, glam::DVec3::new(0.0, -9.8, 0.0));
    assert_eq!(f2.gaps, 2);
    assert!(f2.q.is_finite());
}

#[test]
fn perceive_writes_the_clouds_and_results_for_cross_checks() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().to_str().unwrap();
    let o = common::pedrisk(&[
        "perceive",
        "crowd",
        "--frame",
        "45",
        "--noise",
        "realsense",
        "--repeats",
        "1",
        "--out",
        out,
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let r: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.path().join("perception.json")).unwrap()).unwrap();
    let n = r["points_voxels"].as_u64().unwrap();
    assert_eq!(std::fs::metadata(dir.path().join("cloud_voxels.f32")).unwrap().len(), n * 12);
    assert_eq!(
        std::fs::metadata(dir.path().join("cloud_full.f32")).unwrap().len(),
        r["points_full"].as_u64().unwrap() * 12
    );
    let normal: Vec<f64> = r["plane"]["normal"].as_array().unwrap().iter().map(|v| v.as_f64().unwrap()).collect();
    assert!(normal[2] > 0.99, "{normal:?}");
    assert!(!r["clusters"].as_array().unwrap().is_empty());
    let o = common::pedrisk(&["perceive", "crowd", "--frame", "100000", "--out", out]);
    assert_eq!(o.status.code(), Some(2), "a frame past the end is a usage error");
}

/// The walking direction from the simulated vest's IMU at a step rate other
/// than the default stride assumes: the step period is found from the
/// accelerometer, and the torso's swing about the walking direction is
/// removed (what Fuse turns the cloud by).
#[test]
fn the_walking_direction_follows_the_wearers_own_step_rate() {
    use pedrisk_scenes::sim::body::{GaitParams, ImuGenerator, ImuParams};
    use pedrisk_systems::imu::{AttitudeFilter, AttitudeParams, StepPeriod, WalkingHeading};
    for step_hz in [1.6, 2.2] {
        let config = SimConfig { gait: GaitParams { step_hz, ..GaitParams::default() }, ..SimConfig::default() };
        let sim = Simulator::new(builtin_scene("head_on").unwrap().unwrap(), config, 3).unwrap();
        let vest_from_imu = sim.vest_from_imu();
        let world_from_imu = |t: f64| sim.body().world_from_vest(t).mul(&vest_from_imu);
        let mut samples = Vec::new();
        ImuGenerator::new(ImuParams::default(), 11).samples_until(9.0, &world_from_imu, &mut samples);
        let params = AttitudeParams::default();
        let mut filter = AttitudeFilter::new(params);
        let mut steps = StepPeriod::new();
        let (mut estimated, mut fixed) = (WalkingHeading::new(params.stride_s), WalkingHeading::new(params.stride_s));
        let (mut sum_est, mut sum_fixed, mut sum_swing, mut period) = (0.0, 0.0, 0.0, None);
        for (i, s) in samples.iter().enumerate() {
            filter.update(s.t_s, s.gyro, s.accel);
            steps.push(s.t_s, s.accel);
            estimated.push(s.t_s, filter.yaw_rad);
            fixed.push(s.t_s, filter.yaw_rad);
            if i % 13 == 0 {
                period = steps.period_s().or(period);
                if let Some(p) = period {
                    estimated.set_stride(2.0 * p);
                }
            }
            if s.t_s > 5.0 && i % 13 == 0 {
                let (swing, _, _) = sim.body().ego_from_vest(s.t_s).rot.to_euler(glam::EulerRot::ZYX);
                let left = |h: &WalkingHeading| swing - (filter.yaw_rad - h.walking_yaw().unwrap());
                sum_est += left(&estimated).powi(2);
                sum_fixed += left(&fixed).powi(2);
                sum_swing += swing * swing;
            }
        }
        let p = period.expect("a step period while walking");
        assert!((p * step_hz - 1.0).abs() < 0.03, "step period {p:.3} s at {step_hz} Hz");
        let (est, fixed, swing) = (sum_est.sqrt(), sum_fixed.sqrt(), sum_swing.sqrt());
        eprintln!("{step_hz} Hz: swing left {:.2} (estimated stride), {:.2} (fixed)", est / swing, fixed / swing);
        assert!(
            est < 0.2 * swing && est < 0.6 * fixed,
            "swing left: {est:.3} estimated, {fixed:.3} fixed, of {swing:.3}"
        );
    }
}
