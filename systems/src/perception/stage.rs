//! The perception stages as systems: Fuse (IMU attitude, deprojection of
//! every camera into one cloud, levelled with the attitude, voxel grid),
//! Segment (ground plane, point classes), Cluster (3D clusters, or the
//! ground-truth masks, and hole regions, each a `DetectedCluster` entity)
//! and Track (the tracker reads those entities; its confirmed tracks become
//! `TrackId` + `ObjectState` entities for the assessment).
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
use pedrisk_components::param_table::{Param, ParamKind, ParamTable};
use pedrisk_components::perception::{
    Degraded, DepthFrames, DetectedCluster, Detections, ImuSamples, SceneCloud, Segmentation,
};
use pedrisk_components::{
    EgoHeading, FrameClock, ObjectState, PosVelCovariance, StateCovariance, TrackMotion, integer_param, real_param,
};
use serde::{Deserialize, Serialize};

use super::cluster::{Cluster, ClusterAcc, ClusterParams, ClusterScratch, cluster_points};
use super::fusion::{FuseSampling, FuseScratch, VoxelGrid, deproject_each, fuse_image};
use super::ground::{GroundParams, GroundPlane, GroundScratch, PointClass, classify, fit_ground};
use super::structure::{StructureParams, StructureScratch, StructureSegment, find_segments, merge_hole_regions};
use crate::PedriskSet;
use crate::imu::{AttitudeFilter, AttitudeParams, StepPeriod, WalkingHeading};
use crate::pf::{ParticleFilterBank, ParticleParams, ParticleTrack};
use crate::track::{KalmanFilterBank, KalmanTrack, TrackerParams};
use crate::track_store::{EndedTracks, EntityTracks, TrackEntities, TrackFilter, TrackStore};
use crate::walking_speed::{MotionClassParams, WalkingSpeed};

/// Mask labels from this value up are object or obstacle instances (0 is
/// nothing, 1 ground, 2 reserved), as the simulator writes them.
pub const FIRST_INSTANCE_LABEL: u16 = 3;

/// The `[perception]` section of `pedrisk.toml`.
#[derive(Resource, Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PerceptionParams {
    /// Deproject every n-th pixel in each direction.
    pub pixel_stride: usize,
    /// Near surfaces are sampled more sparsely, keeping about this many
    /// samples per voxel edge (`fusion::FuseSampling`); 0 samples every
    /// `pixel_stride`-th pixel at every depth.
    pub samples_per_voxel: f32,
    /// Voxel grid of the fused cloud, m.
    pub voxel_m: f32,
    /// Depth range used, m.
    pub min_depth_m: f32,
    /// Farthest depth used, m.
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
    /// Hole regions whose nearest point is nearer than this are not
    /// tracked, m (0: all are). The ground is seen only beyond about 0.8 m,
    /// so such a region is the visible rest of a hole the view's lower edge
    /// cuts: its nearest point is that edge, which stands still in front of
    /// the wearer while the hole itself passes below (drop_off's slab), and
    /// it would hold the hole's track there.
    pub hole_edge_m: f64,
    /// Time constant of the smoothed turn rate whose apparent motion is
    /// added to the tracks' velocities, s (0: none, the default: on the
    /// built-in scenes 0.5 / 1 / 2 s cost 2.5–5 IoU points, measured).
    pub turn_tau_s: f64,
    /// The ground plane search and the point classes.
    pub ground: GroundParams,
    /// The 3D clustering.
    pub cluster: ClusterParams,
    /// Pieces of walls and kerbs merged into structure segments.
    pub structure: StructureParams,
    /// The Kalman tracker.
    pub tracker: TrackerParams,
    /// The IMU attitude filter.
    pub attitude: AttitudeParams,
    /// The Track stage's tracker.
    pub tracking: TrackerKind,
    /// Re-track the Track stage's output with the particle filter + JPDA
    /// (the "Hyst+JPDAF" block; `evaluate` runs it for experiments 2–5).
    pub stabilise: bool,
    /// The particle filter + JPDA, as tracker or stabiliser.
    pub particle: ParticleParams,
    /// Tracks classed static or moving from the wearer's walking speed.
    pub motion: MotionClassParams,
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
            // Off: measured faster (Fuse 0.74× at 2), but it moves the
            // experiment 3/5 table by more than the speed issue's 0.5 points
            // (docs/benchmarks.md, "Depth-adaptive thinning").
            samples_per_voxel: 0.0,
            voxel_m: 0.05,
            min_depth_m: 0.2,
            max_depth_m: 8.0,
            mask_min_points: 8,
            compact_extent_m: 1.0,
            surface_offset: 0.7,
            yaw_compensation: true,
            hole_min_m: 0.2,
            hole_edge_m: 0.0,
            turn_tau_s: 0.0,
            ground: GroundParams::default(),
            cluster: ClusterParams::default(),
            structure: StructureParams::default(),
            tracker: TrackerParams::default(),
            attitude: AttitudeParams::default(),
            tracking: TrackerKind::Kalman,
            stabilise: false,
            particle: ParticleParams::default(),
            motion: MotionClassParams::default(),
        }
    }
}

