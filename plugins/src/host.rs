//! The engine as device firmware embeds it: no files, no hardware, no audio.
//!
//! A host either adds [`PedriskPlugin`] to its own bevy `App`, or lets
//! [`Engine`] own one. Per frame it
//! 1. writes each camera's depth image into [`HostInput`] (in place, into
//!    buffers the engine reuses: [`Engine::depth_mut`]), and the IMU
//!    samples since the last frame ([`Engine::push_imu`]);
//! 2. runs the schedule once ([`Engine::step`], with the frame's sensor time);
//! 3. reads the outcome: [`Engine::warnings`] (one [`TrackWarning`] per
//!    track, in id order), [`Engine::cue`] (the [`CueCommand`] for the
//!    audio output), [`Engine::most_relevant`] and [`Engine::degraded`].
//!
//! Parameters are plain resources: insert `RiskParams`, `CueProfile`,
//! `PerceptionParams`, … before the first step to change them. The executor
//! and the compute pool are chosen explicitly ([`Parallelism`]), never
//! behind the host's back.
//!
//! Memory is bounded: the depth buffers are sized by the camera models, the
//! warning list by the tracker's track count, and nothing grows with run
//! time (`pedrisk bench --minutes 10` measures it).

use bevy_app::{App, Plugin, Update};
use bevy_ecs::prelude::*;
use bevy_ecs::schedule::{MultiThreadedExecutor, SingleThreadedExecutor};
use glam::{DVec2, DVec3};
use pedrisk_components::perception::{Degraded, DepthCameraModel, DepthFrames, DepthImageIn, ImuSamples};
use pedrisk_components::{CueCommand, FrameClock, Method, MostRelevant, ObjectState, TrackId, Warning};
use pedrisk_systems::assess::TrackAssessments;
use pedrisk_systems::perception::stage::PerceptionPlugin;
use pedrisk_systems::{CorePlugin, PedriskSet};

/// Which bevy executor runs the per-frame schedule, and how many threads
/// the compute pool has for the multi-threaded one.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Parallelism {
    /// Every system on the calling thread: lowest overhead, deterministic
    /// order, the default for firmware.
    Single,
    /// bevy's multi-threaded executor over a compute pool of this many
    /// threads. The pool is process-wide: the first engine to start fixes
    /// its size.
    Multi { threads: usize },
}

/// What the host writes before each step.
#[derive(Resource, Default)]
pub struct HostInput {
    frames: DepthFrames,
    imu: Vec<(f64, DVec3, DVec3)>,
    t_ns: u64,
    index: u64,
    dt_s: f64,
}

/// One track's state and warnings after a step.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TrackWarning {
    pub id: u32,
    /// Ground-plane position and velocity in the ego frame (x forward, y left), m and m/s.
    pub position: DVec2,
    pub velocity: DVec2,
    /// The warning the wearer gets from each method, after hysteresis, by `Method::index`.
    pub warned: [bool; 3],
    /// Each method's value: distance m, TTC s, risk probability.
    pub value: [f64; 3],
}

/// The warnings of the last step, in track-id order (buffer reused).
#[derive(Resource, Default, Debug)]
pub struct HostOutput {
    pub warnings: Vec<TrackWarning>,
}

/// The core stages, perception and the host's input and output, for a rig
/// of cameras described by their models (`ego_from_camera` included).
pub struct PedriskPlugin {
    pub cameras: Vec<DepthCameraModel>,
    /// The camera whose optical frame the IMU shares.
    pub imu_camera: Option<usize>,
    pub frame_rate_hz: f64,
}

impl Plugin for PedriskPlugin {
    fn build(&self, app: &mut App) {
        let n = self.cameras.len();
        let frames = DepthFrames {
            cameras: self
                .cameras
                .iter()
                .map(|m| DepthImageIn {
                    model: Some(*m),
                    depth: vec![0; (m.width * m.height) as usize],
                    labels: Vec::new(),
                    present: false,
                })
                .collect(),
            imu_camera: self.imu_camera.filter(|&c| c < n),
        };
        let dt = if self.frame_rate_hz.is_finite() && self.frame_rate_hz > 0.0 {
            1.0 / self.frame_rate_hz
        } else {
            1.0 / 15.0
        };
        app.add_plugins((CorePlugin, PerceptionPlugin));
        app.insert_resource(HostInput { frames, imu: Vec::with_capacity(64), t_ns: 0, index: 0, dt_s: dt });
        app.init_resource::<HostOutput>();
        app.add_systems(Update, ingest_host_input.in_set(PedriskSet::Ingest));
        app.add_systems(Update, collect_warnings.in_set(PedriskSet::Sink));
    }
}

