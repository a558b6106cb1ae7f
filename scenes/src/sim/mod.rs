//! The sensor simulator: the vest's three depth cameras and IMU rendered
//! from a scene, with ground-truth instance masks, standing in for the
//! paper's Webots dataset.
//!
//! Shapes: a person is a vertical cylinder (radius 0.75 × footprint) up to
//! their shoulders with a sphere for the head; a cyclist a box along their
//! heading with a rider; a cart a box along its heading; poles cylinders;
//! walls 2 cm thick boxes centred on their segment; boxes as given (raised
//! by `elevation_m` for signs and branches); holes pits in the ground. On
//! sloped ground every box is sheared to follow the slope, so heights are
//! above the ground under each point of it.

pub mod body;
pub mod render;
pub mod rig;
pub mod world;

use glam::{Affine3A, DVec2, Mat3A, Vec3};
use pedrisk_components::param_table::{Param, ParamKind, ParamTable};
use pedrisk_components::{integer_param, real_param};
use serde::{Deserialize, Serialize};

use crate::episode::Episode;
use crate::scene::{ObjectKind, ObstacleShape, Scene};
use body::{Body, GaitParams, ImuGenerator, ImuParams, ImuSample, Pose};
use render::{DepthNoise, RenderScratch, View, World};
use rig::{RigConfig, ego_from_camera};
use world::{Ground, LABEL_FIRST_INSTANCE, Material, Pit, Primitive, Shape};

/// What a label in the instance masks stands for.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum InstanceClass {
    Object,
    Obstacle,
    Hole,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Instance {
    pub label: u16,
    pub scene_id: u32,
    pub class: InstanceClass,
}

/// The `[sim]` section of `pedrisk.toml`.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SimConfig {
    pub rig: RigConfig,
    pub depth: DepthNoise,
    pub gait: GaitParams,
    pub imu: ImuParams,
}