impl ParamTable for PerceptionParams {
    /// `[perception]` and its subsections, one row per parameter.
    #[rustfmt::skip]
    const PARAMS: &'static [Param<Self>] = &[
        integer_param!("perception.pixel_stride", "deproject every n-th pixel in each direction", pixel_stride).min(1.0).max(16.0),
        real_param!("perception.samples_per_voxel", "near surfaces are thinned to about this many samples per voxel edge (0: every pixel_stride-th pixel)", samples_per_voxel).min(0.0).max(100.0),
        real_param!("perception.voxel_m", "voxel grid of the fused cloud, m", voxel_m).min(0.005).max(1.0).unit("m"),
        real_param!("perception.min_depth_m", "closest depth used, m", min_depth_m).above(0.0).unit("m"),
        real_param!("perception.max_depth_m", "farthest depth used, m", max_depth_m).above_param("min_depth_m", |p| p.min_depth_m as f64).max(65.0).unit("m"),
        integer_param!("perception.mask_min_points", "fewest points of a mask group that make a detection (experiments 2, 4)", mask_min_points),
        real_param!("perception.compact_extent_m", "clusters up to this wide are detected at their centroid, wider ones at their nearest point, m", compact_extent_m).min(0.0).unit("m"),
        real_param!("perception.surface_offset", "compact clusters move away by this × half their width (centroid of the visible side)", surface_offset).min(0.0).max(2.0),
        Param::<Self>::other("perception.yaw_compensation", ParamKind::Flag, "turn the tracks by the gyro's yaw between frames"),
        real_param!("perception.hole_min_m", "smallest hole region reported, across both ground axes, m", hole_min_m).above(0.0).max(10.0).unit("m"),
        real_param!("perception.hole_edge_m", "hole regions whose nearest point is nearer than this are not tracked (the view's lower edge cuts them), m (0: all are)", hole_edge_m).min(0.0).max(10.0).unit("m"),
        real_param!("perception.turn_tau_s", "smoothing of the turn rate whose apparent motion enters velocities, s (0: none)", turn_tau_s).min(0.0).max(60.0).unit("s"),
        Param::<Self>::other("perception.tracking", ParamKind::Choice(&["kalman", "particle"]), "the Track stage's tracker: \"kalman\" or \"particle\" (particle filter + JPDA)"),
        Param::<Self>::other("perception.stabilise", ParamKind::Flag, "re-track the Track stage's output with the particle filter + JPDA (evaluate's jpdaf block sets it)"),
        integer_param!("perception.particle.particles", "particles per track", particle.particles).min(1.0).max(100_000.0),
        real_param!("perception.particle.process_accel", "spectral density of the random acceleration, m²/s³", particle.process_accel).above(0.0),
        real_param!("perception.particle.meas_sigma0_m", "σ0 of a detection's position, m", particle.meas_sigma0_m).above(0.0).unit("m"),
        real_param!("perception.particle.meas_sigma_per_m2", "k of σ(r) = σ0 + k·r², 1/m", particle.meas_sigma_per_m2).min(0.0),
        real_param!("perception.particle.init_speed_sigma", "σ of a new track's velocity, m/s", particle.init_speed_sigma).above(0.0),
        Param::<Self>::other("perception.particle.inherit_velocity", ParamKind::Flag, "a new track's velocities start around its detection's velocity where it has one (the Stabilise stage's detections are the Track stage's tracks), not around zero"),
        integer_param!("perception.particle.confirm_hits", "hits (1 − β_i0 ≥ 0.5) before a track is reported", particle.confirm_hits).min(1.0).max(1000.0),
        integer_param!("perception.particle.max_misses", "consecutive misses before a confirmed track is deleted", particle.max_misses).min(0.0).max(1000.0),
        real_param!("perception.particle.hold.unseen_s", "a confirmed track predicted outside the cameras' view coasts this long without counting misses, s (0: off)", particle.hold.unseen_s).min(0.0).max(60.0).unit("s"),
        real_param!("perception.particle.hold.half_angle_deg", "the cameras' view for that: within this angle of straight ahead, degrees", particle.hold.half_angle_deg).min(0.0).max(180.0).unit("degrees"),
        real_param!("perception.particle.hold.near_m", "...and at least this far from the wearer, m", particle.hold.near_m).min(0.0).max(10.0).unit("m"),
        integer_param!("perception.particle.hold.min_hits", "only tracks with at least this many hits are held", particle.hold.min_hits).min(0.0).max(1000.0),
        real_param!("perception.particle.hold.static_s", "a track classed static as it leaves the view coasts at the wearer's walking velocity instead of its own, this long at most, s (0: off)", particle.hold.static_s).min(0.0).max(600.0).unit("s"),
        real_param!("perception.particle.merge_m", "confirmed tracks closer than this (and merge_mps) become one, m", particle.merge_m).min(0.0).unit("m"),
        real_param!("perception.particle.merge_mps", "...and whose velocities differ by less than this, m/s", particle.merge_mps).min(0.0).unit("m/s"),
        Param::<Self>::other("perception.particle.seed", ParamKind::Integer, "seed of the particle filter's sampling"),
        real_param!("perception.particle.jpda.p_detect", "P_D: probability that an object is detected in a frame", particle.jpda.p_detect).above(0.0).below(1.0),
        real_param!("perception.particle.jpda.clutter_density", "λ_c: false detections per m²", particle.jpda.clutter_density).above(0.0),
        real_param!("perception.particle.jpda.gate_chi2", "Mahalanobis² gate (9.21: P_G = 0.99)", particle.jpda.gate_chi2).above(0.0),
        integer_param!("perception.particle.jpda.m_best", "joint events kept per cluster (Murty's m-best)", particle.jpda.m_best).min(1.0).max(100_000.0),
        integer_param!("perception.particle.jpda.exact_events", "clusters with at most this many joint events are enumerated exactly", particle.jpda.exact_events).min(0.0).max(1_000_000.0),
        real_param!("perception.particle.jpda.max_frame_work", "budget of one frame's m-best searches (Hungarian cells); a cluster beyond it uses fewer events, down to the best one", particle.jpda.max_frame_work).min(0.0),
        integer_param!("perception.ground.iterations", "most RANSAC hypotheses per frame", ground.iterations).min(1.0).max(10_000.0),
        real_param!("perception.ground.confidence", "RANSAC stops when a better plane would have been found with this probability", ground.confidence).above(0.0).below(1.0),
        real_param!("perception.ground.inlier_m", "RANSAC inlier distance to the plane, m", ground.inlier_m).above(0.0).below(1.0).unit("m"),
        real_param!("perception.ground.prior_deg", "largest angle of the ground normal from the IMU's up, degrees", ground.prior_deg).above(0.0).max(90.0).unit("degrees"),
        real_param!("perception.ground.ground_band_m", "points within this height of the plane are ground, m", ground.ground_band_m).above(0.0).unit("m"),
        real_param!("perception.ground.hole_depth_m", "points lower than this below the plane are holes, m", ground.hole_depth_m).above(0.0).unit("m"),
        real_param!("perception.ground.max_height_m", "points higher than this are ignored (above head height), m", ground.max_height_m).above_param("ground.ground_band_m", |p| p.ground.ground_band_m as f64).unit("m"),
        integer_param!("perception.ground.score_stride", "score RANSAC hypotheses on every n-th point", ground.score_stride).min(1.0),
        real_param!("perception.cluster.voxel_m", "voxel edge of the connected-components clustering, m", cluster.voxel_m).min(0.01).max(2.0).unit("m"),
        integer_param!("perception.cluster.min_points", "clusters with fewer points are clutter", cluster.min_points),
        Param::<Self>::other("perception.structure.enabled", ParamKind::Flag, "merge the pieces of walls and kerbs into structure segments (tracked and scored as structure)"),
        real_param!("perception.structure.piece_lateral_m", "a cluster is a piece of structure when its footprint's σ across its axis is at most this, m", structure.piece_lateral_m).min(0.0),
        real_param!("perception.structure.seed_length_m", "a piece at least this long can start a segment, m", structure.seed_length_m).min(0.0),
        real_param!("perception.structure.line_gate_m", "a piece joins a segment's line when its mean is within this of it, m", structure.line_gate_m).min(0.0),
        real_param!("perception.structure.max_angle_deg", "...and, when elongated, its axis is within this angle of the line's, degrees", structure.max_angle_deg).min(0.0),
        real_param!("perception.structure.angular_step_rad", "the depth sampling's angular step (sets the sample spacing r·Δθ/sin α along a surface), rad", structure.angular_step_rad).min(0.0),
        real_param!("perception.structure.gap_factor", "gaps along a line up to this multiple of the sample spacing are sampling, not real", structure.gap_factor).min(0.0),
        real_param!("perception.structure.min_gap_m", "gaps up to this always join, m", structure.min_gap_m).min(0.0),
        real_param!("perception.structure.max_gap_m", "gaps beyond this always split, m", structure.max_gap_m).min(0.0),
        real_param!("perception.structure.min_length_m", "a new segment is at least this long, m", structure.min_length_m).min(0.0),
        real_param!("perception.structure.line_lateral_m", "a segment's σ across its line is at most this, m", structure.line_lateral_m).min(0.0),
        real_param!("perception.structure.min_offset_m", "a segment's line passes at least this far from the wearer (noise smears bodies along the line of sight), m", structure.min_offset_m).min(0.0),
        real_param!("perception.structure.hole_gap_factor", "hole regions closer than this multiple of the ground's sample spacing r²·Δθ/h are one region (0: off)", structure.hole_gap_factor).min(0.0),
        real_param!("perception.structure.camera_height_m", "h of that spacing: the cameras' height above the ground, m", structure.camera_height_m).min(0.0),
        real_param!("perception.structure.continue_length_m", "pieces on last frame's segment stay structure down to this length, m", structure.continue_length_m).min(0.0),
        real_param!("perception.tracker.process_accel", "Kalman random-acceleration density q, m²/s³", tracker.process_accel).above(0.0),
        real_param!("perception.tracker.meas_sigma0_m", "detection σ at zero range, m", tracker.meas_sigma0_m).above(0.0).unit("m"),
        real_param!("perception.tracker.meas_sigma_per_m2", "detection σ growth k in σ0 + k·r², 1/m", tracker.meas_sigma_per_m2).min(0.0),
        real_param!("perception.tracker.init_speed_sigma", "σ of a new track's velocity, m/s", tracker.init_speed_sigma).above(0.0),
        real_param!("perception.tracker.gate_chi2", "Mahalanobis² gate (9.21 = 99 %)", tracker.gate_chi2).above(0.0),
        integer_param!("perception.tracker.confirm_hits", "hits before a track is reported", tracker.confirm_hits).min(1.0).max(1000.0),
        integer_param!("perception.tracker.max_misses", "consecutive misses before a track is deleted", tracker.max_misses).min(0.0).max(1000.0),
        real_param!("perception.tracker.hold.unseen_s", "a confirmed track predicted outside the cameras' view coasts this long without counting misses, s (0: off)", tracker.hold.unseen_s).min(0.0).max(60.0).unit("s"),
        real_param!("perception.tracker.hold.half_angle_deg", "the cameras' view for that: within this angle of straight ahead, degrees", tracker.hold.half_angle_deg).min(0.0).max(180.0).unit("degrees"),
        real_param!("perception.tracker.hold.near_m", "...and at least this far from the wearer, m", tracker.hold.near_m).min(0.0).max(10.0).unit("m"),
        integer_param!("perception.tracker.hold.min_hits", "only tracks with at least this many hits are held (behind the Stabilise stage every confirmed track is)", tracker.hold.min_hits).min(0.0).max(1000.0),
        real_param!("perception.tracker.hold.static_s", "a track classed static as it leaves the view coasts at the wearer's walking velocity instead of its own, this long at most, s (0: off)", tracker.hold.static_s).min(0.0).max(600.0).unit("s"),
        real_param!("perception.motion.max_sigma_mps", "a track's velocity σ at most this to be classed static or moving, m/s", motion.max_sigma_mps).above(0.0).max(100.0).unit("m/s"),
        real_param!("perception.motion.lateral_mps", "a track that may stand still moves across the walking direction at most this fast, m/s", motion.lateral_mps).min(0.0).max(100.0).unit("m/s"),
        real_param!("perception.motion.max_speed_mps", "...and back along it at most this fast (a brisk walk), m/s", motion.max_speed_mps).min(0.0).max(100.0).unit("m/s"),
        real_param!("perception.motion.min_walking_mps", "while the accelerometer shows steps, the slowest walking speed, m/s", motion.min_walking_mps).min(0.0).max(100.0).unit("m/s"),
        real_param!("perception.motion.agree_mps", "such tracks within this of each other's speed agree on the wearer's walking speed, m/s", motion.agree_mps).above(0.0).max(100.0).unit("m/s"),
        real_param!("perception.motion.static_mps", "a track within this of the static velocity (−u, 0) is static, m/s", motion.static_mps).above(0.0).max(100.0).unit("m/s"),
        Param::<Self>::other("perception.motion.snap_static", ParamKind::Flag, "tracks classed static are reported at the static velocity (−u, 0) and the turn's apparent motion instead of their own estimate"),
        real_param!("perception.motion.tau_s", "time constant of the smoothed walking speed, s (0: this frame's)", motion.tau_s).min(0.0).max(60.0).unit("s"),
        real_param!("perception.motion.keep_s", "the walking speed is forgotten after this long without static-looking tracks, s", motion.keep_s).min(0.0).max(3600.0).unit("s"),
        real_param!("perception.attitude.kp", "IMU attitude: gravity correction gain, 1/s", attitude.kp).min(0.0),
        real_param!("perception.attitude.ki", "IMU attitude: gyro bias gain, 1/s²", attitude.ki).min(0.0),
        real_param!("perception.attitude.init_s", "IMU attitude: levelling window, s", attitude.init_s).min(0.0).unit("s"),
        real_param!("perception.attitude.max_gap_s", "IMU attitude: longest gap integrated through, s", attitude.max_gap_s).above(0.0).unit("s"),
        real_param!("perception.attitude.stride_s", "stride period assumed until the steps give the wearer's, s (0: no walking frame; at least 0.8)", attitude.stride_s).min(0.0).max(1.44).unit("s"),
    ];
}

