//! `pedrisk replay FILE_OR_DIR...`: recordings (rosbag2 MCAP, as
//! realsense-ros or `pedrisk simulate` writes them) through the perception
//! pipeline, as fast as the machine allows, several files in parallel. Each
//! file is scored like experiment 3 (or 2 with `--masks`) when it carries
//! ground truth, and run again with the tracks stabilised for the
//! Hyst+JPDAF block. A file that fails is reported and the others still
//! run; the exit code is then 2.

use std::path::PathBuf;

use clap::Args;
use pedrisk_components::perception::Segmentation;
use pedrisk_components::{Method, Variant};
use rayon::prelude::*;

use crate::config::Config;
use crate::error::EngineError;
use crate::experiment::{EpisodeSource, RunOptions, run_batch};
use crate::summary::{self, EpisodeCounts, FailedUnit, RowPlan, RunIdentity, Shard, Summary};
use serde_json::{Value, json};

#[derive(Args, Debug, Default)]
pub struct ReplayArgs {
    /// Bag folders (metadata.yaml + .mcap) or .mcap files.
    #[arg(required = true)]
    pub recordings: Vec<PathBuf>,
    /// Group points by the recording's instance masks (`/camera/<name>/instances`) instead of clustering.
    #[arg(long)]
    pub masks: bool,
    #[command(flatten)]
    pub output: pedrisk_lab::batch::RunOut,
    #[command(flatten)]
    pub run: pedrisk_lab::batch::RunSetup,
    /// One pass per file: skip the stabilised second run (no Hyst+JPDAF block), for speed.
    #[arg(long)]
    pub single_pass: bool,
    /// Also write DIR/<name>/foxglove.mcap (needs --out): cloud, ground, clusters, tracks, warnings, /tf in Foxglove schemas.
    #[arg(long, requires = "out")]
    pub foxglove: bool,
    /// Serve the outputs live to the Foxglove app on ws://127.0.0.1:PORT (one recording; needs --out; implies --foxglove).
    #[arg(long, value_name = "PORT", num_args = 0..=1, default_missing_value = "8765", requires = "out")]
    pub live: Option<u16>,
    /// Also write the run (first pass) as a Rerun recording to FILE (one recording; a build with `--features rerun`): cloud, ground, clusters, tracks, per-track values, warnings, camera transforms.
    #[arg(long, value_name = "FILE")]
    pub rerun: Option<PathBuf>,
    /// The tf frame that is the ego frame: each camera's pose is the /tf_static chain from it to the camera's optical frame (default: `[replay] base_frame`, base_link).
    #[arg(long, value_name = "FRAME")]
    pub base_frame: Option<String>,
    /// A camera to read, as NAME=TOPIC (its depth image topic; CameraInfo is the `camera_info` beside it), repeatable: exactly these cameras, instead of `[replay] cameras`, the rig's names or the topics found by their suffix.
    #[arg(long = "camera", value_name = "NAME=TOPIC", value_parser = parse_camera)]
    pub cameras: Vec<(String, String)>,
    /// Replay at the recording's own rate (default: as fast as the machine allows).
    #[arg(long)]
    pub realtime: bool,
    /// Replay only shard K of N of the recordings (every N-th from the K-th, in the order given; needs --out), or `auto` from an array job's environment (Slurm, Kubernetes Indexed Job); `pedrisk merge` pools the shards.
    #[arg(long, value_name = "K/N", requires = "out")]
    pub shard: Option<String>,
}

fn parse_camera(arg: &str) -> Result<(String, String), String> {
    pedrisk_plugins::replay_source::parse_camera_arg(arg)
}

/// Runs `replay`; returns what it prints and, when some recordings failed,
/// the error to exit with (an output error when any failure was one).
pub fn replay(args: &ReplayArgs) -> Result<(String, Option<EngineError>), EngineError> {
    let config = Config::load_or_default(args.run.config.as_deref())?;
    let (text, error, _) = replay_with(args, &config)?;
    Ok((text, error))
}

