//! What several benches share.
#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    reason = "tests, benches and examples fail loudly on a broken invariant"
)]

use pedrisk_scenes::catalogue::builtin_scene;
use pedrisk_scenes::sim::render::DepthNoise;
use pedrisk_scenes::sim::{SimConfig, SimFrame, Simulator};

/// Frames 30..60 of the crowd scene (2–4 s) with `realsense` noise, rendered once.
pub fn rendered_crowd() -> (Simulator, Vec<SimFrame>) {
    let cfg = SimConfig { depth: DepthNoise::realsense(), ..SimConfig::default() };
    let mut sim = Simulator::new(builtin_scene("crowd").unwrap().unwrap(), cfg, 1).unwrap();
    let frames = (30..60)
        .map(|f| {
            let mut frame = SimFrame::default();
            sim.render_frame(f, &mut frame);
            frame
        })
        .collect();
    (sim, frames)
}