/// The vest's attitude (the IMU filter) and how it turned since the last
/// frame: written by Fuse, read by Track.
#[derive(Resource, Default)]
pub struct VestMotion {
    /// Gravity and yaw from the gyro and accelerometer.
    pub attitude: AttitudeFilter,
    /// Yaw of the vest since the last frame, rad (0 across an IMU gap).
    pub frame_yaw: f64,
    /// Smoothed yaw rate, rad/s.
    pub turn_rate: f64,
    /// The walking direction, from the torso's yaw.
    pub heading: WalkingHeading,
    /// The wearer's step period, from the accelerometer.
    pub steps: StepPeriod,
    /// Whether the accelerometer shows steps at the last frame (`None`
    /// until its window is full).
    pub stepping: Option<bool>,
    /// The torso's yaw from the walking direction at the last frame, rad:
    /// the cloud is turned back by it.
    pub swing: f64,
}

/// The last ground plane found; kept through frames without one.
#[derive(Resource, Default, Clone, Copy, Debug)]
pub struct GroundEstimate(pub Option<GroundPlane>);

/// Fuse's reused buffers: the voxel grid and, for the mask experiments,
/// each fused point's instance label (read by Segment).
#[derive(Resource, Default)]
pub struct FuseBuffers {
    labels: Vec<u16>,
    voxel: VoxelGrid,
    scratch: FuseScratch,
}

/// This frame's clusters and hole regions (each also a `DetectedCluster`
/// entity), with the Cluster stage's reused buffers.
#[derive(Resource, Default)]
pub struct ClusterSet {
    /// Object clusters (3D, or grouped by instance mask).
    pub clusters: Vec<Cluster>,
    /// Hole regions (z = 0).
    pub holes: Vec<Cluster>,
    /// Static structure: object clusters merged into line segments.
    pub segments: Vec<StructureSegment>,
    /// Per object cluster, whether it is part of a segment.
    pub absorbed: Vec<bool>,
    structure_scratch: StructureScratch,
    hole_parent: Vec<usize>,
    hole_points: Vec<Vec3>,
    /// One `DetectedCluster` entity per cluster, then per hole region, in
    /// the order of `clusters` and `holes` (what the Track stage reads).
    pub entities: Vec<Entity>,
    groups: BTreeMap<u16, ClusterAcc>,
    scratch: ClusterScratch,
}

/// The perception stages (Fuse, Segment, Cluster, Track, Stabilise) and their resources.
pub struct PerceptionPlugin;

impl Plugin for PerceptionPlugin {
    fn build(&self, app: &mut App) {
        app.init_resource::<PerceptionParams>()
            .init_resource::<VestMotion>()
            .init_resource::<GroundEstimate>()
            .init_resource::<FuseBuffers>()
            .init_resource::<ClusterSet>()
            .init_resource::<TrackStage>()
            .init_resource::<Stabiliser>()
            .init_resource::<TrackEntityOrder>()
            .init_resource::<DepthFrames>()
            .init_resource::<ImuSamples>()
            .init_resource::<SceneCloud>()
            .init_resource::<Detections>()
            .init_resource::<Degraded>()
            .init_resource::<Segmentation>();
        app.add_systems(
            Update,
            (start_filters.run_if(resource_changed::<PerceptionParams>), fuse).chain().in_set(PedriskSet::Fuse),
        )
        .add_systems(Update, segment.in_set(PedriskSet::Segment))
        .add_systems(Update, detect.in_set(PedriskSet::Cluster))
        .add_systems(Update, track.in_set(PedriskSet::Track))
        .add_systems(
            Update,
            ((stabilise_predict, jpda_associate, stabilise_update).chain().run_if(stabilising), publish_tracks)
                .chain()
                .in_set(PedriskSet::Stabilise),
        );
    }
}

/// (Re)starts the attitude filter and the trackers with the parameters:
/// before the first frame, and whenever `PerceptionParams` change (the
/// tracks of the old trackers end with them).
pub fn start_filters(
    mut commands: Commands,
    params: Res<PerceptionParams>,
    mut motion: ResMut<VestMotion>,
    mut tracking: ResMut<TrackStage>,
    mut stabiliser: ResMut<Stabiliser>,
    mut entities: ResMut<TrackEntityOrder>,
) {
    motion.attitude = AttitudeFilter::new(params.attitude);
    motion.heading = WalkingHeading::new(params.attitude.stride_s);
    motion.steps = StepPeriod::new();
    motion.stepping = None;
    motion.swing = 0.0;
    *tracking = TrackStage::new(&params);
    *stabiliser = Stabiliser::new(&params);
    entities.clear(|e| {
        commands.entity(e).despawn();
    });
}

