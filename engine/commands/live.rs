//! `pedrisk live`: the vest's own cameras (feature `realsense`) through the
//! pipeline in real time, with the cues on the sound card (feature
//! `audio`), until the cameras stop or Ctrl-C.
//!
//! * No camera found: a message naming the expected serials, exit code 3.
//! * Some cameras missing at start, or lost during the run: announced on
//!   stderr, the run goes on with the others (the Fuse stage reports them
//!   degraded, and the cue stage announces a degraded sensor).
//! * No sound card: a message, and the pipeline runs silent.

use std::path::{Path, PathBuf};

use bevy_app::App;
use clap::Args;
use pedrisk_components::perception::Segmentation;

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
    /// `--out DIR`: truth-less states/warnings CSV and run.json; Ctrl-C ends the run and writes them.
    #[command(flatten)]
    pub output: pedrisk_lab::batch::RunOut,
}

/// The live run's app without its source: the configured pipeline on
/// clusters (through the one assembly path, so stabilised warnings are
/// labelled `jpdaf` as in `evaluate`) and, with `out`, the run files.
pub fn live_app(config: &Config, out: Option<&Path>) -> Result<App, EngineError> {
    let mut app = crate::app::engine_app(config, Some(Segmentation::Clusters));
    if let Some(dir) = out {
        app.insert_resource(pedrisk_plugins::RunFiles::create(dir)?);
        app.add_plugins(pedrisk_plugins::RunFilesPlugin);
    }
    Ok(app)
}

/// Runs `live` and returns what it prints.
#[cfg(feature = "realsense")]
pub fn live(args: &LiveArgs) -> Result<String, EngineError> {
    use pedrisk_plugins::realsense_source::{RealSenseError, RealSenseRig, RealSenseSource, RealSenseSourcePlugin};

    let config = Config::load_or_default(args.config.as_deref())?;
    let rig = config.rig_cameras();
    let (source, missing) = RealSenseRig::open_devices(&config.realsense, &rig).map_err(|e| match e {
        RealSenseError::NoDevices { .. } => EngineError::Device(e.to_string()),
        other => EngineError::Device(other.to_string()),
    })?;
    if !missing.is_empty() {
        eprintln!("live: degraded: camera(s) {} not attached; running on the others", missing.join(", "));
    }
    // Ctrl-C ends the loop after the frame in flight; the files are then
    // renamed into place and run.json marked complete.
    pedrisk_output::finish_step_on_interrupt();
    let run_dir = match &args.output.out {
        Some(out) => Some(crate::batch::begin_run_dir(out, args.output.force, "live", Vec::new(), &config)?),
        None => None,
    };
    let mut app = live_app(&config, args.output.out.as_deref())?;
    app.insert_resource(RealSenseSource::new(source));
    app.add_plugins(RealSenseSourcePlugin::default());
    let _audio = if args.no_audio { None } else { super::cues::open_audio(&mut app, &config) };
    let frames = crate::app::run_headless(&mut app, args.frames.unwrap_or(u64::MAX), false);
    if let Some(run_dir) = run_dir {
        app.world_mut().resource_mut::<pedrisk_plugins::RunFiles>().finish()?;
        run_dir.finish()?;
    }
    Ok(format!("live: {frames} frames\n"))
}

/// Without the `realsense` feature: a message saying how to build it.
#[cfg(not(feature = "realsense"))]
pub fn live(_: &LiveArgs) -> Result<String, EngineError> {
    Err(EngineError::Device(
        "this pedrisk was built without RealSense support: run scripts/setup_realsense.sh, then \
         cargo build --release --features realsense"
            .into(),
    ))
}

#[cfg(test)]
mod tests {
    use super::*;
    use pedrisk_components::{ObjectState, TrackId};

    /// `live --out` once wrote stabilised warnings as "hysteresis": its own
    /// copy of the assembly left the variant out.
    #[test]
    fn live_out_labels_stabilised_warnings_jpdaf() {
        let dir = tempfile::tempdir().unwrap();
        let mut config = Config::default();
        config.perception.stabilise = true;
        let mut app = live_app(&config, Some(dir.path())).unwrap();
        // A track the sink writes each frame (no source: perception finds nothing more).
        let state = ObjectState::new(2.0, 0.0, -1.0, 0.0);
        app.world_mut().spawn((TrackId(7), state));
        for _ in 0..3 {
            app.update();
        }
        app.world_mut().resource_mut::<pedrisk_plugins::RunFiles>().finish().unwrap();
        let warnings = std::fs::read_to_string(dir.path().join("warnings.csv")).unwrap();
        let variants: std::collections::BTreeSet<&str> =
            warnings.lines().skip(1).filter_map(|l| l.split(',').nth(3)).collect();
        assert_eq!(variants, ["jpdaf", "plain"].into_iter().collect(), "{warnings}");
    }
}
