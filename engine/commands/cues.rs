//! `pedrisk cues SCENE --wav out.wav`: a run's cues rendered offline to a
//! stereo WAV file by the same synthesiser the sound-card output uses, so
//! cues can be listened to and tested without a sound card. And the
//! sound-card output itself for `pedrisk live` (feature `audio`).

use std::path::PathBuf;

use clap::{Args, ValueEnum};
use pedrisk_components::{CueKind, CueMode};
use pedrisk_scenes::Episode;

use crate::config::Config;
use crate::error::EngineError;
use crate::experiment::{EpisodeSource, RunOptions, run_episode};

#[derive(Clone, Copy, Debug, ValueEnum)]
pub enum ModeArg {
    Continuous,
    Onset,
}

#[derive(Args, Debug)]
pub struct CuesArgs {
    /// A built-in scene name (see `pedrisk scenes`) or a scene file.
    pub scene: String,
    /// The WAV file to write (stereo, 16-bit).
    #[arg(long, value_name = "FILE")]
    pub wav: PathBuf,
    /// 1: ground-truth object states; 2–5: the simulated vest through perception.
    #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(u32).range(1..=5))]
    pub experiment: u32,
    /// Cue profile; overrides `[cue] mode`.
    #[arg(long, value_enum)]
    pub mode: Option<ModeArg>,
    /// Output sample rate, Hz.
    #[arg(long, default_value_t = 48_000, value_parser = clap::value_parser!(u32).range(8_000..=192_000))]
    pub sample_rate: u32,
    #[command(flatten)]
    pub random: pedrisk_lab::batch::Seed,
    /// Config file (pedrisk.toml): `[cue]` is the profile.
    #[arg(long, value_name = "FILE")]
    pub config: Option<PathBuf>,
    /// Also play the cues on the sound card at the run's pace (feature `audio`);
    /// without one, a message, and the WAV is still written.
    #[arg(long)]
    pub play: bool,
}

pub fn cues(args: &CuesArgs) -> Result<String, EngineError> {
    let mut config = Config::load_or_default(args.config.as_deref())?;
    match args.mode {
        Some(ModeArg::Continuous) => config.cue.mode = CueMode::Continuous,
        Some(ModeArg::Onset) => config.cue.mode = CueMode::Onset,
        None => {}
    }
    let scene = crate::inputs::load_scene(&args.scene)?;
    let source = if args.experiment == 1 {
        EpisodeSource::Truth(Episode::from_scene(&scene))
    } else {
        EpisodeSource::Simulated { scene, experiment: args.experiment }
    };
    let mut opts = RunOptions { experiment: args.experiment, single_pass: true, cues: true, ..Default::default() };
    opts.noise.seed = args.random.seed;
    let r = run_episode(&config, source, &opts, None)?;
    let log = r.cues.unwrap_or_default();
    let summary = pedrisk_plugins::cue_audio::render_wav(
        &args.wav,
        &log,
        config.cue.beep_ms,
        config.cue.interaural_delay_us,
        args.sample_rate,
    )
    .map_err(EngineError::Output)?;
    if args.play {
        play(&config, &log);
    }
    let count = |k: CueKind| log.iter().filter(|(_, c)| c.kind == k).count();
    let onsets = log.last().map_or(0, |(_, c)| c.onsets);
    let mode = match config.cue.mode {
        CueMode::Continuous => "continuous",
        CueMode::Onset => "onset",
    };
    Ok(format!(
        "{}: {} frames, {mode} profile: object cue in {} frames, hole {}, degraded {}, silent {}; \
         {} warning onsets, {} cue onsets\nwrote {} ({:.2} s, {} Hz stereo, peak {:.3})\n",
        r.name,
        r.frames,
        count(CueKind::Object),
        count(CueKind::Hole),
        count(CueKind::Degraded),
        count(CueKind::Silence),
        r.warning_onsets,
        onsets,
        args.wav.display(),
        summary.seconds,
        args.sample_rate,
        summary.peak
    ))
}

/// Plays a run's cue log on the sound card at its own pace. Without a sound
/// card (or the feature) it says so; the run and its WAV are unaffected.
#[cfg(feature = "audio")]
fn play(config: &Config, log: &[(f64, pedrisk_components::CueCommand)]) {
    let out = match pedrisk_plugins::audio_out::AudioOutput::open_default(&config.cue) {
        Ok(out) => out,
        Err(e) => {
            eprintln!("audio: {e}; nothing played (the WAV is written)");
            return;
        }
    };
    eprintln!("audio: playing on {}", out.device_name);
    let started = std::time::Instant::now();
    let t0 = log.first().map_or(0.0, |c| c.0);
    for (t, cmd) in log {
        let due = std::time::Duration::from_secs_f64((t - t0).clamp(0.0, 3600.0));
        if let Some(wait) = due.checked_sub(started.elapsed()) {
            std::thread::sleep(wait);
        }
        out.shared.publish(cmd);
    }
}

#[cfg(not(feature = "audio"))]
fn play(_: &Config, _: &[(f64, pedrisk_components::CueCommand)]) {
    eprintln!("audio: this pedrisk was built without the `audio` feature; nothing played (the WAV is written)");
}

/// The sound card's output for a live run: the cue commands published to
/// the audio thread each frame. On failure (no sound card, as in CI) a
/// message, and the run goes on silent. Keep the handle alive for the run.
#[cfg(feature = "audio")]
pub fn open_audio(app: &mut bevy_app::App, config: &Config) -> Option<pedrisk_plugins::audio_out::AudioOutput> {
    use pedrisk_plugins::audio_out::{AudioOutput, AudioSinkPlugin, CueOutput};
    match AudioOutput::open_default(&config.cue) {
        Ok(out) => {
            eprintln!("audio: cues on {}", out.device_name);
            app.insert_resource(CueOutput(out.shared.clone()));
            app.add_plugins(AudioSinkPlugin);
            Some(out)
        }
        Err(e) => {
            eprintln!("audio: {e}; running without sound");
            None
        }
    }
}

#[cfg(not(feature = "audio"))]
pub fn open_audio(_: &mut bevy_app::App, _: &Config) -> Option<()> {
    eprintln!("audio: this pedrisk was built without the `audio` feature; running without sound");
    None
}
