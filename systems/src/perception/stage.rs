//! The perception stages as systems: Fuse (IMU attitude, deprojection of
//! every camera into one cloud, levelled with the attitude, voxel grid),
//! Segment (ground plane, point classes), Cluster (3D clusters, or the
//! ground-truth masks, and hole regions, each a `DetectedCluster` entity)
//! and Track (Kalman tracks as `TrackId` + `ObjectState` entities for the
//! assessment).
//!
//! The 2D ego frame of the tracks is the levelled vest frame: origin under
//! the vest, x along the torso's heading. Between frames the tracks are
//! turned by the vest's yaw measured by the gyro, so that the torso's yaw
//! oscillation (±3° at the stride frequency) does not enter the tracks'
//! velocities.

use std::collections::BTreeMap;

use bevy_app::{App, Plugin, Update};
use bevy_ecs::prelude::*;
use glam::{DVec2, Quat, Vec3};
use pedrisk_components::perception::{
    Degraded, DepthFrames, DetectedCluster, Detections, ImuSamples, SceneCloud, Segmentation,
};
use pedrisk_components::{FrameClock, ObjectState, TrackId};
use serde::{Deserialize, Serialize};

use super::cluster::{Cluster, ClusterAcc, ClusterParams, ClusterScratch, cluster_points};
use super::fusion::{FuseScratch, VoxelGrid, deproject_each, fuse_image};
use super::ground::{GroundParams, GroundPlane, PointClass, classify, fit_ground};
use crate::PedriskSet;
use crate::imu::{AttitudeFilter, AttitudeParams};
use crate::pf::{ParticleParams, ParticleTracker};
use crate::track::{Tracker, TrackerParams};

/// Mask labels from this value up are object or obstacle instances (0 is
/// nothing, 1 ground, 2 reserved), as the simulator writes them.
pub const FIRST_INSTANCE_LABEL: u16 = 3;

/// The `[perception]` section of `pedrisk.toml`.
#[derive(Resource, Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PerceptionParams {
    /// Deproject every n-th pixel in each direction.
    pub pixel_stride: usize,
    /// Voxel grid of the fused cloud, m.
    pub voxel_m: f32,
    /// Depth range used, m.
    pub min_depth_m: f32,
    pub max_depth_m: f32,
    /// Fewest points of a mask group that counts as a detection.
    pub mask_min_points: usize,
    /// A cluster at most this wide is detected at its centroid, a wider one
    /// at its point nearest the wearer, m.
    pub compact_extent_m: f32,
    /// A compact cluster's centroid is moved away from the wearer by this
    /// times half its width across the line of sight (the visible surface's
    /// centroid lies in front of the body's axis; 0 turns it off).
    pub surface_offset: f32,
    /// Undo the vest's yaw between frames in the tracks (IMU gyro).
    pub yaw_compensation: bool,
    /// Smallest hole region reported, across both ground axes, m.
    pub hole_min_m: f32,
    /// Time constant of the smoothed turn rate whose apparent motion is
    /// added to the tracks' velocities, s (0: none, the default: on the
    /// built-in scenes 0.5 / 1 / 2 s cost 2.5–5 IoU points, measured).
    pub turn_tau_s: f64,
    pub ground: GroundParams,
    pub cluster: ClusterParams,
    pub tracker: TrackerParams,
    pub attitude: AttitudeParams,
    /// The Track stage's tracker.
    pub tracking: TrackerKind,
    /// Re-track the Track stage's output with the particle filter + JPDA
    /// (the "Hyst+JPDAF" block; `evaluate` runs it for experiments 2–5).
    pub stabilise: bool,
    /// The particle filter + JPDA, as tracker or stabiliser.
    pub particle: ParticleParams,
}

/// Which tracker the Track stage runs.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum TrackerKind {
    /// Constant-velocity Kalman filter, Hungarian assignment.
    #[default]
    Kalman,
    /// Particle filter with JPDA.
    Particle,
}

impl Default for PerceptionParams {
    fn default() -> Self {
        Self {
            pixel_stride: 3,
            voxel_m: 0.05,
            min_depth_m: 0.2,
            max_depth_m: 8.0,
            mask_min_points: 8,
            compact_extent_m: 1.0,
            surface_offset: 0.7,
            yaw_compensation: true,
            hole_min_m: 0.2,
            turn_tau_s: 0.0,
            ground: GroundParams::default(),
            cluster: ClusterParams::default(),
            tracker: TrackerParams::default(),
            attitude: AttitudeParams::default(),
            tracking: TrackerKind::Kalman,
            stabilise: false,
            particle: ParticleParams::default(),
        }
    }
}