/// The Fuse stage: IMU attitude, every camera deprojected and levelled into
/// one cloud (through the voxel grid when clustering).
#[allow(clippy::too_many_arguments, reason = "a system's parameters are what it reads and writes")]
pub fn fuse(
    params: Res<PerceptionParams>,
    mode: Res<Segmentation>,
    frames: Res<DepthFrames>,
    imu: Res<ImuSamples>,
    mut motion: ResMut<VestMotion>,
    mut buffers: ResMut<FuseBuffers>,
    mut cloud: ResMut<SceneCloud>,
    mut degraded: ResMut<Degraded>,
) {
    let motion = &mut *motion;
    let state = &mut *buffers;
    let (gaps, yaw) = (motion.attitude.gaps, motion.attitude.yaw_rad);
    for (t, g, a) in &imu.samples {
        let before = motion.attitude.gaps;
        motion.attitude.update(*t, *g, *a);
        if motion.attitude.gaps != before {
            motion.heading.reset();
            motion.steps.reset();
        }
        motion.heading.push(*t, motion.attitude.yaw_rad);
        motion.steps.push(*t, *a);
    }
    // A stride is two steps; without a clear step rhythm the last stride stays.
    let step = motion.steps.period_s();
    if let Some(step) = step {
        motion.heading.set_stride(2.0 * step);
    }
    motion.stepping = if step.is_some() { Some(true) } else { motion.steps.is_full().then_some(false) };
    // Level the vest frame: rotate the estimated up onto z, keeping the yaw.
    let level = frames
        .imu_camera
        .and_then(|c| frames.cameras.get(c))
        .and_then(|c| c.model)
        .filter(|_| motion.attitude.is_level())
        .map(|m| {
            let r = m.ego_from_camera.matrix3;
            let up_imu = motion.attitude.up_in_imu().as_vec3();
            let up_vest = (r * glam::Vec3A::from(up_imu)).into();
            Quat::from_rotation_arc(up_vest, Vec3::Z)
        });
    // The cloud is held in the walking direction: the torso's swing about it
    // is turned back (only with the levelling, which it is part of). The
    // frame's turn since the last frame is the torso's less the change of
    // that swing; none across a gap.
    let swing = match motion.heading.walking_yaw() {
        Some(walking) if params.yaw_compensation && level.is_some() => motion.attitude.yaw_rad - walking,
        _ => 0.0,
    };
    motion.frame_yaw = if motion.attitude.gaps == gaps && params.yaw_compensation {
        motion.attitude.yaw_rad - yaw - (swing - motion.swing)
    } else {
        0.0
    };
    motion.swing = swing;
    degraded.imu_gap = motion.attitude.gaps > gaps || !motion.attitude.is_level();
    let level = level.map_or(Quat::IDENTITY, |level| Quat::from_rotation_z(swing as f32) * level);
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
            let sampling =
                FuseSampling { stride, samples_per_voxel: params.samples_per_voxel, voxel_m: params.voxel_m };
            fuse_image(&model, &cam.depth, sampling, range, level, &mut state.voxel, &mut state.scratch);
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

/// The Segment stage: the ground plane, and each point as ground, object or hole.
#[allow(clippy::too_many_arguments, reason = "a system's parameters are what it reads and writes")]
pub fn segment(
    params: Res<PerceptionParams>,
    mode: Res<Segmentation>,
    clock: Res<FrameClock>,
    fused: Res<FuseBuffers>,
    mut ground: ResMut<GroundEstimate>,
    mut cloud: ResMut<SceneCloud>,
    mut degraded: ResMut<Degraded>,
    mut scratch: Local<GroundScratch>,
) {
    let cloud = &mut *cloud;
    let plane = fit_ground(&cloud.points, Vec3::Z, ground.0, &params.ground, clock.index ^ 0x5eed, &mut scratch);
    degraded.no_ground = plane.is_none();
    if plane.is_some() {
        ground.0 = plane;
    }
    cloud.objects.clear();
    cloud.holes.clear();
    cloud.object_labels.clear();
    // Without ground this frame, the last plane still classifies (or none:
    // then nothing is an object, rather than everything).
    let Some(plane) = ground.0 else { return };
    let masks = *mode == Segmentation::Masks && fused.labels.len() == cloud.points.len();
    for (i, p) in cloud.points.iter().enumerate() {
        match classify(*p, &plane, &params.ground) {
            PointClass::Object => {
                cloud.objects.push(*p);
                if masks {
                    cloud.object_labels.push(fused.labels[i]);
                }
            }
            PointClass::Hole => cloud.holes.push(*p),
            _ => {}
        }
    }
}

/// The Cluster stage: object clusters and hole regions, their detection
/// points, and one `DetectedCluster` entity each.
#[allow(clippy::too_many_arguments, reason = "a system's parameters are what it reads and writes")]
pub fn detect(
    mut commands: Commands,
    params: Res<PerceptionParams>,
    mode: Res<Segmentation>,
    cloud: Res<SceneCloud>,
    motion: Res<VestMotion>,
    mut set: ResMut<ClusterSet>,
    mut detections: ResMut<Detections>,
    mut entities: Query<&mut DetectedCluster>,
) {
    let state = &mut *set;
    match *mode {
        Segmentation::Clusters => {
            cluster_points(&cloud.objects, &params.cluster, &mut state.scratch, &mut state.clusters)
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
    cluster_points(&state.hole_points, &hole_params, &mut state.scratch, &mut state.holes);
    // The rows of a far drop-off are one region (see `merge_hole_regions`).
    merge_hole_regions(&mut state.holes, &params.structure, &mut state.hole_parent);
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
    // Pieces of one wall or kerb become one segment, detected at its
    // nearest point by the structure tracker; they are not objects.
    find_segments(
        &state.clusters,
        &params.structure,
        motion.frame_yaw,
        &mut state.structure_scratch,
        &mut state.segments,
        &mut state.absorbed,
    );
    detections.structure.clear();
    detections.structure.extend(state.segments.iter().map(|g| g.nearest));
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
    let absorbed = state.absorbed.iter().copied().chain(std::iter::repeat(false));
    let all = state.clusters.iter().map(|c| (c, false)).chain(state.holes.iter().map(|h| (h, true)));
    let mut used = 0;
    for (((c, hole), &detection), structure) in all.zip(&detections.positions).zip(absorbed) {
        let data = DetectedCluster {
            centroid: c.centroid,
            nearest_xy: c.nearest_xy,
            min: c.min,
            max: c.max,
            points: c.points,
            hole,
            structure,
            detection,
        };
        match state.entities.get(used) {
            Some(&e) => {
                if let Ok(mut d) = entities.get_mut(e) {
                    *d = data;
                }
            }
            None => {
                let e = commands.spawn(data).id();
                state.entities.push(e);
            }
        }
        used += 1;
    }
    for e in state.entities.drain(used..) {
        commands.entity(e).despawn();
    }
}

/// The trackers whose tracks are entities: the Track stage's three (the
/// one `perception.tracking` names runs, beside the structure tracker) and
/// the Stabilise stage's.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum TrackerSlot {
    /// The Track stage's Kalman tracker.
    Kalman,
    /// The Track stage's particle filter + JPDA.
    Particles,
    /// The Track stage's structure tracker (ids from `STRUCTURE_ID_BASE`).
    Structure,
    /// The Stabilise stage's particle filter + JPDA.
    Stabilised,
}

impl TrackerSlot {
    /// The trackers whose confirmed tracks become the assessed states with
    /// `params`: the object tracker (or, stabilised, its re-tracking) and
    /// the structure tracker, whose segments are not re-tracked.
    pub fn reported(params: &PerceptionParams) -> [Self; 2] {
        let objects = match params.tracking {
            TrackerKind::Kalman => Self::Kalman,
            TrackerKind::Particle => Self::Particles,
        };
        [if params.stabilise { Self::Stabilised } else { objects }, Self::Structure]
    }
}

/// What a tracker reports of a track: (id, state, covariance) once it is
/// confirmed, with the apparent motion −ω × p of the wearer's turn at
/// `turn_rate` ω (rad/s, the Track stage's trackers; `None` for the
/// Stabilise stage's, whose input already has it) added to its velocity.
pub trait ReportedTrack {
    /// The report, or `None` while the track is tentative.
    fn report(&self, turn_rate: Option<f64>) -> Option<(u32, ObjectState, PosVelCovariance)>;
}

fn with_turn(mut s: ObjectState, w: Option<f64>) -> ObjectState {
    if let Some(w) = w {
        s.v -= w * DVec2::new(-s.p.y, s.p.x);
    }
    s
}

impl TrackerSlot {
    /// The turn rate `slot`'s reports take (see [`ReportedTrack`]).
    fn turn_rate(self, turn_rate: f64) -> Option<f64> {
        (self != Self::Stabilised).then_some(turn_rate)
    }
}

impl ReportedTrack for KalmanTrack {
    fn report(&self, w: Option<f64>) -> Option<(u32, ObjectState, PosVelCovariance)> {
        self.confirmed.then(|| (self.id, with_turn(self.state(), w), self.covariance().1))
    }
}

impl ReportedTrack for ParticleTrack {
    fn report(&self, w: Option<f64>) -> Option<(u32, ObjectState, PosVelCovariance)> {
        self.confirmed.then(|| (self.id, with_turn(self.state(), w), self.covariance().1))
    }
}

impl ReportedTrack for TrackFilter {
    fn report(&self, w: Option<f64>) -> Option<(u32, ObjectState, PosVelCovariance)> {
        match self {
            TrackFilter::Kalman(t) => t.report(w),
            TrackFilter::Particles(t) => t.report(w),
        }
    }
}

/// The Track and Stabilise stages' tracks, wherever they are kept: track
/// entities in the schedule ([`EntityStageTracks`]), vectors where a
/// source tracks without a `World` ([`VecTracks`]).
pub trait StageTracks {
    /// The Kalman tracker's.
    fn kalman(&mut self) -> impl TrackStore<KalmanTrack> + '_;
    /// The particle tracker's.
    fn particles(&mut self) -> impl TrackStore<ParticleTrack> + '_;
    /// The structure tracker's.
    fn structure(&mut self) -> impl TrackStore<KalmanTrack> + '_;
    /// The Stabilise stage's.
    fn stabilised(&mut self) -> impl TrackStore<ParticleTrack> + '_;
}

/// The stages' tracks in vectors, oldest first.
#[derive(Clone, Debug, Default)]
pub struct VecTracks {
    /// The Kalman tracker's.
    pub kalman: Vec<KalmanTrack>,
    /// The particle tracker's.
    pub particles: Vec<ParticleTrack>,
    /// The structure tracker's.
    pub structure: Vec<KalmanTrack>,
    /// The Stabilise stage's.
    pub stabilised: Vec<ParticleTrack>,
}

impl StageTracks for VecTracks {
    fn kalman(&mut self) -> impl TrackStore<KalmanTrack> + '_ {
        &mut self.kalman
    }
    fn particles(&mut self) -> impl TrackStore<ParticleTrack> + '_ {
        &mut self.particles
    }
    fn structure(&mut self) -> impl TrackStore<KalmanTrack> + '_ {
        &mut self.structure
    }
    fn stabilised(&mut self) -> impl TrackStore<ParticleTrack> + '_ {
        &mut self.stabilised
    }
}

