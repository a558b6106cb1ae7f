//! `pedrisk inspect FILE_OR_DIR...`: what a recording holds and what a
//! replay would take from it (topics, types, rates, the `/tf_static` tree,
//! each camera's topics and resolved pose), without running the pipeline.

use std::path::PathBuf;

use clap::Args;
use pedrisk_plugins::inspect::{format, inspect as read};

use crate::config::Config;
use crate::error::EngineError;

#[derive(Args, Debug)]
pub struct InspectArgs {
    /// Bag folders (metadata.yaml + .mcap) or .mcap files.
    #[arg(required = true)]
    pub recordings: Vec<PathBuf>,
    /// The tf frame the replay would take as the ego frame (default: `[replay] base_frame`, base_link).
    #[arg(long, value_name = "FRAME")]
    pub base_frame: Option<String>,
    /// A camera to read, as NAME=TOPIC (repeatable), as `replay --camera`.
    #[arg(long = "camera", value_name = "NAME=TOPIC", value_parser = parse_camera)]
    pub cameras: Vec<(String, String)>,
    /// Config file (its `[replay]` and `[sim.rig]` name the cameras the replay looks for); defaults otherwise.
    #[arg(long, value_name = "FILE")]
    pub config: Option<PathBuf>,
}

fn parse_camera(arg: &str) -> Result<(String, String), String> {
    pedrisk_plugins::replay_source::parse_camera_arg(arg)
}

/// Runs `inspect` and returns what it prints.
pub fn inspect(args: &InspectArgs) -> Result<String, EngineError> {
    let config = Config::load_or_default(args.config.as_deref())?;
    let topics = config.replay_topics(args.base_frame.as_deref(), &args.cameras);
    let mut text = String::new();
    for (i, path) in args.recordings.iter().enumerate() {
        if i > 0 {
            text.push('\n');
        }
        text.push_str(&format(&read(path)?, &topics));
    }
    Ok(text)
}
