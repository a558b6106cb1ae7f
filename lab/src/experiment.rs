//! The experiment harness: runs episodes through the engine and pools
//! their warning scores. Experiment 1 feeds ground-truth object states
//! (optionally with the paper's noise) straight into Assess.

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Instant;

use bevy_ecs::schedule::IntoScheduleConfigs;
use pedrisk_components::perception::Segmentation;
use pedrisk_components::{FilteredVariant, Method, Variant, WarningScores};
use pedrisk_plugins::foxglove_sink::{FoxglovePlugin, FoxgloveRecorder, RecorderOptions};
use pedrisk_plugins::replay_source::{ReplayIssues, ReplaySource, ReplaySourcePlugin};
use pedrisk_plugins::sim_source::{SimSource, SimSourcePlugin};
use pedrisk_plugins::states_source::{
    StatesFrame, StatesRecorder, StatesRecorderPlugin, StatesSource, StatesSourcePlugin,
};
use pedrisk_plugins::{RunFiles, RunFilesPlugin, StateMode, StateNoise, TruthSource, TruthSourcePlugin};
use pedrisk_scenes::sim::Simulator;
use pedrisk_scenes::sim::render::NoiseProfile;
use pedrisk_scenes::{Episode, Scene};
use pedrisk_systems::metrics::{MotAccumulator, MotScores};
use pedrisk_systems::timing::StageTiming;
use rayon::prelude::*;
use serde::Serialize;

use crate::app::{engine_app, run_headless};
use crate::config::Config;
use crate::error::EngineError;
use crate::report;

/// How to run a batch of episodes.
#[derive(Clone, Debug, Default)]
pub struct RunOptions {
    /// The tf frame that is the ego frame of a replayed recording
    /// (default `base_link`).
    pub base_frame: Option<String>,
    /// `--camera NAME=TOPIC` of a replay: exactly these cameras.
    pub cameras: Vec<(String, String)>,
    pub noise: StateNoise,
    /// Write each episode's files under this directory.
    pub out: Option<PathBuf>,
    /// The experiment (1–5) these episodes belong to.
    pub experiment: u32,
    /// Skip the second, stabilised run of experiments 2–5 and replays (no
    /// Hyst+JPDAF block).
    pub single_pass: bool,
    /// Also write `foxglove.mcap` (Foxglove schemas) beside each episode's files.
    pub foxglove: bool,
    /// Serve the first pass live on ws://127.0.0.1:PORT (Foxglove app).
    pub live_port: Option<u16>,
    /// Write the first pass as a Rerun recording to this file (feature
    /// `rerun`; one episode).
    pub rerun: Option<PathBuf>,
    /// Pace frames at the recording's own rate instead of as fast as possible.
    pub realtime: bool,
    /// One bar per episode in this set (frames done of frames expected).
    pub progress: Option<indicatif::MultiProgress>,
    /// Keep every frame's object states and ground truth in the result, for tuning.
    pub capture: bool,
    /// Keep every frame's cue command (with its sensor time), for `pedrisk cues`.
    pub cues: bool,
    /// Analysis bound: the risk model follows each object's true future
    /// path (ground-truth states only; see `OraclePaths`).
    pub oracle_paths: bool,
}

/// Every frame's cue command, for rendering offline.
#[derive(bevy_ecs::prelude::Resource, Default)]
struct CueLog(Vec<(f64, pedrisk_components::CueCommand)>);

fn log_cues(
    mut log: bevy_ecs::prelude::ResMut<CueLog>,
    clock: bevy_ecs::prelude::Res<pedrisk_components::FrameClock>,
    cmd: bevy_ecs::prelude::Res<pedrisk_components::CueCommand>,
) {
    log.0.push((clock.t_s(), *cmd));
}

/// The cue method's filtered warnings over a run: track-frames warned and
/// warning onsets (a track's warning switching on), for summaries of runs
/// without ground truth.
#[derive(bevy_ecs::prelude::Resource, Default)]
struct WarningCount {
    track_frames: u64,
    onsets: u64,
    on: std::collections::BTreeSet<bevy_ecs::entity::Entity>,
}