impl ParamTable for SimConfig {
    /// `[sim.rig]`, `[sim.depth]`, `[sim.gait]`, `[sim.imu]`, one row per parameter.
    #[rustfmt::skip]
    const PARAMS: &'static [Param<Self>] = &[
        integer_param!("sim.rig.width", "image width in portrait (the short side), px", rig.width).min(16.0).max(4096.0).unit("px"),
        integer_param!("sim.rig.height", "image height in portrait, px", rig.height).min(16.0).max(4096.0).unit("px"),
        real_param!("sim.rig.fov_long_deg", "field of view along the sensor's long side, degrees (D430: 87)", rig.fov_long_deg).above(1.0).below(170.0).unit("degrees"),
        real_param!("sim.rig.fps", "depth frame rate, Hz", rig.fps).min(1.0).max(120.0).unit("Hz"),
        real_param!("sim.rig.min_depth_m", "closest valid depth, m", rig.min_depth_m).above(0.0).unit("m"),
        real_param!("sim.rig.max_depth_m", "farthest valid depth, m", rig.max_depth_m).above_param("min_depth_m", |p| p.rig.min_depth_m as f64).max(65.0).unit("m"),
        Param::<Self>::other("sim.rig.cameras", ParamKind::List, "each camera: name, translation_m and rpy_deg of its body frame in the ego frame (pitch > 0 looks down), imu"),
        Param::<Self>::other("sim.depth.profile", ParamKind::Choice(&["clean", "realsense"]), "depth noise profile: \"clean\" or \"realsense\""),
        real_param!("sim.depth.subpixel", "realsense: per-pixel (independent) subpixel disparity error, px", depth.subpixel).min(0.0).max(2.0).unit("px"),
        real_param!("sim.depth.correlated_subpixel", "realsense: subpixel disparity error shared by neighbouring pixels (a smooth field), px", depth.correlated_subpixel).min(0.0).max(2.0).unit("px"),
        real_param!("sim.depth.range_exponent", "realsense: both error terms' σ_z grow as z²·(z / 1 m)^this", depth.range_exponent).min(-2.0).max(4.0),
        real_param!("sim.depth.floor_mm", "realsense: floor under the independent error, mm", depth.floor_mm).min(0.0).max(100.0).unit("mm"),
        real_param!("sim.depth.correlation_px", "realsense: node spacing of the correlated field, px", depth.correlation_px).min(1.0).max(4096.0).unit("px"),
        // Closed: 0.001 is not an f32, and its f32 lies above 0.001 as an f64.
        real_param!("sim.depth.baseline_m", "realsense: stereo baseline, m", depth.baseline_m).min(0.001).below(1.0).unit("m"),
        real_param!("sim.depth.dropout", "realsense: share of valid pixels dropped at random", depth.dropout).min(0.0).max(1.0),
        real_param!("sim.depth.flying_pixel", "realsense: probability of a flying pixel at a depth edge", depth.flying_pixel).min(0.0).max(1.0),
        real_param!("sim.depth.edge_ratio", "realsense: a depth step above this fraction of depth + 5 cm is an edge", depth.edge_ratio).min(0.0),
        Param::<Self>::other("sim.depth.materials", ParamKind::Flag, "realsense: apply per-material missing-depth probabilities"),
        real_param!("sim.gait.step_hz", "steps per second", gait.step_hz).min(0.0).below(100.0).unit("Hz"),
        real_param!("sim.gait.bob_m", "vertical bob amplitude (half peak-to-peak), m", gait.bob_m).min(0.0).below(100.0).unit("m"),
        real_param!("sim.gait.sway_m", "lateral sway amplitude, m", gait.sway_m).min(0.0).below(100.0).unit("m"),
        real_param!("sim.gait.yaw_deg", "torso yaw oscillation amplitude, degrees", gait.yaw_deg).min(0.0).below(100.0).unit("degrees"),
        real_param!("sim.gait.pitch_deg", "torso pitch oscillation amplitude, degrees", gait.pitch_deg).min(0.0).below(100.0).unit("degrees"),
        real_param!("sim.gait.roll_deg", "torso roll amplitude, degrees", gait.roll_deg).min(0.0).below(100.0).unit("degrees"),
        real_param!("sim.gait.full_speed_mps", "walking speed of full gait amplitude, m/s", gait.full_speed_mps).above(0.0).unit("m/s"),
        real_param!("sim.gait.pivot_m", "height of the torso's rotation pivot, m", gait.pivot_m).min(0.0).below(100.0).unit("m"),
        real_param!("sim.imu.rate_hz", "IMU sample rate, Hz", imu.rate_hz).min(10.0).max(2000.0).unit("Hz"),
        real_param!("sim.imu.gyro_sigma", "gyroscope white noise per sample, rad/s", imu.gyro_sigma).min(0.0),
        real_param!("sim.imu.gyro_bias_walk", "gyroscope bias random walk, rad/s/√s", imu.gyro_bias_walk).min(0.0),
        real_param!("sim.imu.accel_sigma", "accelerometer white noise per sample, m/s²", imu.accel_sigma).min(0.0),
        real_param!("sim.imu.accel_bias_walk", "accelerometer bias random walk, m/s²/√s", imu.accel_bias_walk).min(0.0),
    ];

    /// Besides the rows: the rig's cameras usable; the error
    /// names the key.
    fn rules(&self) -> Result<(), pedrisk_components::ParamError> {
        self.rig.validate_cameras()
    }
}

/// One rendered frame.
#[derive(Clone, Debug, Default)]
pub struct SimFrame {
    pub index: usize,
    pub t_s: f64,
    /// Per camera, row-major u16 depth in mm (0 = invalid).
    pub depth: Vec<Vec<u16>>,
    /// Per camera, instance labels (see [`world`] and [`Simulator::instances`]).
    pub labels: Vec<Vec<u16>>,
    /// IMU samples since the previous frame, t in [prev frame, this frame).
    pub imu: Vec<ImuSample>,
    pub world_from_ego: Option<Pose>,
    pub world_from_vest: Option<Pose>,
}

pub struct Simulator {
    pub scene: Scene,
    pub config: SimConfig,
    pub episode: Episode,
    pub instances: Vec<Instance>,
    body: Body,
    ego_from_camera: Vec<Affine3A>,
    imu_camera: usize,
    imu: ImuGenerator,
    seed: u64,
    world: World,
    scratch: Vec<RenderScratch>,
}