/// Hands the host's buffers to the pipeline by swapping, so no image is copied.
pub fn ingest_host_input(
    mut input: ResMut<HostInput>,
    mut frames: ResMut<DepthFrames>,
    mut imu: ResMut<ImuSamples>,
    mut clock: ResMut<FrameClock>,
) {
    let input = &mut *input;
    // The pipeline's buffers come back to the host for the next frame.
    std::mem::swap(&mut *frames, &mut input.frames);
    if input.frames.cameras.len() != frames.cameras.len() {
        input.frames.cameras.clone_from(&frames.cameras);
    }
    input.frames.imu_camera = frames.imu_camera;
    for (back, now) in input.frames.cameras.iter_mut().zip(&frames.cameras) {
        back.model = now.model;
        back.present = false;
    }
    imu.samples.clear();
    imu.samples.extend_from_slice(&input.imu);
    input.imu.clear();
    *clock = FrameClock { index: input.index, t_ns: input.t_ns, dt_s: input.dt_s };
}

pub fn collect_warnings(
    mut out: ResMut<HostOutput>,
    tracks: Query<(&TrackId, &ObjectState, &Warning, TrackAssessments)>,
) {
    out.warnings.clear();
    for (id, s, w, a) in &tracks {
        out.warnings.push(TrackWarning {
            id: id.0,
            position: s.p,
            velocity: s.v,
            warned: Method::ALL.map(|m| w.filtered(m)),
            value: Method::ALL.map(|m| a.get(m).value),
        });
    }
    out.warnings.sort_unstable_by_key(|w| w.id);
}

/// Errors of the host API: bad calls, never sensor data (bad depth is a
/// degraded frame, not an error).
#[derive(Debug, thiserror::Error, PartialEq, Eq)]
pub enum HostError {
    #[error("camera {camera} out of range: the rig has {cameras}")]
    NoSuchCamera { camera: usize, cameras: usize },
    #[error("camera {camera}: depth image of {got} pixels, the model says {want}")]
    WrongSize { camera: usize, got: usize, want: usize },
    #[error("frame time {t_ns} ns is not after the previous frame's {last_ns} ns")]
    TimeNotIncreasing { t_ns: u64, last_ns: u64 },
}

/// An `App` holding [`PedriskPlugin`], stepped by the host.
pub struct Engine {
    app: App,
    stepped: bool,
}

impl Engine {
    pub fn new(plugin: PedriskPlugin, parallelism: Parallelism) -> Self {
        let mut app = App::new();
        app.add_plugins(plugin);
        set_parallelism(&mut app, parallelism);
        Self { app, stepped: false }
    }

    /// The app, to insert parameters or add systems before the first step.
    pub fn app_mut(&mut self) -> &mut App {
        &mut self.app
    }

    pub fn world(&self) -> &World {
        self.app.world()
    }

    /// Camera `camera`'s depth buffer for this frame, to fill in place
    /// (row-major, the model's width × height, in depth units). Marks the
    /// camera present for this frame.
    pub fn depth_mut(&mut self, camera: usize) -> Result<&mut [u16], HostError> {
        let input = self.app.world_mut().resource_mut::<HostInput>();
        let cameras = input.frames.cameras.len();
        let input = input.into_inner();
        let cam = input.frames.cameras.get_mut(camera).ok_or(HostError::NoSuchCamera { camera, cameras })?;
        let want = cam.model.map_or(0, |m| (m.width * m.height) as usize);
        cam.depth.resize(want, 0);
        cam.present = true;
        Ok(&mut cam.depth)
    }

    /// Copies a depth image into camera `camera`'s buffer.
    pub fn push_depth(&mut self, camera: usize, depth: &[u16]) -> Result<(), HostError> {
        let buf = self.depth_mut(camera)?;
        if buf.len() != depth.len() {
            let want = buf.len();
            self.mark_absent(camera);
            return Err(HostError::WrongSize { camera, got: depth.len(), want });
        }
        buf.copy_from_slice(depth);
        Ok(())
    }

    fn mark_absent(&mut self, camera: usize) {
        if let Some(c) = self.app.world_mut().resource_mut::<HostInput>().frames.cameras.get_mut(camera) {
            c.present = false;
        }
    }

