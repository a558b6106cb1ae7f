//! `pedrisk live`: the vest's own cameras (feature `realsense`) through the
//! pipeline in real time, with the cues on the sound card (feature
//! `audio`), until the cameras stop or Ctrl-C.
//!
//! * No camera found: a message naming the expected serials, exit code 3.
//! * Some cameras missing at start, or lost during the run: announced on
//!   stderr, the run goes on with the others (the Fuse stage reports them
//!   degraded, and the cue stage announces a degraded sensor).
//! * No sound card: a message, and the pipeline runs silent.

use std::path::PathBuf;

use clap::Args;
use glam::Affine3A;

use crate::config::Config;
use crate::error::EngineError;

#[derive(Args, Debug, Default)]
pub struct LiveArgs {
    /// Config file (pedrisk.toml): `[realsense] serials`, `[sim.rig]` camera poses, `[cue]` the profile.
    #[arg(long, value_name = "FILE")]
    pub config: Option<PathBuf>,
    /// Stop after this many frames (default: until the cameras stop or Ctrl-C).
    #[arg(long)]
    pub frames: Option<u64>,
    /// Run without sound even when the `audio` feature is built in.
    #[arg(long)]
    pub no_audio: bool,
    /// Write truth-less states/warnings CSV into DIR.
    #[arg(long, value_name = "DIR")]
    pub out: Option<PathBuf>,
}

/// Each rig camera's name, `ego_from_camera` (portrait optical frame) and
/// whether it has the IMU, from `[sim.rig]`.
pub fn rig_cameras(config: &Config) -> Vec<(String, Affine3A, bool)> {
    config
        .sim
        .rig
        .cameras
        .iter()
        .map(|c| (c.name.clone(), pedrisk_scenes::sim::rig::ego_from_camera(c), c.imu))
        .collect()
}

#[cfg(feature = "realsense")]
pub fn live(args: &LiveArgs) -> Result<String, EngineError> {
    use pedrisk_plugins::realsense_source::{RealSenseError, RealSenseRig, RealSenseSource, RealSenseSourcePlugin};

    let config = Config::load_or_default(args.config.as_deref())?;
    let rig = rig_cameras(&config);
    let (source, missing) = RealSenseRig::open_devices(&config.realsense, &rig).map_err(|e| match e {
        RealSenseError::NoDevices { .. } => EngineError::Device(e.to_string()),
        other => EngineError::Device(other.to_string()),
    })?;
    if !missing.is_empty() {
        eprintln!("live: degraded: camera(s) {} not attached; running on the others", missing.join(", "));
    }
    let mut app = crate::app::engine_app(&config, Some(pedrisk_components::perception::Segmentation::Clusters));
    app.insert_resource(RealSenseSource::new(source));
    app.add_plugins(RealSenseSourcePlugin::default());
    if let Some(dir) = &args.out {
        app.insert_resource(pedrisk_plugins::RunFiles::create(dir).map_err(EngineError::Output)?);
        app.add_plugins(pedrisk_plugins::RunFilesPlugin);
    }
    let _audio = if args.no_audio { None } else { crate::cues::open_audio(&mut app, &config) };
    let frames = crate::app::run_headless(&mut app, args.frames.unwrap_or(u64::MAX), false);
    if args.out.is_some() {
        app.world_mut().resource_mut::<pedrisk_plugins::RunFiles>().finish().map_err(EngineError::Output)?;
    }
    Ok(format!("live: {frames} frames\n"))
}

#[cfg(not(feature = "realsense"))]
pub fn live(_: &LiveArgs) -> Result<String, EngineError> {
    Err(EngineError::Device(
        "this pedrisk was built without RealSense support: run scripts/setup_realsense.sh, then \
         cargo build --release --features realsense"
            .into(),
    ))
}