fn default_material(kind: ObjectKind, id: u32) -> Material {
    match kind {
        ObjectKind::Person if id.is_multiple_of(3) => Material::DarkFabric,
        ObjectKind::Person => Material::Fabric,
        ObjectKind::Cyclist | ObjectKind::Cart => Material::Metal,
    }
}

fn yawed_box(center: DVec2, half: DVec2, yaw: f64, (z0, z1): (f64, f64), tilt: DVec2) -> Shape {
    Shape::Box {
        center: center.as_vec2(),
        half: half.as_vec2(),
        cos: yaw.cos() as f32,
        sin: yaw.sin() as f32,
        z0: z0 as f32,
        z1: z1 as f32,
        tilt: tilt.as_vec2(),
    }
}

/// Why a scene cannot be simulated.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum SimError {
    /// A `[sim]` parameter out of range.
    #[error(transparent)]
    Config(#[from] pedrisk_components::ParamError),
    /// More objects and obstacles than 16-bit instance masks can label.
    #[error("scene {scene} has too many objects for 16-bit masks")]
    TooManyObjects {
        /// The scene's name.
        scene: String,
    },
}

impl Simulator {
    #[allow(clippy::expect_used, reason = "invariants: validated: one IMU camera")]
    pub fn new(scene: Scene, config: SimConfig, seed: u64) -> Result<Simulator, SimError> {
        config.validate()?;
        let n_inst = scene.objects.len() + scene.obstacles.len();
        if n_inst + LABEL_FIRST_INSTANCE as usize > u16::MAX as usize {
            return Err(SimError::TooManyObjects { scene: scene.name.clone() });
        }
        let mut instances = Vec::with_capacity(n_inst);
        for o in &scene.objects {
            instances.push((o.id, InstanceClass::Object));
        }
        for o in &scene.obstacles {
            let class = if matches!(o.shape, ObstacleShape::Hole { .. }) {
                InstanceClass::Hole
            } else {
                InstanceClass::Obstacle
            };
            instances.push((o.id, class));
        }
        let instances: Vec<Instance> = instances
            .into_iter()
            .enumerate()
            .map(|(i, (scene_id, class))| Instance { label: LABEL_FIRST_INSTANCE + i as u16, scene_id, class })
            .collect();
        let slope_dir = scene.ground.slope_dir_deg.to_radians();
        let slope = DVec2::new(slope_dir.cos(), slope_dir.sin()) * scene.ground.slope_deg.to_radians().tan();
        let body = Body { path: scene.user.path.clone(), gait: config.gait, slope };
        let ego_from_camera: Vec<Affine3A> = config.rig.cameras.iter().map(ego_from_camera).collect();
        let imu_camera = config.rig.cameras.iter().position(|c| c.imu).expect("validated: one IMU camera");
        let episode = Episode::from_scene(&Scene { fps: config.rig.fps as f64, ..scene.clone() });
        let mut label_material = vec![scene.ground.material; LABEL_FIRST_INSTANCE as usize];
        for o in &scene.objects {
            label_material.push(default_material(o.kind, o.id));
        }
        for o in &scene.obstacles {
            label_material.push(o.material.unwrap_or(match o.shape {
                ObstacleShape::Pole { .. } => Material::Metal,
                ObstacleShape::Wall { .. } => Material::Concrete,
                ObstacleShape::Box { .. } => Material::Wood,
                ObstacleShape::Hole { .. } => scene.ground.material,
            }));
        }
        let world = World {
            ground: Ground { slope: slope.as_vec2(), material: scene.ground.material, pits: Vec::new() },
            primitives: Vec::new(),
            label_material,
        };
        let n_cam = config.rig.cameras.len();
        Ok(Simulator {
            imu: ImuGenerator::new(config.imu, seed ^ 0x1a2b_3c4d),
            scene,
            config,
            episode,
            instances,
            body,
            ego_from_camera,
            imu_camera,
            seed,
            world,
            scratch: vec![RenderScratch::default(); n_cam],
        })
    }

    pub fn frames(&self) -> usize {
        self.episode.frames.len()
    }

    pub fn body(&self) -> &Body {
        &self.body
    }

    pub fn ego_from_camera(&self) -> &[Affine3A] {
        &self.ego_from_camera
    }