impl VecTracks {
    /// The reported trackers' confirmed tracks (see [`TrackerSlot::reported`]).
    pub fn report(
        &self,
        params: &PerceptionParams,
        turn_rate: f64,
        mut out: impl FnMut(u32, ObjectState, PosVelCovariance),
    ) {
        for slot in TrackerSlot::reported(params) {
            let w = slot.turn_rate(turn_rate);
            let mut each = |r: Option<(u32, ObjectState, PosVelCovariance)>| {
                if let Some((id, s, c)) = r {
                    out(id, s, c);
                }
            };
            match slot {
                TrackerSlot::Kalman => self.kalman.iter().for_each(|t| each(t.report(w))),
                TrackerSlot::Particles => self.particles.iter().for_each(|t| each(t.report(w))),
                TrackerSlot::Structure => self.structure.iter().for_each(|t| each(t.report(w))),
                TrackerSlot::Stabilised => self.stabilised.iter().for_each(|t| each(t.report(w))),
            }
        }
    }
}

/// Every tracker's track entities, oldest first, the ones that ended this
/// frame, and the publishing stage's buffer.
#[derive(Resource, Default)]
pub struct TrackEntityOrder {
    slots: [TrackEntities; 4],
    ended: EndedTracks,
    new: Vec<(u32, Entity, ObjectState, PosVelCovariance, TrackerSlot)>,
}

impl TrackEntityOrder {
    /// Forgets every track, giving each entity to `despawn`.
    pub fn clear(&mut self, mut despawn: impl FnMut(Entity)) {
        for s in &mut self.slots {
            s.order.drain(..).for_each(&mut despawn);
        }
        self.ended.0.drain(..).for_each(|(_, e)| despawn(e));
    }
}

/// What a tracking system needs to change the track entities: their
/// filters, the trackers' entity lists, and commands to spawn new tracks.
#[derive(bevy_ecs::system::SystemParam)]
pub struct TrackEntityAccess<'w, 's> {
    commands: Commands<'w, 's>,
    order: ResMut<'w, TrackEntityOrder>,
    filters: Query<'w, 's, &'static mut TrackFilter>,
}

impl<'w, 's> TrackEntityAccess<'w, 's> {
    /// The stages' tracks, as the filters see them.
    pub fn tracks(&mut self) -> EntityStageTracks<'_, 'w, 's, 'w, 's> {
        EntityStageTracks { order: &mut self.order, filters: &mut self.filters, commands: &mut self.commands }
    }
}

/// [`StageTracks`] over the track entities.
pub struct EntityStageTracks<'a, 'w, 's, 'cw, 'cs> {
    /// The entities of each tracker.
    pub order: &'a mut TrackEntityOrder,
    /// Every track entity's filter.
    pub filters: &'a mut Query<'w, 's, &'static mut TrackFilter>,
    /// For spawning new tracks.
    pub commands: &'a mut Commands<'cw, 'cs>,
}

impl<'w, 's, 'cw, 'cs> EntityStageTracks<'_, 'w, 's, 'cw, 'cs> {
    fn slot(&mut self, slot: TrackerSlot) -> EntityTracks<'_, 'w, 's, 'cw, 'cs> {
        let order = &mut *self.order;
        EntityTracks {
            entities: &mut order.slots[slot as usize],
            ended: &mut order.ended,
            filters: &mut *self.filters,
            commands: &mut *self.commands,
        }
    }
}

impl StageTracks for EntityStageTracks<'_, '_, '_, '_, '_> {
    fn kalman(&mut self) -> impl TrackStore<KalmanTrack> + '_ {
        self.slot(TrackerSlot::Kalman)
    }
    fn particles(&mut self) -> impl TrackStore<ParticleTrack> + '_ {
        self.slot(TrackerSlot::Particles)
    }
    fn structure(&mut self) -> impl TrackStore<KalmanTrack> + '_ {
        self.slot(TrackerSlot::Structure)
    }
    fn stabilised(&mut self) -> impl TrackStore<ParticleTrack> + '_ {
        self.slot(TrackerSlot::Stabilised)
    }
}

/// The Track stage's filters (the one `perception.tracking` names runs),
/// its detection buffers, and the time of the last frame. The tracks are
/// entities ([`TrackEntityOrder`]).
#[derive(Resource, Default)]
pub struct TrackStage {
    /// Constant-velocity Kalman filters with Hungarian assignment.
    pub kalman: KalmanFilterBank,
    /// The particle filter + JPDA, when it is the tracker.
    pub particles: ParticleFilterBank,
    /// Static structure segments' nearest points, tracked on their own (a
    /// Kalman filter whatever the object tracker), with ids from
    /// `STRUCTURE_ID_BASE`.
    pub structure: KalmanFilterBank,
    /// This frame's detections, gathered from the cluster entities.
    detections: Vec<DVec2>,
    structure_detections: Vec<DVec2>,
    last_t: Option<f64>,
    /// Seconds since the last frame.
    pub dt: f64,
    /// The wearer's walking speed as the static tracks show it, which
    /// classes each reported track static or moving.
    pub walking: WalkingSpeed,
}

