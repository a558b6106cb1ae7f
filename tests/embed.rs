//! The embedding API (`pedrisk_plugins::host`) against the engine's own run:
//! a host pushing the simulator's frames through `Engine` gets the same
//! warnings as `run_episode` with the simulator source.
#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    reason = "tests, benches and examples fail loudly on a broken invariant"
)]

use pedrisk::Config;
use pedrisk::experiment::{EpisodeSource, RunOptions, run_episode};
use pedrisk_components::Method;
use pedrisk_core::PipelineSettings;
use pedrisk_core::host::{Engine, Parallelism, PedriskPlugin};
use pedrisk_plugins::ros2::decode::{stamp_ns, stamp_s};
use pedrisk_plugins::sim_source::camera_models;
use pedrisk_scenes::catalogue::builtin_scene;
use pedrisk_scenes::sim::{SimConfig, SimFrame, Simulator};

/// Track-frames warned by risk after hysteresis, and warning onsets, through the host API.
fn host_run(scene: &str, parallelism: Parallelism) -> (u64, u64, u32) {
    let mut sim = Simulator::new(builtin_scene(scene).unwrap().unwrap(), SimConfig::default(), 0).unwrap();
    let imu_camera = sim.config.rig.cameras.iter().position(|c| c.imu);
    let pipeline = PipelineSettings { parallelism, ..PipelineSettings::default() };
    let plugin = PedriskPlugin { cameras: camera_models(&sim), imu_camera, frame_rate_hz: 15.0, pipeline };
    let mut engine = Engine::new(plugin);
    let (mut frame, mut warned, mut onsets) = (SimFrame::default(), 0, 0);
    let mut before: Vec<u32> = Vec::new();
    for f in 0..sim.frames() {
        sim.render_frame(f, &mut frame);
        for (c, d) in frame.depth.iter().enumerate() {
            engine.push_depth(c, d).unwrap();
        }
        for s in &frame.imu {
            // Times as a recording carries them (ns stamps), like the engine's source.
            engine.push_imu(stamp_s(stamp_ns(s.t_s)), s.gyro, s.accel);
        }
        engine.step((sim.episode.frames[f].t_s * 1e9).round() as u64).unwrap();
        let now: Vec<u32> = engine.warnings().iter().filter(|w| w.warned[Method::Risk.index()]).map(|w| w.id).collect();
        warned += now.len() as u64;
        onsets += now.iter().filter(|id| !before.contains(id)).count() as u64;
        before = now;
    }
    (warned, onsets, engine.cue().onsets)
}

#[test]
fn the_host_api_warns_like_the_engine() {
    for scene in ["crowd", "side_left"] {
        let opts = RunOptions { experiment: 3, single_pass: true, ..Default::default() };
        let s = builtin_scene(scene).unwrap().unwrap();
        let r =
            run_episode(&Config::default(), EpisodeSource::Simulated { scene: s, experiment: 3 }, &opts, None).unwrap();
        let (warned, onsets, cue_onsets) = host_run(scene, Parallelism::Single);
        assert!(r.warned_track_frames > 10, "{scene}: {}", r.warned_track_frames);
        assert_eq!((warned, onsets), (r.warned_track_frames, r.warning_onsets), "{scene}");
        assert_eq!(cue_onsets as u64, onsets, "{scene}: one cue onset per warning episode");
    }
}

#[test]
fn single_and_multi_threaded_executors_agree() {
    assert_eq!(host_run("side_left", Parallelism::Single), host_run("side_left", Parallelism::Multi { threads: 2 }));
}
