//! A firmware-style loop around the embedded engine: a driver delivers
//! three depth images and the IMU samples of each frame, the engine steps
//! once, and the loop reads the warnings and the cue for the audio output.
//!
//! The "driver" here is the simulator rendering a built-in scene, so the
//! example runs anywhere: `cargo run --release --example embed [SCENE]`.
//! On the device it would be the camera driver's frame callback, and the
//! engine crate needs no feature at all (`--no-default-features`).
#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    reason = "tests, benches and examples fail loudly on a broken invariant"
)]

use pedrisk_components::{CueKind, Method};
use pedrisk_core::host::{Engine, PedriskPlugin};
use pedrisk_plugins::sim_source::camera_models;
use pedrisk_scenes::catalogue::builtin_scene;
use pedrisk_scenes::sim::{SimConfig, SimFrame, Simulator};

fn main() {
    let scene_name = std::env::args().nth(1).unwrap_or_else(|| "crowd".into());
    let scene = match builtin_scene(&scene_name) {
        Some(Ok(s)) => s,
        _ => {
            eprintln!("embed: no built-in scene {scene_name} (see `pedrisk scenes`)");
            std::process::exit(2);
        }
    };
    let mut driver = Simulator::new(scene, SimConfig::default(), 1).expect("the built-in scene simulates");

    // Once at start-up: the rig (camera models with their poses on the vest).
    let cameras = camera_models(&driver);
    let imu_camera = driver.config.rig.cameras.iter().position(|c| c.imu);
    let mut engine = Engine::new(PedriskPlugin::new(cameras, imu_camera, 15.0));

    let mut frame = SimFrame::default();
    let mut last_cue = CueKind::Silence;
    for f in 0..driver.frames() {
        // The driver's frame: depth images and the IMU samples since the last one.
        driver.render_frame(f, &mut frame);
        for (camera, depth) in frame.depth.iter().enumerate() {
            // Written into the engine's own buffer; a real driver would DMA here.
            engine.depth_mut(camera).expect("rig camera").copy_from_slice(depth);
        }
        for s in &frame.imu {
            engine.push_imu(s.t_s, s.gyro, s.accel);
        }
        engine.step((frame.t_s * 1e9).round() as u64).expect("frame times increase");

        // The outcome: what to tell the wearer.
        let cue = engine.cue();
        if cue.kind != last_cue {
            let warned: Vec<u32> =
                engine.warnings().iter().filter(|w| w.warned[Method::Risk.index()]).map(|w| w.id).collect();
            println!(
                "t = {:5.2} s  cue {:<8} azimuth {:+6.1}°  {:4.1} beeps/s  warned tracks {:?}",
                frame.t_s,
                cue.kind.as_str(),
                cue.azimuth_rad.to_degrees(),
                cue.rate_hz,
                warned
            );
            last_cue = cue.kind;
        }
    }
    println!("{} frames, {} cue onsets", driver.frames(), engine.cue().onsets);
}