/// The Track stage: this frame's detections (the Cluster stage's entities)
/// into the configured tracker, turned by the vest's yaw; the tracks are
/// entities with their filter state.
#[allow(clippy::too_many_arguments, reason = "a system's parameters are what it reads and writes")]
pub fn track(
    params: Res<PerceptionParams>,
    clock: Res<FrameClock>,
    clusters: Res<ClusterSet>,
    detected: Query<&DetectedCluster>,
    mut motion: ResMut<VestMotion>,
    mut tracking: ResMut<TrackStage>,
    mut entities: TrackEntityAccess,
    mut heading: ResMut<EgoHeading>,
) {
    // The detections are the Cluster stage's entities, in its order
    // (clusters, then hole regions). The buffer is moved out and back so
    // that it is reused without borrowing the stage twice.
    let mut detections = std::mem::take(&mut tracking.detections);
    detections.clear();
    detections.extend(
        clusters
            .entities
            .iter()
            .filter_map(|&e| detected.get(e).ok())
            .filter(|c| is_object_detection(c, params.hole_edge_m))
            .map(|c| c.detection),
    );
    let mut structure = std::mem::take(&mut tracking.structure_detections);
    structure.clear();
    structure.extend(clusters.segments.iter().map(|g| g.nearest));
    tracking.step(&params, &mut motion, clock.t_s(), clock.dt_s, &detections, &structure, &mut entities.tracks());
    // The tracks turn by the frame's yaw; its sum is the frame the track
    // histories are kept in.
    heading.0 += motion.frame_yaw;
    tracking.detections = detections;
    tracking.structure_detections = structure;
}

/// Whether a cluster of the Cluster stage is a detection of the object
/// tracker: not a piece of structure (the structure tracker's), and not a
/// hole region cut by the view's lower edge (nearest point nearer than
/// `hole_edge_m`, see [`PerceptionParams::hole_edge_m`]).
pub fn is_object_detection(c: &DetectedCluster, hole_edge_m: f64) -> bool {
    let cut = c.hole && c.detection.length() < hole_edge_m;
    !(c.structure || cut)
}

impl TrackStage {
    /// The filters started with `params`, before any frame.
    pub fn new(params: &PerceptionParams) -> Self {
        // `hold.min_hits` keeps a held track whose velocity is barely known
        // from being reported and warned on. Behind the Stabilise stage the
        // Kalman tracks are not reported, and held ones are not fed on, so
        // that reason does not arise there, and holding every confirmed
        // track keeps it for when its object is seen again (generated
        // validation split, experiment 5 Hyst+JPDAF Risk: 63.65 with every
        // track held, 63.49 with min_hits 6; docs/perception.md).
        let mut tracker = params.tracker;
        if params.stabilise {
            tracker.hold.min_hits = 0;
        }
        Self {
            kalman: KalmanFilterBank::new(tracker),
            particles: ParticleFilterBank::new(params.particle),
            structure: KalmanFilterBank::with_first_id(params.tracker, pedrisk_components::STRUCTURE_ID_BASE),
            walking: WalkingSpeed::new(params.motion),
            ..Self::default()
        }
    }

    /// One frame of the Track stage, shared by the system and by sources
    /// that bring their own detections (experiment 1 through the tracker):
    /// `detections` at sensor time `t` (s) into the configured tracker,
    /// turned by `motion.frame_yaw`, and `structure` (segments' nearest
    /// points) into the structure tracker. `nominal_dt` is the step assumed
    /// before the first frame.
    #[allow(clippy::too_many_arguments, reason = "one frame's inputs, shared by the system and the sources")]
    pub fn step(
        &mut self,
        params: &PerceptionParams,
        motion: &mut VestMotion,
        t: f64,
        nominal_dt: f64,
        detections: &[DVec2],
        structure: &[DVec2],
        tracks: &mut impl StageTracks,
    ) {
        let dt = self.last_t.map_or(nominal_dt, |last| t - last);
        self.last_t = Some(t);
        self.dt = dt;
        match params.tracking {
            TrackerKind::Kalman => {
                let mut tracks = tracks.kalman();
                KalmanFilterBank::rotate_frame(&mut tracks, motion.frame_yaw);
                self.kalman.hold_in_walking_frame(&mut tracks, &self.walking);
                self.kalman.step(&mut tracks, dt, detections);
            }
            TrackerKind::Particle => {
                let mut tracks = tracks.particles();
                ParticleFilterBank::rotate_frame(&mut tracks, motion.frame_yaw);
                self.particles.hold_in_walking_frame(&mut tracks, &self.walking);
                self.particles.step(&mut tracks, dt, detections);
            }
        }
        // Structure only when there is some, so that runs without it keep
        // the tracker's state (and its outputs) as before.
        let mut segments = tracks.structure();
        if !structure.is_empty() || !segments.is_empty() {
            KalmanFilterBank::rotate_frame(&mut segments, motion.frame_yaw);
            self.structure.step(&mut segments, dt, structure);
        }
        // The tracks' velocities are relative to a frame that does not turn;
        // the assessment's ego frame turns with the wearer's walking direction,
        // which adds −ω × p (`turn_rate`). ω is the yaw rate smoothed over
        // about a stride, so that the torso's oscillation stays out and real
        // turns go in.
        if dt > 0.0 && params.turn_tau_s > 0.0 {
            let a = (dt / params.turn_tau_s).min(1.0);
            motion.turn_rate += a * (motion.frame_yaw / dt - motion.turn_rate);
        }
    }

    /// ω of the apparent motion −ω × p added to the Track stage's reported
    /// velocities, rad/s (0 unless `perception.turn_tau_s` smooths it).
    pub fn turn_rate(params: &PerceptionParams, motion: &VestMotion) -> f64 {
        if params.turn_tau_s > 0.0 { motion.turn_rate } else { 0.0 }
    }
}

/// Inserts what the Track and Stabilise stages read and write, started
/// with `params`, into a `World` that runs only those stages (tests,
/// benches, hosts that bring their own detections as `DetectedCluster`
/// entities listed in `ClusterSet::entities`).
pub fn insert_tracking_resources(world: &mut World, params: PerceptionParams) {
    world.insert_resource(params);
    world.insert_resource(TrackStage::new(&params));
    world.insert_resource(Stabiliser::new(&params));
    world.init_resource::<TrackEntityOrder>();
    world.init_resource::<VestMotion>();
    world.init_resource::<ClusterSet>();
    world.init_resource::<FrameClock>();
    world.init_resource::<EgoHeading>();
}

/// The Stabilise stage's particle filter + JPDA, re-tracking the Track
/// stage's output (`perception.stabilise`).
#[derive(Resource, Default)]
pub struct Stabiliser {
    /// The re-tracking filter.
    pub bank: ParticleFilterBank,
    positions: Vec<DVec2>,
    velocities: Vec<DVec2>,
}

/// The Stabilise stage's first system (`perception.stabilise`): the Track
/// stage's confirmed object tracks' positions become the detections of a
/// particle filter with JPDA (BRIEF §6, as post-processing), whose tracks
/// are predicted here, associated by [`jpda_associate`] and updated by
/// [`stabilise_update`]; they are reported instead of the Track stage's.
pub fn stabilise_predict(
    params: Res<PerceptionParams>,
    motion: Res<VestMotion>,
    tracking: Res<TrackStage>,
    mut stabiliser: ResMut<Stabiliser>,
    mut entities: TrackEntityAccess,
) {
    stabiliser.predict(&params, motion.frame_yaw, &tracking, &mut entities.tracks());
}

/// The Stabilise stage's JPDA: gathers the re-tracked tracks (gate
/// clusters of tracks sharing detections, each solved on its own) and
/// computes their association marginals.
pub fn jpda_associate(mut stabiliser: ResMut<Stabiliser>, mut entities: TrackEntityAccess) {
    stabiliser.bank.associate(&entities.tracks().stabilised());
}