fn count_warnings(
    mut count: bevy_ecs::prelude::ResMut<WarningCount>,
    cue: bevy_ecs::prelude::Res<pedrisk_systems::warn::CueMethod>,
    variant: bevy_ecs::prelude::Res<FilteredVariant>,
    tracks: bevy_ecs::prelude::Query<(bevy_ecs::entity::Entity, &pedrisk_components::Warning)>,
) {
    let count = &mut *count;
    let before = std::mem::take(&mut count.on);
    let mut on = std::collections::BTreeSet::new();
    for (e, w) in &tracks {
        let warned = w.given(cue.0, variant.0);
        if warned {
            count.track_frames += 1;
            count.onsets += u64::from(!before.contains(&e));
            on.insert(e);
        }
    }
    count.on = on;
}

/// The episode's progress bar, ticked once per frame.
#[derive(bevy_ecs::prelude::Resource)]
struct FrameProgress(indicatif::ProgressBar);

/// The Rerun recorder of a run (feature `rerun`).
#[cfg(feature = "rerun")]
fn add_rerun(app: &mut bevy_app::App, path: &std::path::Path, config: &Config) -> Result<(), EngineError> {
    use pedrisk_plugins::rerun_sink::{RerunOptions, RerunPlugin, RerunRecorder};
    let options = RerunOptions {
        camera_frames: config.sim.rig.cameras.iter().map(|c| format!("{}_depth_optical_frame", c.name)).collect(),
        ..Default::default()
    };
    app.insert_resource(RerunRecorder::create(path, options)?);
    app.add_plugins(RerunPlugin);
    Ok(())
}

/// Without the `rerun` feature, `--rerun` is refused (the commands check
/// first, so this is the library's own guard).
#[cfg(not(feature = "rerun"))]
fn add_rerun(_: &mut bevy_app::App, path: &std::path::Path, _: &Config) -> Result<(), EngineError> {
    Err(EngineError::Usage(format!("--rerun {}: {NO_RERUN}", path.display())))
}

/// Why `--rerun` fails in a build without the feature.
pub const NO_RERUN: &str =
    "this build has no Rerun support; build with `cargo build --release --features rerun` (docs/recordings.md)";

fn tick_progress(bar: bevy_ecs::prelude::Res<FrameProgress>) {
    bar.0.inc(1);
}