impl PerceptionParams {
    /// Rejects values the stages cannot work with; messages start with the key.
    pub fn validate(&self) -> Result<(), String> {
        let ok = |c: bool, msg: &str| if c { Ok(()) } else { Err(msg.to_string()) };
        ok((1..=16).contains(&self.pixel_stride), "perception.pixel_stride must be in 1..=16")?;
        ok(
            self.voxel_m.is_finite() && self.voxel_m >= 0.005 && self.voxel_m <= 1.0,
            "perception.voxel_m must be in [0.005, 1] m",
        )?;
        ok(
            self.min_depth_m.is_finite()
                && self.min_depth_m > 0.0
                && self.max_depth_m > self.min_depth_m
                && self.max_depth_m <= 65.0,
            "perception.max_depth_m must exceed min_depth_m > 0, at most 65 m",
        )?;
        ok(
            self.surface_offset.is_finite() && (0.0..=2.0).contains(&self.surface_offset),
            "perception.surface_offset must be in [0, 2]",
        )?;
        ok(
            self.turn_tau_s.is_finite() && (0.0..=60.0).contains(&self.turn_tau_s),
            "perception.turn_tau_s must be in [0, 60] s",
        )?;
        ok(
            self.hole_min_m.is_finite() && self.hole_min_m > 0.0 && self.hole_min_m <= 10.0,
            "perception.hole_min_m must be in (0, 10] m",
        )?;
        let g = &self.ground;
        ok((1..=10_000).contains(&g.iterations), "perception.ground.iterations must be in 1..=10000")?;
        ok(
            g.confidence.is_finite() && g.confidence > 0.0 && g.confidence < 1.0,
            "perception.ground.confidence must be in (0, 1)",
        )?;
        ok(
            g.inlier_m.is_finite() && g.inlier_m > 0.0 && g.inlier_m < 1.0,
            "perception.ground.inlier_m must be in (0, 1) m",
        )?;
        ok(
            g.prior_deg.is_finite() && g.prior_deg > 0.0 && g.prior_deg <= 90.0,
            "perception.ground.prior_deg must be in (0, 90]",
        )?;
        ok(
            g.ground_band_m.is_finite() && g.ground_band_m > 0.0 && g.hole_depth_m.is_finite() && g.hole_depth_m > 0.0,
            "perception.ground.ground_band_m and hole_depth_m must be positive",
        )?;
        ok(
            g.max_height_m.is_finite() && g.max_height_m > g.ground_band_m,
            "perception.ground.max_height_m must exceed ground_band_m",
        )?;
        ok(g.score_stride >= 1, "perception.ground.score_stride must be at least 1")?;
        let c = &self.cluster;
        ok(
            c.voxel_m.is_finite() && c.voxel_m >= 0.01 && c.voxel_m <= 2.0,
            "perception.cluster.voxel_m must be in [0.01, 2] m",
        )?;
        let t = &self.tracker;
        let pos = |v: f64| v.is_finite() && v > 0.0;
        ok(
            pos(t.process_accel) && pos(t.meas_sigma0_m) && pos(t.init_speed_sigma) && pos(t.gate_chi2),
            "perception.tracker: process_accel, meas_sigma0_m, init_speed_sigma and gate_chi2 must be positive",
        )?;
        ok(
            t.meas_sigma_per_m2.is_finite() && t.meas_sigma_per_m2 >= 0.0,
            "perception.tracker.meas_sigma_per_m2 must be ≥ 0",
        )?;
        ok(
            (1..=1000).contains(&t.confirm_hits) && t.max_misses <= 1000,
            "perception.tracker.confirm_hits must be in 1..=1000, max_misses at most 1000",
        )?;
        self.particle.validate("perception.particle")?;
        let a = &self.attitude;
        ok(
            [a.kp, a.ki, a.init_s].iter().all(|v| v.is_finite() && *v >= 0.0) && pos(a.max_gap_s),
            "perception.attitude: gains and init_s must be ≥ 0, max_gap_s > 0",
        )?;
        Ok(())
    }
}

