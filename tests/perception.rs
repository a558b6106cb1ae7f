//! Perception building blocks on simulator output: fusion of the three
//! cameras and the ground plane under the `realsense` profile, and a step
//! down reported as a hole.

use glam::Vec3;
use pedrisk_scenes::catalogue::builtin_scene;
use pedrisk_scenes::sim::render::DepthNoise;
use pedrisk_scenes::sim::{SimConfig, SimFrame, Simulator};
use pedrisk_systems::perception::fusion::{DepthCameraModel, VoxelScratch, deproject_into, voxel_downsample};
use pedrisk_systems::perception::ground::{GroundParams, PointClass, classify, fit_ground};

/// Frame `f` of a built-in scene as one cloud in the vest frame (the
/// cameras' nominal extrinsics), voxel-downsampled at 5 cm.
fn cloud(scene: &str, f: usize) -> (Simulator, Vec<Vec3>) {
    let cfg = SimConfig { depth: DepthNoise::realsense(), ..SimConfig::default() };
    let mut sim = Simulator::new(builtin_scene(scene).unwrap().unwrap(), cfg, 7).unwrap();
    let mut frame = SimFrame::default();
    sim.render_cameras(f, &mut frame);
    let k = sim.config.rig.intrinsics();
    let mut pts = Vec::new();
    for (c, depth) in frame.depth.iter().enumerate() {
        let cam = DepthCameraModel {
            width: k.width,
            height: k.height,
            fx: k.fx,
            fy: k.fy,
            cx: k.cx,
            cy: k.cy,
            depth_scale: 0.001,
            ego_from_camera: sim.ego_from_camera()[c],
        };
        deproject_into(&cam, depth, 2, (0.2, 10.0), &mut pts);
    }
    voxel_downsample(&mut pts, 0.05, &mut VoxelScratch::default());
    (sim, pts)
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
        let plane = fit_ground(&pts, Vec3::Z, None, &GroundParams::default(), 1).expect("ground in view");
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
    let plane = fit_ground(&pts, Vec3::Z, None, &GroundParams::default(), 1).unwrap();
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