    /// One IMU sample (time s, gyro rad/s, accelerometer m/s², in the IMU
    /// camera's optical frame). Non-finite samples are kept: the attitude
    /// filter counts them as a gap and the frame is reported degraded.
    pub fn push_imu(&mut self, t_s: f64, gyro: DVec3, accel: DVec3) {
        self.app.world_mut().resource_mut::<HostInput>().imu.push((t_s, gyro, accel));
    }

    /// Runs the schedule on this frame (sensor time `t_ns`). Cameras not
    /// written since the last step count as missing for this frame.
    pub fn step(&mut self, t_ns: u64) -> Result<(), HostError> {
        {
            let mut input = self.app.world_mut().resource_mut::<HostInput>();
            if self.stepped && t_ns <= input.t_ns {
                let last_ns = input.t_ns;
                return Err(HostError::TimeNotIncreasing { t_ns, last_ns });
            }
            if self.stepped {
                input.index += 1;
            }
            input.t_ns = t_ns;
        }
        self.stepped = true;
        self.app.update();
        Ok(())
    }

    /// Every track after the last step, in id order.
    pub fn warnings(&self) -> &[TrackWarning] {
        &self.app.world().resource::<HostOutput>().warnings
    }

    /// What the audio output should play now.
    pub fn cue(&self) -> CueCommand {
        *self.app.world().resource::<CueCommand>()
    }

    pub fn most_relevant(&self) -> MostRelevant {
        *self.app.world().resource::<MostRelevant>()
    }

    /// What is wrong with the sensors in the last frame.
    pub fn degraded(&self) -> Degraded {
        *self.app.world().resource::<Degraded>()
    }
}

/// Sets the executor of the per-frame schedule (and the process-wide
/// compute pool for the multi-threaded one).
pub fn set_parallelism(app: &mut App, parallelism: Parallelism) {
    match parallelism {
        Parallelism::Single => {
            app.edit_schedule(Update, |s| {
                s.set_executor(SingleThreadedExecutor::new());
            });
        }
        Parallelism::Multi { threads } => {
            bevy_tasks::ComputeTaskPool::get_or_init(|| {
                let b = bevy_tasks::TaskPoolBuilder::new();
                if threads > 0 { b.num_threads(threads).build() } else { b.build() }
            });
            app.edit_schedule(Update, |s| {
                s.set_executor(MultiThreadedExecutor::new());
            });
        }
    }
    // The outer schedule only runs Update: no threads for it.
    app.edit_schedule(bevy_app::Main, |s| {
        s.set_executor(SingleThreadedExecutor::new());
    });
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::{Affine3A, Mat3A, Vec3};

    /// One camera at 1.3 m looking ahead, optical axes to the ego frame.
    fn camera() -> DepthCameraModel {
        let body_from_optical = Mat3A::from_cols(Vec3::NEG_Y.into(), Vec3::NEG_Z.into(), Vec3::X.into());
        DepthCameraModel {
            width: 160,
            height: 120,
            fx: 100.0,
            fy: 100.0,
            cx: 80.0,
            cy: 60.0,
            depth_scale: 0.001,
            ego_from_camera: Affine3A { matrix3: body_from_optical, translation: Vec3::new(0.0, 0.0, 1.3).into() },
        }
    }

    fn engine() -> Engine {
        Engine::new(
            PedriskPlugin { cameras: vec![camera()], imu_camera: Some(0), frame_rate_hz: 15.0 },
            Parallelism::Single,
        )
    }

    #[test]
    fn bad_calls_are_errors_and_bad_data_is_degraded() {
        let mut e = engine();
        assert_eq!(e.push_depth(3, &[]), Err(HostError::NoSuchCamera { camera: 3, cameras: 1 }));
        assert_eq!(e.push_depth(0, &[0; 10]), Err(HostError::WrongSize { camera: 0, got: 10, want: 19_200 }));
        // All-zero depth (no data), NaN IMU: a degraded frame, no panic.
        e.push_depth(0, &[0; 19_200]).unwrap();
        e.push_imu(0.0, DVec3::NAN, DVec3::NAN);
        e.step(1_000).unwrap();
        assert!(e.degraded().any());
        assert!(e.warnings().is_empty());
        assert_eq!(e.step(1_000), Err(HostError::TimeNotIncreasing { t_ns: 1_000, last_ns: 1_000 }));
        // A frame without a depth image: the camera is missing.
        e.step(2_000).unwrap();
        assert_eq!(e.degraded().cameras_missing, 1);
        assert_eq!(e.cue(), CueCommand::default());
    }
}