    /// `world_from_camera` of camera `c` at time t (with the gait).
    pub fn world_from_camera(&self, c: usize, t: f64) -> Affine3A {
        pose_affine(&self.body.world_from_vest(t)) * self.ego_from_camera[c]
    }

    /// The IMU (centre camera optical frame) in the vest frame.
    pub fn vest_from_imu(&self) -> Pose {
        affine_pose(&self.ego_from_camera[self.imu_camera])
    }

    /// The IMU frame in the world at t.
    pub fn world_from_imu(&self, t: f64) -> Pose {
        self.body.world_from_vest(t).mul(&self.vest_from_imu())
    }

    /// Rebuilds the primitives of every object and obstacle at time t.
    pub fn update_world(&mut self, t: f64) {
        let w = &mut self.world;
        w.primitives.clear();
        w.ground.pits.clear();
        // Boxes follow the ground's slope: heights are above the ground under them.
        let slope = self.body.slope;
        let ground_z = |p: DVec2| slope.dot(p);
        for (i, o) in self.scene.objects.iter().enumerate() {
            let label = LABEL_FIRST_INSTANCE + i as u16;
            let material = w.label_material[label as usize];
            if t + 1e-9 < o.mover.appear_s || t > o.mover.vanish_s + 1e-9 {
                continue;
            }
            let s = o.mover.path.sample(t);
            let z = ground_z(s.p);
            let h = o.height_m;
            let mut push = |shape| w.primitives.push(Primitive { shape, label, material });
            match o.kind {
                ObjectKind::Person => {
                    let head = (0.065 * h).clamp(0.06, 0.13);
                    push(Shape::Cylinder {
                        center: s.p.as_vec2(),
                        radius: (0.75 * o.radius_m) as f32,
                        z0: z as f32,
                        z1: (z + h - 2.0 * head - 0.05) as f32,
                    });
                    push(Shape::Sphere { center: s.p.extend(z + h - head).as_vec3(), radius: head as f32 });
                }
                ObjectKind::Cyclist => {
                    push(yawed_box(s.p, DVec2::new(0.85, 0.25), s.heading, (z, z + 1.0), slope));
                    push(Shape::Cylinder {
                        center: s.p.as_vec2(),
                        radius: 0.2,
                        z0: (z + 1.0) as f32,
                        z1: (z + h - 0.22) as f32,
                    });
                    push(Shape::Sphere { center: s.p.extend(z + h - 0.11).as_vec3(), radius: 0.11 });
                }
                ObjectKind::Cart => {
                    push(yawed_box(
                        s.p,
                        DVec2::new(o.radius_m.max(0.5), 0.5 * o.radius_m.max(0.5)),
                        s.heading,
                        (z, z + h),
                        slope,
                    ));
                }
            }
        }
        let base = self.scene.objects.len();
        for (i, o) in self.scene.obstacles.iter().enumerate() {
            let label = LABEL_FIRST_INSTANCE + (base + i) as u16;
            let material = w.label_material[label as usize];
            let (e0, e1) = (o.elevation_m, o.elevation_m + o.height_m);
            let shape = match o.shape {
                ObstacleShape::Pole { at, radius } => {
                    let z = ground_z(at);
                    Shape::Cylinder {
                        center: at.as_vec2(),
                        radius: radius as f32,
                        z0: (z + e0) as f32,
                        z1: (z + e1) as f32,
                    }
                }
                ObstacleShape::Wall { from, to } => {
                    let d = to - from;
                    let c = 0.5 * (from + to);
                    let z = ground_z(c);
                    yawed_box(c, DVec2::new(0.5 * d.length(), 0.01), d.y.atan2(d.x), (z + e0 - 0.5, z + e1), slope)
                }
                ObstacleShape::Box { center, half, yaw } => {
                    let z = ground_z(center);
                    yawed_box(center, half, yaw, (z + e0, z + e1), slope)
                }
                ObstacleShape::Hole { center, half, yaw, depth } => {
                    w.ground.pits.push(Pit {
                        center: center.as_vec2(),
                        half: half.as_vec2(),
                        cos: yaw.cos() as f32,
                        sin: yaw.sin() as f32,
                        depth: depth as f32,
                        label,
                    });
                    continue;
                }
            };
            w.primitives.push(Primitive { shape, label, material });
        }
    }