/// Runs `replay` with a loaded config (the Python package passes its own);
/// returns also the run's summary of counts.
pub fn replay_with(args: &ReplayArgs, config: &Config) -> Result<(String, Option<EngineError>, Summary), EngineError> {
    let shard = args.shard.as_deref().map(Shard::parse).transpose()?;
    if args.live.is_some() && args.recordings.len() != 1 {
        return Err(EngineError::Usage("--live serves one recording at a time".into()));
    }
    if let Some(file) = &args.rerun {
        if !cfg!(feature = "rerun") {
            return Err(EngineError::Usage(format!("--rerun {}: {}", file.display(), crate::experiment::NO_RERUN)));
        }
        if args.recordings.len() != 1 {
            return Err(EngineError::Usage("--rerun FILE writes one recording at a time".into()));
        }
        // As a used --out directory is: bad input, before anything runs.
        if std::fs::symlink_metadata(file).is_ok() {
            return Err(EngineError::Usage(format!(
                "--rerun {}: exists; a recording is never written over",
                file.display()
            )));
        }
    }
    let segmentation = if args.masks { Segmentation::Masks } else { Segmentation::Clusters };
    // Each recording's run files go to <out>/<name>/: two recordings of one
    // name (a/bag and b/bag) would write into each other.
    crate::inputs::refuse_colliding_names(args.recordings.iter().map(|path| {
        (EpisodeSource::Recorded { path: path.clone(), segmentation }.name(), path.display().to_string())
    }))?;
    let inputs: Vec<String> = args.recordings.iter().map(|p| p.display().to_string()).collect();
    let run_dir = match &args.output.out {
        Some(out) => {
            let command = shard.map_or_else(|| "replay".into(), |s| format!("replay --shard {}/{}", s.index, s.count));
            Some(crate::batch::begin_run_dir(out, args.output.force, &command, inputs.clone(), config)?)
        }
        None => None,
    };
    let opts = RunOptions {
        out: args.output.out.clone(),
        experiment: if args.masks { 2 } else { 3 },
        single_pass: args.single_pass,
        foxglove: args.foxglove || args.live.is_some(),
        live_port: args.live,
        rerun: args.rerun.clone(),
        realtime: args.realtime,
        base_frame: args.base_frame.clone(),
        cameras: args.cameras.clone(),
        // Drawn on stderr when it is a terminal, hidden otherwise.
        progress: Some(indicatif::MultiProgress::new()),
        ..Default::default()
    };
    let workers = crate::batch::worker_pool(args.run.threads)?;
    let fps = config.sim.rig.fps as f64;
    let mut summary = Summary::begin(RunIdentity {
        command: "replay",
        inputs,
        settings: summary::settings(&[
            ("masks", json!(args.masks)),
            ("single_pass", json!(args.single_pass)),
            ("base_frame", json!(args.base_frame.as_deref().unwrap_or(&config.replay.base_frame))),
            ("cameras", json!(args.cameras)),
        ]),
        config,
        noise: serde_json::to_value(opts.noise).unwrap_or(Value::Null),
        units: args.recordings.len(),
        shard,
    });
    summary.rows.push(RowPlan {
        label: "replay ({n} recordings with ground truth)".into(),
        groups: vec![0],
        with_truth_only: true,
        paper: None,
    });
    let owned: Vec<(usize, &PathBuf)> =
        args.recordings.iter().enumerate().filter(|(u, _)| summary::owns(shard, *u)).collect();
    let results: Vec<_> = workers.install(|| {
        owned
            .par_iter()
            .map(|(_, path)| {
                let make = |_| Ok(EpisodeSource::Recorded { path: path.to_path_buf(), segmentation });
                run_batch(config, 1, make, &opts).map(|mut r| r.remove(0))
            })
            .collect()
    });
    let mut text = format!(
        "{:<28} {:>7} {:>8} {:>8} {:>9} {:>9} | IoU % risk: {:>6} {:>6} {:>6} | dropped msgs, frames missing a camera\n",
        "recording", "frames", "data s", "wall s", "× real", "warnings", "plain", "hyst", "jpdaf"
    );
    let mut failed = 0;
    let mut output_failed = false;
    for (&(unit, path), r) in owned.iter().zip(results) {
        match r {
            Ok(r) => {
                summary.episodes.push(EpisodeCounts::new(unit, 0, &r));
                let data_s = r.frames as f64 / fps;
                let iou = |v| {
                    let c = r.scores.get(Method::Risk, v);
                    if c.tp + c.fp + c.fn_ == 0 { "-".to_string() } else { format!("{:.2}", c.iou() * 100.0) }
                };
                let issues = r.replay.clone().unwrap_or_default();
                text.push_str(&format!(
                    "{:<28} {:>7} {:>8.1} {:>8.2} {:>9.1} {:>9} |              {:>6} {:>6} {:>6} | {} {}\n",
                    r.name,
                    r.frames,
                    data_s,
                    r.wall_s,
                    data_s / r.wall_s.max(1e-9),
                    r.warning_onsets,
                    iou(Variant::Plain),
                    iou(Variant::Hysteresis),
                    iou(Variant::Jpdaf),
                    issues.undecodable + issues.out_of_order,
                    issues.frames_missing_a_camera
                ));
                if !issues.missing_cameras.is_empty() {
                    text.push_str(&format!(
                        "{:<28} degraded: no depth topic for camera(s) {}; ran on the others\n",
                        "",
                        issues.missing_cameras.join(", ")
                    ));
                }
                if issues.out_of_order > 0 {
                    text.push_str(&format!(
                        "{:<28} {} depth image(s) older than the frame being read were dropped (out of order)\n",
                        "", issues.out_of_order
                    ));
                }
            }
            Err(e) => {
                summary.failed.push(FailedUnit { unit, input: path.display().to_string(), error: e.to_string() });
                failed += 1;
                output_failed |= e.exit_code() == 1;
                text.push_str(&format!("{:<28} FAILED: {e}\n", path.display()));
            }
        }
    }
    let table = summary.printed();
    if !table.is_empty() {
        text.push('\n');
        text.push_str(&table);
    }
    if let Some(run_dir) = &run_dir {
        summary.write(run_dir.path())?;
    }
    if failed > 0 {
        text.push_str(&format!("\n{failed} of {} recordings failed\n", owned.len()));
    }
    // Marked complete only when every recording was written.
    if let Some(run_dir) = run_dir
        && failed == 0
    {
        run_dir.finish()?;
    }
    let error = (failed > 0).then(|| {
        if output_failed {
            EngineError::Output("some recordings could not be written (listed above)".into())
        } else {
            EngineError::Usage("some recordings failed (listed above)".into())
        }
    });
    Ok((text, error, summary))
}