/// State the perception stages keep from frame to frame.
#[derive(Resource, Default)]
pub struct PerceptionState {
    pub attitude: AttitudeFilter,
    pub ground: Option<GroundPlane>,
    pub tracker: Tracker,
    /// The particle filter when it is the tracker (`perception.tracking`).
    pub particles: ParticleTracker,
    /// The particle filter re-tracking the tracker's output (`perception.stabilise`).
    pub stabiliser: ParticleTracker,
    positions: Vec<DVec2>,
    dt: f64,
    pub clusters: Vec<Cluster>,
    /// Hole regions of this frame (z = 0).
    pub holes: Vec<Cluster>,
    hole_points: Vec<Vec3>,
    cluster_entities: Vec<Entity>,
    labels: Vec<u16>,
    voxel: VoxelGrid,
    fuse: FuseScratch,
    cluster: ClusterScratch,
    entities: BTreeMap<u32, Entity>,
    groups: BTreeMap<u16, ClusterAcc>,
    confirmed: Vec<(u32, ObjectState)>,
    last_t: Option<f64>,
    started: bool,
    /// Yaw of the vest since the last frame, rad.
    pub frame_yaw: f64,
    /// Smoothed yaw rate, rad/s.
    pub turn_rate: f64,
}

pub struct PerceptionPlugin;

impl Plugin for PerceptionPlugin {
    fn build(&self, app: &mut App) {
        app.init_resource::<PerceptionParams>()
            .init_resource::<PerceptionState>()
            .init_resource::<DepthFrames>()
            .init_resource::<ImuSamples>()
            .init_resource::<SceneCloud>()
            .init_resource::<Detections>()
            .init_resource::<Degraded>()
            .init_resource::<Segmentation>();
        app.add_systems(Update, fuse.in_set(PedriskSet::Fuse))
            .add_systems(Update, segment.in_set(PedriskSet::Segment))
            .add_systems(Update, detect.in_set(PedriskSet::Cluster))
            .add_systems(Update, track.in_set(PedriskSet::Track))
            .add_systems(Update, (stabilise, publish_tracks).chain().in_set(PedriskSet::Stabilise));
    }
}

pub fn fuse(
    params: Res<PerceptionParams>,
    mode: Res<Segmentation>,
    frames: Res<DepthFrames>,
    imu: Res<ImuSamples>,
    mut state: ResMut<PerceptionState>,
    mut cloud: ResMut<SceneCloud>,
    mut degraded: ResMut<Degraded>,
) {
    let state = &mut *state;
    if !state.started {
        state.attitude = AttitudeFilter::new(params.attitude);
        state.tracker = Tracker::new(params.tracker);
        state.particles = ParticleTracker::new(params.particle);
        state.stabiliser = ParticleTracker::new(params.particle);
        state.started = true;
    }
    let (gaps, yaw) = (state.attitude.gaps, state.attitude.yaw_rad);
    for (t, g, a) in &imu.samples {
        state.attitude.update(*t, *g, *a);
    }
    // The torso's turn since the last frame; none across a gap.
    state.frame_yaw =
        if state.attitude.gaps == gaps && params.yaw_compensation { state.attitude.yaw_rad - yaw } else { 0.0 };
    degraded.imu_gap = state.attitude.gaps > gaps || !state.attitude.is_level();
    // Level the vest frame: rotate the estimated up onto z, keeping the yaw.
    let level = frames
        .imu_camera
        .and_then(|c| frames.cameras.get(c))
        .and_then(|c| c.model)
        .filter(|_| state.attitude.is_level())
        .map(|m| {
            let r = m.ego_from_camera.matrix3;
            let up_imu = state.attitude.up_in_imu().as_vec3();
            let up_vest = (r * glam::Vec3A::from(up_imu)).into();
            Quat::from_rotation_arc(up_vest, Vec3::Z)
        })
        .unwrap_or(Quat::IDENTITY);
    cloud.points.clear();
    state.labels.clear();
    degraded.cameras_missing = 0;
    // Masks keep every point with its label; clusters work on the voxel
    // grid, fed while deprojecting.
    let voxels = *mode == Segmentation::Clusters;
    let stride = params.pixel_stride.max(1);
    // Stride 3 at 5 cm gives about one voxel per three pixels read.
    let expected: usize = frames.cameras.iter().map(|c| c.depth.len().div_ceil(stride * stride) / 3).sum();
    state.voxel.begin(params.voxel_m, expected);
    for cam in &frames.cameras {
        let Some(model) = cam.model.filter(|m| cam.present && m.is_valid()) else {
            degraded.cameras_missing += 1;
            continue;
        };
        let range = (params.min_depth_m, params.max_depth_m);
        if voxels {
            fuse_image(&model, &cam.depth, stride, range, level, &mut state.voxel, &mut state.fuse);
            continue;
        }
        let with_labels = cam.labels.len() == cam.depth.len();
        let (points, labels) = (&mut cloud.points, &mut state.labels);
        deproject_each(&model, &cam.depth, stride, range, |i, p| {
            points.push(level * p);
            if with_labels {
                labels.push(cam.labels[i]);
            }
        });
    }
    if voxels {
        state.voxel.finish_into(&mut cloud.points);
    }
}