    /// Renders the cameras of frame `f` only, in any order: `out.imu` is left
    /// empty. For tests and previews that need depth, not the IMU stream.
    pub fn render_cameras(&mut self, f: usize, out: &mut SimFrame) {
        let t = self.episode.frames[f].t_s;
        self.update_world(t);
        let n_cam = self.ego_from_camera.len();
        let k = self.config.rig.intrinsics();
        let npx = (k.width * k.height) as usize;
        out.index = f;
        out.t_s = t;
        out.depth.resize_with(n_cam, Vec::new);
        out.labels.resize_with(n_cam, Vec::new);
        for c in 0..n_cam {
            let view = View {
                intrinsics: k,
                world_from_camera: self.world_from_camera(c, t),
                min_depth_m: self.config.rig.min_depth_m,
                max_depth_m: self.config.rig.max_depth_m,
            };
            out.labels[c].resize(npx, 0);
            out.depth[c].resize(npx, 0);
            render::render_exact(&self.world, &view, &mut self.scratch[c], &mut out.labels[c]);
            render::apply_profile(
                &self.config.depth,
                &view,
                &self.scratch[c].z,
                &out.labels[c],
                &self.world.label_material,
                self.seed,
                f as u64,
                c,
                &mut out.depth[c],
            );
        }
        out.imu.clear();
        out.world_from_ego = Some(self.body.world_from_ego(t));
        out.world_from_vest = Some(self.body.world_from_vest(t));
    }

    /// Renders frame `f` into `out` (buffers reused), with the IMU samples
    /// up to it. Frames must be rendered in order for the IMU stream.
    pub fn render_frame(&mut self, f: usize, out: &mut SimFrame) {
        self.render_cameras(f, out);
        let t = out.t_s;
        // IMU samples up to (not including) the next frame's time, so that
        // every sample is delivered with the latest frame before it.
        let until = t + 1.0 / self.config.rig.fps as f64;
        let body = &self.body;
        let vest_from_imu = self.vest_from_imu();
        self.imu.samples_until(until, &|t| body.world_from_vest(t).mul(&vest_from_imu), &mut out.imu);
    }
}

/// A rigid `Affine3A` (f32) as a `Pose` (f64).
pub fn affine_pose(a: &Affine3A) -> Pose {
    let m =
        glam::DMat3::from_cols(a.matrix3.x_axis.as_dvec3(), a.matrix3.y_axis.as_dvec3(), a.matrix3.z_axis.as_dvec3());
    Pose { rot: glam::DQuat::from_mat3(&m).normalize(), trans: Vec3::from(a.translation).as_dvec3() }
}