/// What one episode produced.
#[derive(Clone, Debug, Serialize)]
pub struct EpisodeResult {
    pub name: String,
    pub intent: String,
    pub frames: u64,
    pub objects: usize,
    #[serde(skip)]
    pub scores: WarningScores,
    /// Tracking scores against the ground truth.
    pub tracking: MotScores,
    /// The same with the particle filter + JPDA re-tracking (experiments 2–5).
    pub tracking_stabilised: Option<MotScores>,
    /// What a replayed recording had wrong (messages dropped, cameras absent).
    pub replay: Option<ReplayIssues>,
    /// Mean wall time per stage per frame, µs.
    pub stage_us: Vec<(&'static str, f64)>,
    pub wall_s: f64,
    /// Track-frames warned by the cue method (filtered variant), and warning onsets.
    pub warned_track_frames: u64,
    pub warning_onsets: u64,
    /// The frames as Assess saw them (with `capture`), first pass and stabilised pass.
    #[serde(skip)]
    pub states: Option<Arc<Vec<StatesFrame>>>,
    #[serde(skip)]
    pub states_stabilised: Option<Arc<Vec<StatesFrame>>>,
    /// Every frame's cue command with its sensor time, when `RunOptions::cues`.
    #[serde(skip)]
    pub cues: Option<Vec<(f64, pedrisk_components::CueCommand)>>,
}

impl EpisodeResult {
    pub fn iou(&self, m: Method, v: Variant) -> f64 {
        self.scores.get(m, v).iou()
    }
}

/// Where an episode's frames come from.
pub enum EpisodeSource {
    /// Experiment 1: ground-truth object states.
    Truth(Episode),
    /// Experiments 2–5: the scene rendered by the sensor simulator through
    /// the perception pipeline.
    Simulated { scene: Scene, experiment: u32 },
    /// A rosbag2 MCAP recording (bag folder or .mcap file) through the
    /// perception pipeline; scored where it carries ground truth.
    Recorded { path: PathBuf, segmentation: Segmentation },
    /// Object states captured from an earlier run, scored with `variant` as the filtered variant.
    States { name: String, frames: Arc<Vec<StatesFrame>>, variant: Variant },
}

impl EpisodeSource {
    /// The episode's name: its run files go to `<out>/<name>/`.
    pub fn name(&self) -> String {
        match self {
            EpisodeSource::Truth(e) => e.name.clone(),
            EpisodeSource::Simulated { scene, .. } => scene.name.clone(),
            EpisodeSource::States { name, .. } => name.clone(),
            EpisodeSource::Recorded { path, .. } => {
                path.file_stem().map_or_else(|| path.display().to_string(), |s| s.to_string_lossy().into_owned())
            }
        }
    }
}

/// The perception setup of experiments 2–5: masks (2, 4) or clusters
/// (3, 5), on clean (2, 3) or `realsense`-noise (4, 5) depth.
pub fn experiment_setup(experiment: u32) -> (Segmentation, NoiseProfile) {
    let seg = if experiment.is_multiple_of(2) { Segmentation::Masks } else { Segmentation::Clusters };
    let noise = if experiment >= 4 { NoiseProfile::Realsense } else { NoiseProfile::Clean };
    (seg, noise)
}

/// A RealSense `.bag` recording as the source: librealsense's playback
/// device, as the centre (IMU) camera of the rig.
#[cfg(feature = "realsense")]
fn add_bag_source(app: &mut bevy_app::App, config: &Config, path: &Path) -> Result<(), EngineError> {
    use pedrisk_plugins::realsense_source::{RealSenseRig, RealSenseSource, RealSenseSourcePlugin};
    let rig = config.rig_cameras();
    let camera = rig.iter().position(|c| c.2).unwrap_or(0);
    let source =
        RealSenseRig::open_bag(path, &config.realsense, &rig, camera).map_err(|e| EngineError::Usage(e.to_string()))?;
    app.insert_resource(RealSenseSource::new(source));
    app.add_plugins(RealSenseSourcePlugin::default());
    Ok(())
}

#[cfg(not(feature = "realsense"))]
fn add_bag_source(_: &mut bevy_app::App, _: &Config, path: &Path) -> Result<(), EngineError> {
    Err(EngineError::Usage(format!(
        "{}: RealSense .bag playback needs the `realsense` feature (scripts/setup_realsense.sh, then cargo build --release --features realsense)",
        path.display()
    )))
}

/// Runs one episode through the engine.
pub fn run_episode(
    config: &Config,
    source: EpisodeSource,
    opts: &RunOptions,
    out_dir: Option<&Path>,
) -> Result<EpisodeResult, EngineError> {
    run_episode_reusing(config, source, opts, out_dir, RenderFrames::Render).map(|(r, _)| r)
}

/// What a simulated episode does with its rendered frames (other sources
/// ignore it).
pub enum RenderFrames {
    /// Render them.
    Render,
    /// Render them and return a copy, when they fit in this many bytes.
    Keep(usize),
    /// Use these, from an earlier run of the same scene and experiment.
    Reuse(Vec<pedrisk_scenes::sim::SimFrame>),
}

/// The frames a first pass keeps for the stabilised pass: at most this many
/// bytes per episode (a built-in scene's 11–20 s are 0.4–1.5 GB with labels);
/// a longer scene is rendered twice instead.
pub const KEPT_FRAMES_BUDGET_BYTES: usize = 2 << 30;

/// [`run_episode`], rendering, keeping or reusing the frames as `frames` says;
/// returns the kept frames with [`RenderFrames::Keep`] when they fitted.
pub fn run_episode_reusing(
    config: &Config,
    source: EpisodeSource,
    opts: &RunOptions,
    out_dir: Option<&Path>,
    frames: RenderFrames,
) -> Result<(EpisodeResult, Option<Vec<pedrisk_scenes::sim::SimFrame>>), EngineError> {
    let started = Instant::now();
    let segmentation = match &source {
        EpisodeSource::Simulated { experiment, .. } => Some(experiment_setup(*experiment).0),
        EpisodeSource::Recorded { segmentation, .. } => Some(*segmentation),
        EpisodeSource::Truth(_) | EpisodeSource::States { .. } => None,
    };
    let mut app = engine_app(config, segmentation);
    if opts.oracle_paths {
        if !matches!(source, EpisodeSource::Truth(_)) || opts.noise.mode() != StateMode::Truth {
            return Err(EngineError::Usage(
                "oracle paths need the ground truth's states: experiment 1 without position noise or id swaps".into(),
            ));
        }
        app.init_resource::<pedrisk_systems::assess::OraclePaths>();
        app.add_systems(
            bevy_app::Update,
            pedrisk_plugins::truth::publish_oracle_paths.in_set(pedrisk_systems::PedriskSet::Track),
        );
    }
    let source_kind = match &source {
        EpisodeSource::Recorded { .. } => SourceKind::Recorded,
        _ => SourceKind::Other,
    };
    let (name, intent, objects, n_frames) = match source {
        EpisodeSource::Truth(episode) => {
            let meta =
                (episode.name.clone(), episode.intent.clone(), episode.object_ids().len(), episode.frames.len() as u64);
            app.insert_resource(TruthSource::new(episode, opts.noise, &config.metrics, &config.perception));
            // Through the tracker, the stabilised pass is the Hyst+JPDAF block, as in experiments 2–5.
            if opts.noise.mode() == StateMode::Tracker && config.perception.stabilise {
                app.insert_resource(FilteredVariant(Variant::Jpdaf));
            }
            app.add_plugins(TruthSourcePlugin::default());
            meta
        }
        EpisodeSource::Simulated { scene, experiment } => {
            let (_, profile) = experiment_setup(experiment);
            let mut sim_config = config.sim.clone();
            sim_config.depth.profile = profile;
            let sim = Simulator::new(scene, sim_config, opts.noise.seed)?;
            let meta =
                (sim.scene.name.clone(), sim.scene.intent.clone(), sim.episode.object_ids().len(), sim.frames() as u64);
            let source = SimSource::new(sim, &config.metrics);
            app.insert_resource(match frames {
                RenderFrames::Render => source,
                RenderFrames::Keep(budget) => source.keeping_frames(budget),
                RenderFrames::Reuse(kept) => source.with_frames(kept),
            });
            app.add_plugins(SimSourcePlugin::default());
            meta
        }
        EpisodeSource::States { name, frames, variant } => {
            let n = frames.len() as u64;
            let ids: std::collections::BTreeSet<u32> =
                frames.iter().flat_map(|f| f.truth.iter().map(|o| o.id)).collect();
            app.insert_resource(StatesSource::new(frames));
            app.insert_resource(FilteredVariant(variant));
            app.add_plugins(StatesSourcePlugin::default());
            (name, "recorded object states".to_string(), ids.len(), n)
        }
        // librealsense's own .bag recordings play through librealsense; ROS 1
        // bags of drivers (realsense-ros on ROS 1) replay like rosbag2 ones.
        EpisodeSource::Recorded { ref path, .. }
            if path.extension().is_some_and(|e| e == "bag")
                && pedrisk_plugins::bag_reader::is_librealsense_bag(path) =>
        {
            let name = source.name();
            add_bag_source(&mut app, config, path)?;
            (name, format!("RealSense playback of {}", path.display()), 0, 0)
        }
        EpisodeSource::Recorded { ref path, .. } => {
            let topics = config.replay_topics(opts.base_frame.as_deref(), &opts.cameras);
            let replay = ReplaySource::open(path, topics, config.sim.rig.fps as f64, &config.metrics)?;
            let name = source.name();
            let objects = replay.objects();
            let expected = replay.expected_frames();
            app.insert_resource(replay);
            app.add_plugins(ReplaySourcePlugin::default());
            (name, format!("replay of {}", path.display()), objects, expected)
        }
    };
    // A recording's count is what its index says; it may end sooner or (without an index) later.
    let max_frames = if matches!(source_kind, SourceKind::Recorded) { u64::MAX - 1 } else { n_frames };
    if let Some(multi) = &opts.progress {
        let pass = if config.perception.stabilise { " (stabilised)" } else { "" };
        let bar =
            multi.add(crate::batch::progress_bar(n_frames, "{prefix:>28} [{bar:30}] {pos}/{len} frames, {eta} left"));
        bar.set_prefix(format!("{name}{pass}"));
        app.insert_resource(FrameProgress(bar));
        app.add_systems(bevy_app::Update, tick_progress.in_set(pedrisk_systems::PedriskSet::Sink));
    }
    if opts.capture {
        app.add_plugins(StatesRecorderPlugin);
    }
    if opts.cues {
        app.init_resource::<CueLog>();
        app.add_systems(bevy_app::Update, log_cues.in_set(pedrisk_systems::PedriskSet::Sink));
    }
    app.init_resource::<WarningCount>();
    app.add_systems(bevy_app::Update, count_warnings.in_set(pedrisk_systems::PedriskSet::Sink));
    app.insert_resource(StageTiming::enabled());
    if let Some(dir) = out_dir {
        app.insert_resource(RunFiles::create(dir)?);
        app.add_plugins(RunFilesPlugin);
    }
    // The stabilised second pass (perception.stabilise) is not served live.
    let live = opts.live_port.filter(|_| !config.perception.stabilise);
    if opts.foxglove || live.is_some() {
        let path = match out_dir {
            Some(dir) => dir.join("foxglove.mcap"),
            None => return Err(EngineError::Usage("--foxglove needs --out DIR".into())),
        };
        let options = RecorderOptions {
            camera_frames: config.sim.rig.cameras.iter().map(|c| format!("{}_depth_optical_frame", c.name)).collect(),
            live_port: live,
            ..Default::default()
        };
        let rec = FoxgloveRecorder::create(&path, options)?;
        if let Some(port) = rec.live_port() {
            eprintln!("{name}: Foxglove live on ws://127.0.0.1:{port}");
        }
        app.insert_resource(rec);
        app.add_plugins(FoxglovePlugin);
    }
    // Like the live server, the first pass only: one file, one run.
    if let Some(path) = opts.rerun.as_ref().filter(|_| !config.perception.stabilise) {
        add_rerun(&mut app, path, config)?;
    }
    let frames = run_headless(&mut app, max_frames + 1, opts.realtime);
    if let Some(bar) = app.world_mut().remove_resource::<FrameProgress>() {
        bar.0.finish_and_clear();
    }
    let world = app.world_mut();
    if let Some(mut rec) = world.get_resource_mut::<FoxgloveRecorder>() {
        rec.finish()?;
    }
    #[cfg(feature = "rerun")]
    if let Some(mut rec) = world.get_resource_mut::<pedrisk_plugins::rerun_sink::RerunRecorder>() {
        rec.finish()?;
    }
    if let Some(replay) = world.get_resource::<ReplaySource>()
        && let Some(e) = &replay.error
    {
        return Err(EngineError::Usage(format!("{e} (after {} frames)", replay.frames)));
    }
    let scores = *world.resource::<WarningScores>();
    let tracking = world.resource::<MotAccumulator>().scores();
    let stage_us = world.resource::<StageTiming>().mean_us();
    if out_dir.is_some() {
        world.resource_mut::<RunFiles>().finish()?;
    }
    let result = EpisodeResult {
        name,
        intent,
        frames,
        objects,
        scores,
        tracking,
        tracking_stabilised: None,
        replay: world.get_resource::<ReplaySource>().map(|r| r.issues.clone()),
        stage_us,
        wall_s: started.elapsed().as_secs_f64(),
        warned_track_frames: world.resource::<WarningCount>().track_frames,
        warning_onsets: world.resource::<WarningCount>().onsets,
        states: world.remove_resource::<StatesRecorder>().map(|r| Arc::new(r.frames)),
        cues: world.remove_resource::<CueLog>().map(|l| l.0),
        states_stabilised: None,
    };
    if let Some(dir) = out_dir {
        report::write_episode_report(dir, &result, config, opts)?;
    }
    let kept = world.get_resource_mut::<SimSource>().and_then(|mut s| s.take_rendered());
    Ok((result, kept))
}

enum SourceKind {
    Recorded,
    Other,
}

/// A file-system-safe directory name for an episode.
pub fn episode_dir(out: &Path, name: &str) -> PathBuf {
    let mut dir = out.to_path_buf();
    for part in name.split('/') {
        let safe: String =
            part.chars().map(|c| if c.is_ascii_alphanumeric() || "-_.".contains(c) { c } else { '_' }).collect();
        dir.push(safe);
    }
    dir
}

/// Runs many episodes in parallel (rayon); results come back in input
/// order, so pooled numbers do not depend on the thread count. Episodes are
/// built lazily by `make` so that large trajectory sets are never all in
/// memory at once.
pub fn run_batch<F>(
    config: &Config,
    count: usize,
    make: F,
    opts: &RunOptions,
) -> Result<Vec<EpisodeResult>, EngineError>
where
    F: Fn(usize) -> Result<EpisodeSource, EngineError> + Sync,
{
    (0..count)
        .into_par_iter()
        .map(|i| {
            let source = make(i)?;
            let dir = opts.out.as_ref().map(|o| episode_dir(o, &source.name()));
            // Experiments 2–5, and experiment 1 through the tracker, run
            // again with the tracks stabilised, for the Hyst+JPDAF block
            // (files in <episode>/jpdaf/).
            let again = match &source {
                _ if config.perception.stabilise || opts.single_pass => None,
                EpisodeSource::Simulated { scene, experiment } => {
                    Some(EpisodeSource::Simulated { scene: scene.clone(), experiment: *experiment })
                }
                EpisodeSource::Recorded { path, segmentation } => {
                    Some(EpisodeSource::Recorded { path: path.clone(), segmentation: *segmentation })
                }
                EpisodeSource::Truth(episode) if opts.noise.mode() == StateMode::Tracker => {
                    Some(EpisodeSource::Truth(episode.clone()))
                }
                EpisodeSource::Truth(_) | EpisodeSource::States { .. } => None,
            };
            let keep = match again {
                Some(EpisodeSource::Simulated { .. }) => RenderFrames::Keep(KEPT_FRAMES_BUDGET_BYTES),
                _ => RenderFrames::Render,
            };
            let (mut result, kept) = run_episode_reusing(config, source, opts, dir.as_deref(), keep)?;
            if let Some(source) = again {
                let mut stabilised = config.clone();
                stabilised.perception.stabilise = true;
                let sub = dir.as_ref().map(|d| d.join("jpdaf"));
                if let Some(d) = &sub {
                    std::fs::create_dir_all(d).map_err(|e| EngineError::Output(format!("{}: {e}", d.display())))?;
                }
                let frames = kept.map_or(RenderFrames::Render, RenderFrames::Reuse);
                let (r, _) = run_episode_reusing(&stabilised, source, opts, sub.as_deref(), frames)?;
                for m in Method::ALL {
                    *result.scores.get_mut(m, Variant::Jpdaf) = r.scores.get(m, Variant::Jpdaf);
                }
                result.tracking_stabilised = Some(r.tracking);
                result.states_stabilised = r.states;
                result.wall_s += r.wall_s;
                if let Some(d) = &dir {
                    report::write_episode_report(d, &result, config, opts)?;
                }
            }
            Ok(result)
        })
        .collect()
}

/// Pooled tracking scores of several episodes.
pub fn pool_tracking(results: &[EpisodeResult]) -> MotScores {
    let mut total = MotScores::default();
    for r in results {
        total.merge(&r.tracking);
    }
    total
}

/// Pooled stabilised tracking scores, where the episodes have them.
pub fn pool_tracking_stabilised(results: &[EpisodeResult]) -> Option<MotScores> {
    let mut total: Option<MotScores> = None;
    for t in results.iter().filter_map(|r| r.tracking_stabilised.as_ref()) {
        total.get_or_insert_with(MotScores::default).merge(t);
    }
    total
}

/// Sum of the scores of several episodes.
pub fn pool(results: &[EpisodeResult]) -> WarningScores {
    let mut total = WarningScores::default();
    for r in results {
        total.merge(&r.scores);
    }
    total
}