pub fn segment(
    params: Res<PerceptionParams>,
    mode: Res<Segmentation>,
    clock: Res<FrameClock>,
    mut state: ResMut<PerceptionState>,
    mut cloud: ResMut<SceneCloud>,
    mut degraded: ResMut<Degraded>,
) {
    let state = &mut *state;
    let cloud = &mut *cloud;
    let plane = fit_ground(&cloud.points, Vec3::Z, state.ground, &params.ground, clock.index ^ 0x5eed);
    degraded.no_ground = plane.is_none();
    if plane.is_some() {
        state.ground = plane;
    }
    cloud.objects.clear();
    cloud.holes.clear();
    cloud.object_labels.clear();
    // Without ground this frame, the last plane still classifies (or none:
    // then nothing is an object, rather than everything).
    let Some(plane) = state.ground else { return };
    let masks = *mode == Segmentation::Masks && state.labels.len() == cloud.points.len();
    for (i, p) in cloud.points.iter().enumerate() {
        match classify(*p, &plane, &params.ground) {
            PointClass::Object => {
                cloud.objects.push(*p);
                if masks {
                    cloud.object_labels.push(state.labels[i]);
                }
            }
            PointClass::Hole => cloud.holes.push(*p),
            _ => {}
        }
    }
}

pub fn detect(
    mut commands: Commands,
    params: Res<PerceptionParams>,
    mode: Res<Segmentation>,
    cloud: Res<SceneCloud>,
    mut state: ResMut<PerceptionState>,
    mut detections: ResMut<Detections>,
    mut entities: Query<&mut DetectedCluster>,
) {
    let state = &mut *state;
    match *mode {
        Segmentation::Clusters => {
            cluster_points(&cloud.objects, &params.cluster, &mut state.cluster, &mut state.clusters)
        }
        Segmentation::Masks => {
            state.groups.clear();
            for (p, l) in cloud.objects.iter().zip(&cloud.object_labels) {
                if *l >= FIRST_INSTANCE_LABEL {
                    state.groups.entry(*l).or_default().add(*p);
                }
            }
            let min = params.mask_min_points.max(1) as u32;
            state.clusters.clear();
            state.clusters.extend(state.groups.values().filter(|g| g.points() >= min).map(ClusterAcc::finish));
        }
    }
    // Hole regions: connected cells of points below the ground (in 2D, so
    // that the floor of a pit and its walls join), at least `hole_min_m`
    // across in both ground axes; at their nearest point, like every static
    // obstacle. They become detections of the same tracker, so a hole must
    // persist for `confirm_hits` frames before it is reported, and ends
    // `max_misses` frames after it was last seen.
    state.hole_points.clear();
    state.hole_points.extend(cloud.holes.iter().map(|p| p.truncate().extend(0.0)));
    let hole_params = ClusterParams { voxel_m: params.cluster.voxel_m, min_points: params.cluster.min_points };
    cluster_points(&state.hole_points, &hole_params, &mut state.cluster, &mut state.holes);
    let min = params.hole_min_m;
    state.holes.retain(|h| (h.max - h.min).truncate().min_element() >= min);
    // Like the ground truth: a compact (person-sized) object at its centroid,
    // an extended one (a wall, a kerb) at its point nearest the wearer.
    //
    // The cameras see only the near side of a body, so the centroid of its
    // points lies in front of its axis: for a cylinder of radius r sampled
    // evenly across the image, by π/4·r along the line of sight (2/π·r when
    // sampled evenly over the surface, as the voxel grid does). Compact
    // clusters are moved back by `surface_offset` × half their width
    // across the line of sight.
    let compact = params.compact_extent_m;
    detections.positions.clear();
    detections.positions.extend(state.clusters.iter().map(|c| {
        if c.extent_m() > compact {
            return c.nearest_xy.as_dvec2();
        }
        let xy = c.centroid.truncate();
        let r = (c.across_m() / 2.0).min(compact / 2.0);
        (xy + xy.normalize_or_zero() * r * params.surface_offset).as_dvec2()
    }));
    detections.positions.extend(state.holes.iter().map(|h| h.nearest_xy.as_dvec2()));
    // One entity per cluster; entities are reused, extra ones despawned.
    let all = state.clusters.iter().map(|c| (c, false)).chain(state.holes.iter().map(|h| (h, true)));
    let mut used = 0;
    for ((c, hole), &detection) in all.zip(&detections.positions) {
        let data = DetectedCluster {
            centroid: c.centroid,
            nearest_xy: c.nearest_xy,
            min: c.min,
            max: c.max,
            points: c.points,
            hole,
            detection,
        };
        match state.cluster_entities.get(used) {
            Some(&e) => {
                if let Ok(mut d) = entities.get_mut(e) {
                    *d = data;
                }
            }
            None => {
                let e = commands.spawn(data).id();
                state.cluster_entities.push(e);
            }
        }
        used += 1;
    }
    for e in state.cluster_entities.drain(used..) {
        commands.entity(e).despawn();
    }
}