/// A `Pose` (f64) as an `Affine3A` (f32).
pub fn pose_affine(p: &Pose) -> Affine3A {
    Affine3A { matrix3: Mat3A::from_quat(p.rot.as_quat()), translation: p.trans.as_vec3().into() }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn wall_scene(distance: f64) -> Scene {
        let text = format!(
            r#"
name = "wall"
intent = "a wall straight ahead"
duration_s = 1
[user]
start = [0, 0]
heading_deg = 0
path = [{{ pause_s = 1 }}]
[[obstacles]]
id = 1
kind = "wall"
from = [{x}, -20]
to = [{x}, 20]
height_m = 4
"#,
            x = distance + 0.01
        );
        Scene::parse("wall.toml", &text).unwrap()
    }

    fn level_rig() -> SimConfig {
        SimConfig { rig: RigConfig::half_circle(1.3, 57.0, 0.0, 0.0), ..SimConfig::default() }
    }

    /// Depths (m) of the centre camera's pixels that see the wall.
    fn wall_depths(distance: f64, depth: DepthNoise, seed: u64) -> Vec<f64> {
        let mut cfg = level_rig();
        cfg.depth = depth;
        let mut sim = Simulator::new(wall_scene(distance), cfg, seed).unwrap();
        let mut frame = SimFrame::default();
        sim.render_frame(0, &mut frame);
        let wall = sim.instances[0].label;
        frame.depth[1]
            .iter()
            .zip(&frame.labels[1])
            .filter(|(d, l)| **l == wall && **d > 0)
            .map(|(d, _)| *d as f64 / 1000.0)
            .collect()
    }

    #[test]
    fn camera_facing_a_wall_sees_its_distance() {
        let d = wall_depths(3.0, DepthNoise::default(), 1);
        assert!(d.len() > 100_000, "{} wall pixels", d.len());
        assert!(d.iter().all(|z| (z - 3.0).abs() <= 0.0005), "clean depth is exact to the mm");
        let noisy = wall_depths(3.0, DepthNoise::realsense(), 1);
        let mean = noisy.iter().sum::<f64>() / noisy.len() as f64;
        assert!((mean - 3.0).abs() < 0.005, "mean {mean}");
    }

    /// Standard deviation; the wall fills the view, so no edge or flying
    /// pixel is in the sample, and millimetre rounding adds only 1/12 mm².
    fn sd(v: &[f64]) -> f64 {
        let n = v.len() as f64;
        let mean = v.iter().sum::<f64>() / n;
        (v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1.0)).sqrt()
    }

    #[test]
    fn realsense_profile_sigma_matches_the_formula() {
        let noise = DepthNoise::realsense();
        let f = level_rig().rig.intrinsics().fx;
        for z in [1.0, 2.0, 4.0] {
            let d = wall_depths(z, noise, 9);
            let measured = sd(&d);
            let expected = noise.sigma_z(z as f32, f) as f64;
            let rel = (measured - expected).abs() / expected;
            assert!(rel < 0.15, "z = {z}: σ {measured:.4} vs formula {expected:.4}");
        }
    }

    #[test]
    fn same_seed_same_bytes_and_dropouts_present() {
        let a = wall_depths(2.0, DepthNoise::realsense(), 4);
        let b = wall_depths(2.0, DepthNoise::realsense(), 4);
        let c = wall_depths(2.0, DepthNoise::realsense(), 5);
        assert_eq!(a, b);
        assert_ne!(a, c);
        let clean = wall_depths(2.0, DepthNoise::default(), 4);
        assert!(a.len() < clean.len(), "some pixels drop out");
    }

    #[test]
    fn built_in_scene_renders_people_ground_and_imu() {
        let scene = crate::catalogue::builtin_scene("crowd").unwrap().unwrap();
        let mut sim = Simulator::new(scene, SimConfig::default(), 3).unwrap();
        let mut frame = SimFrame::default();
        sim.render_frame(0, &mut frame);
        assert_eq!(frame.depth.len(), 3);
        assert_eq!(frame.depth[1].len(), 480 * 848);
        // 200 Hz IMU, 15 Hz frames: 13 or 14 samples per frame.
        assert!((13..=14).contains(&frame.imu.len()), "{}", frame.imu.len());
        sim.render_frame(1, &mut frame);
        assert!((13..=14).contains(&frame.imu.len()));
        assert!(frame.imu[0].t_s >= 1.0 / 15.0 - 1e-9);
        // At 3 s the first walkers are 5 m away.
        sim.render_frame(45, &mut frame);
        let ground = frame.labels[1].iter().filter(|&&l| l == world::LABEL_GROUND).count();
        let people = frame.labels.iter().flatten().filter(|&&l| l >= LABEL_FIRST_INSTANCE).count();
        assert!(ground > 50_000 && people > 5_000, "ground {ground}, people {people}");
        // Labels only where the depth is in range: every labelled pixel of a
        // clean render has depth.
        let clean = SimConfig { depth: DepthNoise::default(), ..SimConfig::default() };
        let scene = crate::catalogue::builtin_scene("crowd").unwrap().unwrap();
        let mut sim = Simulator::new(scene, clean, 3).unwrap();
        sim.render_frame(0, &mut frame);
        for (d, l) in frame.depth.iter().flatten().zip(frame.labels.iter().flatten()) {
            assert_eq!(*d > 0, *l != world::LABEL_NONE);
        }
    }

    #[test]
    fn bad_rig_is_an_error() {
        let mut cfg = SimConfig::default();
        cfg.rig = RigConfig { fov_long_deg: 0.0, ..cfg.rig };
        let scene = wall_scene(2.0);
        assert!(Simulator::new(scene, cfg, 0).err().unwrap().to_string().contains("fov"));
    }
}