/// The Stabilise stage's update: reweighting by the marginals, births,
/// deletions and merges.
pub fn stabilise_update(mut stabiliser: ResMut<Stabiliser>, mut entities: TrackEntityAccess) {
    stabiliser.bank.update(&mut entities.tracks().stabilised());
}

/// Whether the Stabilise stage runs (`perception.stabilise`).
pub fn stabilising(params: Res<PerceptionParams>) -> bool {
    params.stabilise
}

impl Stabiliser {
    /// The re-tracking filter started with `params`, before any frame.
    pub fn new(params: &PerceptionParams) -> Self {
        Self { bank: ParticleFilterBank::new(params.particle), positions: Vec::new(), velocities: Vec::new() }
    }

    /// One frame: the Track stage's confirmed object tracks (positions,
    /// and velocities for births) re-tracked after the vest turned by
    /// `frame_yaw`, the Track stage's `dt` s after the last, with its
    /// walking speed (the three systems' work in one call).
    pub fn step(
        &mut self,
        params: &PerceptionParams,
        frame_yaw: f64,
        stage: &TrackStage,
        tracks: &mut impl StageTracks,
    ) {
        self.predict(params, frame_yaw, stage, tracks);
        self.bank.associate(&tracks.stabilised());
        self.bank.update(&mut tracks.stabilised());
    }

    /// The first phase of [`Self::step`]. Structure is static and already
    /// one track per segment: it is not re-tracked. A track the Track stage
    /// holds outside the cameras' view (`hold`) is a prediction, not a
    /// measurement: it is not a detection here (the re-tracking filter
    /// holds its own tracks; fed both, a held track was held twice and
    /// outlived its object: experiment 5's Hyst+JPDAF Risk 72.2 with both,
    /// 74.5 with this filter's hold alone).
    pub fn predict(
        &mut self,
        params: &PerceptionParams,
        frame_yaw: f64,
        stage: &TrackStage,
        tracks: &mut impl StageTracks,
    ) {
        fn confirmed_states<T>(
            tracks: &impl TrackStore<T>,
            s: impl Fn(&T) -> Option<(DVec2, DVec2)>,
            positions: &mut Vec<DVec2>,
            velocities: &mut Vec<DVec2>,
        ) {
            for (p, v) in (0..tracks.len()).filter_map(|i| tracks.get(i)).filter_map(s) {
                positions.push(p);
                velocities.push(v);
            }
        }
        self.positions.clear();
        self.velocities.clear();
        let (positions, velocities) = (&mut self.positions, &mut self.velocities);
        match params.tracking {
            TrackerKind::Kalman => confirmed_states(
                &tracks.kalman(),
                |t| (t.confirmed && t.unseen_s == 0.0).then_some((t.p, t.v)),
                positions,
                velocities,
            ),
            TrackerKind::Particle => confirmed_states(
                &tracks.particles(),
                |t| (t.confirmed && t.unseen_s == 0.0).then(|| t.state()).map(|s| (s.p, s.v)),
                positions,
                velocities,
            ),
        }
        let mut stabilised = tracks.stabilised();
        ParticleFilterBank::rotate_frame(&mut stabilised, frame_yaw);
        self.bank.hold_in_walking_frame(&mut stabilised, &stage.walking);
        self.bank.predict_with_velocities(&mut stabilised, stage.dt, &self.positions, &self.velocities);
    }
}