pub fn track(
    params: Res<PerceptionParams>,
    clock: Res<FrameClock>,
    detections: Res<Detections>,
    mut state: ResMut<PerceptionState>,
) {
    let state = &mut *state;
    let t = clock.t_s();
    let dt = state.last_t.map_or(clock.dt_s, |last| t - last);
    state.last_t = Some(t);
    state.dt = dt;
    let mut confirmed = std::mem::take(&mut state.confirmed);
    confirmed.clear();
    match params.tracking {
        TrackerKind::Kalman => {
            state.tracker.rotate_frame(state.frame_yaw);
            state.tracker.step(dt, &detections.positions);
            confirmed.extend(state.tracker.confirmed());
        }
        TrackerKind::Particle => {
            state.particles.rotate_frame(state.frame_yaw);
            state.particles.step(dt, &detections.positions);
            confirmed.extend(state.particles.confirmed());
        }
    }
    // The tracks' velocities are relative to a frame that does not turn;
    // the assessment's ego frame turns with the wearer's walking direction,
    // which adds −ω × p. ω is the yaw rate smoothed over about a stride, so
    // that the torso's oscillation stays out and real turns go in.
    if dt > 0.0 && params.turn_tau_s > 0.0 {
        let a = (dt / params.turn_tau_s).min(1.0);
        state.turn_rate += a * (state.frame_yaw / dt - state.turn_rate);
    }
    let w = if params.turn_tau_s > 0.0 { state.turn_rate } else { 0.0 };
    for (_, s) in &mut confirmed {
        s.v -= w * glam::DVec2::new(-s.p.y, s.p.x);
    }
    state.confirmed = confirmed;
}

/// The Stabilise stage (`perception.stabilise`): the Track stage's output
/// positions re-tracked by the particle filter with JPDA, as post-processing
/// (BRIEF §6); its tracks replace the Track stage's.
pub fn stabilise(params: Res<PerceptionParams>, mut state: ResMut<PerceptionState>) {
    if !params.stabilise {
        return;
    }
    let state = &mut *state;
    state.stabiliser.rotate_frame(state.frame_yaw);
    state.positions.clear();
    state.positions.extend(state.confirmed.iter().map(|(_, s)| s.p));
    state.stabiliser.step(state.dt, &state.positions);
    state.confirmed.clear();
    state.confirmed.extend(state.stabiliser.confirmed());
}

/// Makes the confirmed tracks the `TrackId` + `ObjectState` entities the
/// assessment reads; tracks that ended are despawned.
pub fn publish_tracks(
    mut commands: Commands,
    mut state: ResMut<PerceptionState>,
    mut tracks: Query<&mut ObjectState, With<TrackId>>,
) {
    let state = &mut *state;
    let confirmed = &mut state.confirmed;
    confirmed.sort_unstable_by_key(|c| c.0);
    crate::track::sync_track_entities(&mut commands, &mut state.entities, confirmed, &mut tracks);
}