/// Makes the reported trackers' confirmed tracks the `ObjectState` +
/// `StateCovariance` the assessment reads, on the track entities
/// themselves; despawns the tracks that ended. Ended tracks go first and
/// newly confirmed ones get their state after, each in id order, so that
/// the entities the later stages gather are always in the same order.
#[allow(clippy::type_complexity, reason = "a system's query is what it reads and writes")]
pub fn publish_tracks(
    mut commands: Commands,
    params: Res<PerceptionParams>,
    motion: Res<VestMotion>,
    mut tracking: ResMut<TrackStage>,
    mut order: ResMut<TrackEntityOrder>,
    mut tracks: Query<(&TrackFilter, Option<&mut ObjectState>, Option<&mut StateCovariance>, Option<&mut TrackMotion>)>,
) {
    let order = &mut *order;
    order.ended.0.sort_unstable_by_key(|e| e.0);
    for (_, e) in order.ended.0.drain(..) {
        commands.entity(e).despawn();
    }
    let turn_rate = TrackStage::turn_rate(&params, &motion);
    // The walking speed from this frame's object tracks first, then every
    // track classed by it. Velocities without the turn's apparent motion:
    // standing still reads as (−u, 0) only in a frame that does not turn.
    let unturned = |s: &ObjectState| crate::walking_speed::unturned(s.v, s.p, turn_rate);
    let dt = tracking.dt;
    let walking = &mut tracking.walking;
    // Each track's report once (a particle track's is a mean over its
    // particles): written, and offered towards the walking speed; then every
    // track classed from what was written, once the speed is known.
    walking.begin(motion.stepping);
    order.new.clear();
    for slot in TrackerSlot::reported(&params) {
        let w = slot.turn_rate(turn_rate);
        for &e in &order.slots[slot as usize].order {
            let Ok((filter, state, cov, _)) = tracks.get_mut(e) else { continue };
            let Some((id, s, c)) = filter.report(w) else { continue };
            if slot != TrackerSlot::Structure {
                walking.offer(unturned(&s), c.vv);
            }
            match (state, cov) {
                (Some(mut state), Some(mut cov)) => {
                    *state = s;
                    *cov = StateCovariance(Some(c));
                }
                _ => order.new.push((id, e, s, c, slot)),
            }
        }
    }
    walking.end(dt);
    let class_of = |slot: TrackerSlot, s: &ObjectState, c: &PosVelCovariance| {
        if slot == TrackerSlot::Structure { TrackMotion::Static } else { walking.classify(unturned(s), c.vv) }
    };
    // `motion.snap_static`: a track classed static is reported at the
    // velocity everything standing still has (`WalkingSpeed::static_velocity`).
    // Why: u comes from all the static-looking tracks at once and is
    // smoothed over `tau_s`, so it is steadier than any one track's
    // velocity, whose noise sweeps a pole's predicted path across the
    // wearer's bubble and back (measured in docs/perception.md). The
    // filters keep their own estimates; only the report changes.
    let snapped = |slot: TrackerSlot, class: TrackMotion, s: &mut ObjectState| {
        if slot != TrackerSlot::Structure
            && class == TrackMotion::Static
            && let Some(v) = walking.static_velocity(s.p, turn_rate)
        {
            s.v = v;
        }
    };
    for slot in TrackerSlot::reported(&params) {
        for &e in &order.slots[slot as usize].order {
            if let Ok((_, Some(mut state), Some(cov), Some(mut class))) = tracks.get_mut(e)
                && let StateCovariance(Some(c)) = *cov
            {
                *class = class_of(slot, &state, &c);
                snapped(slot, *class, &mut state);
            }
        }
    }
    order.new.sort_unstable_by_key(|n| n.0);
    for &(_, e, mut s, c, slot) in &order.new {
        let class = class_of(slot, &s, &c);
        snapped(slot, class, &mut s);
        commands.entity(e).insert((s, StateCovariance(Some(c)), class));
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use pedrisk_components::TrackId;

    const DT: f64 = 1.0 / 15.0;

    /// Hole regions cut by the view's lower edge are not detections when
    /// `hole_edge_m` is set; objects that near, and structure, are as before.
    #[test]
    fn hole_regions_cut_by_the_view_are_not_object_detections() {
        let at = |x: f64, hole: bool, structure: bool| DetectedCluster {
            hole,
            structure,
            ..DetectedCluster::at(DVec2::new(x, -0.2))
        };
        assert!(is_object_detection(&at(0.85, true, false), 0.0), "off: every hole region");
        assert!(!is_object_detection(&at(0.85, true, false), 1.0));
        assert!(is_object_detection(&at(1.2, true, false), 1.0));
        assert!(is_object_detection(&at(0.85, false, false), 1.0), "an object that near is seen whole");
        assert!(!is_object_detection(&at(3.0, false, true), 0.0), "structure has its own tracker");
    }

    /// Frame `f`'s detections: two walkers crossing, a pole, a walker who
    /// appears late and leaves early, and frames where one is missed.
    fn detections(f: usize) -> Vec<DVec2> {
        let t = f as f64 * DT;
        let mut z = vec![DVec2::new(6.0 - 1.0 * t, -2.0 + 0.8 * t), DVec2::new(6.0 - 1.0 * t, 2.0 - 0.8 * t)];
        if f % 7 != 3 {
            z.push(DVec2::new(3.0, 1.0));
        }
        if (12..30).contains(&f) {
            z.push(DVec2::new(4.0 + 0.5 * t, -1.0));
        }
        if (38..55).contains(&f) {
            z.push(DVec2::new(2.0, -2.0 + 0.3 * t));
        }
        z
    }

    fn frame_yaw(f: usize) -> f64 {
        0.02 * (f as f64 * 0.7).sin()
    }

    /// Frame `f` through `schedule`: the Cluster stage's output `z` as
    /// entities (last frame's despawned), the clock and the vest's yaw.
    fn run_frame(world: &mut World, schedule: &mut Schedule, f: usize, z: &[DVec2]) -> FrameClock {
        let old = std::mem::take(&mut world.resource_mut::<ClusterSet>().entities);
        for e in old {
            world.despawn(e);
        }
        let spawned: Vec<Entity> =
            z.iter().map(|&detection| world.spawn(DetectedCluster::at(detection)).id()).collect();
        world.resource_mut::<ClusterSet>().entities = spawned;
        let t = f as f64 * DT;
        let clock = FrameClock { index: f as u64, t_ns: (t * 1e9).round() as u64, dt_s: DT };
        *world.resource_mut::<FrameClock>() = clock;
        world.resource_mut::<VestMotion>().frame_yaw = frame_yaw(f);
        schedule.run(world);
        clock
    }

    /// The reported (id, state, covariance) of the track entities, by id.
    fn reported_entities(world: &mut World) -> Vec<(u32, Entity, ObjectState, StateCovariance)> {
        let mut q = world.query::<(Entity, &TrackId, &ObjectState, &StateCovariance, &TrackFilter)>();
        let mut out: Vec<_> = q
            .iter(world)
            .map(|(e, id, s, c, f)| {
                // The state is the entity's own filter's report.
                let (fid, ..) = f.report(Some(0.0)).expect("a reported track is confirmed");
                assert_eq!(fid, id.0);
                (id.0, e, *s, *c)
            })
            .collect();
        out.sort_by_key(|r| r.0);
        out
    }

    /// The schedule's track entities and a source's vectors run the same
    /// filters: their reports agree exactly, frame by frame; a track keeps
    /// its entity for its whole life, tentative tracks are entities without
    /// a state, and ended tracks are despawned.
    #[test]
    fn track_entities_carry_the_filters_and_match_the_vector_path() {
        for (tracking, stabilise) in
            [(TrackerKind::Kalman, false), (TrackerKind::Kalman, true), (TrackerKind::Particle, false)]
        {
            // The filters' own reports: a static track's snapped velocity
            // is the next test's.
            let mut params = PerceptionParams { tracking, stabilise, ..PerceptionParams::default() };
            params.motion.snap_static = false;
            let mut world = World::new();
            insert_tracking_resources(&mut world, params);
            let mut schedule = Schedule::default();
            schedule.add_systems(
                (
                    track,
                    (stabilise_predict, jpda_associate, stabilise_update).chain().run_if(stabilising),
                    publish_tracks,
                )
                    .chain(),
            );
            let (mut stage, mut stabiliser) = (TrackStage::new(&params), Stabiliser::new(&params));
            let (mut motion, mut tracks) = (VestMotion::default(), VecTracks::default());
            let mut lives = BTreeMap::new();
            let mut reported_ids = 0;
            for f in 0..60 {
                let z = detections(f);
                let clock = run_frame(&mut world, &mut schedule, f, &z);
                motion.frame_yaw = frame_yaw(f);
                stage.step(&params, &mut motion, clock.t_s(), DT, &z, &[], &mut tracks);
                if stabilise {
                    stabiliser.step(&params, motion.frame_yaw, &stage, &mut tracks);
                }
                let mut expected = Vec::new();
                tracks.report(&params, TrackStage::turn_rate(&params, &motion), |id, s, c| expected.push((id, s, c)));
                expected.sort_by_key(|r| r.0);

                let got = reported_entities(&mut world);
                let got_values: Vec<_> = got.iter().map(|&(id, _, s, c)| (id, s, c.0)).collect();
                let expected: Vec<_> = expected.into_iter().map(|(id, s, c)| (id, s, Some(c))).collect();
                assert_eq!(got_values, expected, "{tracking:?} stabilise={stabilise} frame {f}");
                for &(id, e, ..) in &got {
                    assert_eq!(*lives.entry(id).or_insert(e), e, "track {id} changed entity");
                }
                reported_ids = reported_ids.max(got.len());
                // Every live track is an entity, tentative ones included,
                // and nothing else carries a filter.
                let live = tracks.kalman.len()
                    + tracks.particles.len()
                    + tracks.structure.len()
                    + if stabilise { tracks.stabilised.len() } else { 0 };
                let mut filters = world.query::<&TrackFilter>();
                assert_eq!(filters.iter(&world).count(), live, "frame {f}");
            }
            assert!(reported_ids >= 3, "{tracking:?}: the scene reports its walkers");
            assert!(lives.len() > reported_ids, "{tracking:?}: some tracks ended and others were born");
        }
    }

    /// With `motion.snap_static`, a track classed static is reported at the
    /// velocity of standing still, (−u, 0) with the turn's apparent motion,
    /// at its own position; every other report is the filter's own, as
    /// without the option. The pole of [`detections`] is static.
    #[test]
    fn static_tracks_are_reported_at_the_walking_speed() {
        let run = |snap_static: bool| {
            let mut params = PerceptionParams { turn_tau_s: 0.5, ..PerceptionParams::default() };
            params.motion.snap_static = snap_static;
            let mut world = World::new();
            insert_tracking_resources(&mut world, params);
            let mut schedule = Schedule::default();
            schedule.add_systems((track, publish_tracks).chain());
            let mut frames = Vec::new();
            for f in 0..60 {
                run_frame(&mut world, &mut schedule, f, &detections(f));
                let u = world.resource::<TrackStage>().walking.speed_mps;
                let w = TrackStage::turn_rate(&params, world.resource::<VestMotion>());
                let mut q = world.query::<(&TrackId, &ObjectState, &TrackMotion)>();
                let mut reports: Vec<_> = q.iter(&world).map(|(id, s, m)| (id.0, *s, *m)).collect();
                reports.sort_by_key(|r| r.0);
                frames.push((u, w, reports));
            }
            frames
        };
        let (on, off) = (run(true), run(false));
        let mut snapped = 0;
        for (f, ((u, w, on), (_, _, off))) in on.iter().zip(&off).enumerate() {
            assert_eq!(on.len(), off.len(), "frame {f}: the same tracks");
            for (&(id, s, class), &(id_off, s_off, class_off)) in on.iter().zip(off) {
                assert_eq!((id, class), (id_off, class_off), "frame {f}");
                assert_eq!(s.p, s_off.p, "frame {f} track {id}: the position is the filter's");
                if class == TrackMotion::Static {
                    let u = u.expect("a static class needs a walking speed");
                    assert_eq!(s.v, DVec2::new(-u, 0.0) - w * DVec2::new(-s.p.y, s.p.x), "frame {f} track {id}");
                    assert_ne!(s.v, s_off.v, "frame {f} track {id}: the filter's own velocity differs");
                    snapped += 1;
                } else {
                    assert_eq!(s.v, s_off.v, "frame {f} track {id}: not static, not snapped");
                }
            }
        }
        assert!(snapped >= 20, "the pole is static in most frames once tracked: {snapped}");
    }
}
