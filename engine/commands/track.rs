//! `pedrisk track DETECTIONS.csv`: the Track stage's trackers run on a
//! file of 2D detections, for cross-checks against other trackers (Stone
//! Soup, `scripts/check_stonesoup.py`) on the same data.
//!
//! Input columns `t_s,x_m,y_m` (one row per detection, rows in time order;
//! a frame is the detections sharing a `t_s`). Output: the confirmed
//! tracks per frame as `t_s,id,px_m,py_m,vx_mps,vy_mps`, the columns of
//! states.csv.

use std::io::Write;
use std::path::PathBuf;

use clap::Args;
use glam::DVec2;
use pedrisk_systems::pf::{ParticleParams, ParticleTracker};
use pedrisk_systems::track::{Tracker, TrackerParams, UnseenHold};

use crate::config::Config;
use crate::error::EngineError;

#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum TrackerArg {
    Kalman,
    Particle,
}

#[derive(Args, Debug)]
pub struct TrackArgs {
    /// Detections CSV with columns t_s,x_m,y_m.
    pub detections: PathBuf,
    /// The tracks CSV to write.
    #[arg(long, value_name = "FILE")]
    pub out: PathBuf,
    /// `particle` (particle filter + JPDA, the Hyst+JPDAF block's tracker) or `kalman` (the pipeline's own).
    #[arg(long, value_enum, default_value_t = TrackerArg::Particle)]
    pub tracker: TrackerArg,
    /// Config file (pedrisk.toml), for `[perception.tracker]` and `[perception.particle]`.
    #[arg(long, value_name = "FILE")]
    pub config: Option<PathBuf>,
}

/// Most detections one frame may hold: a vest sees tens of objects; the
/// particle filter's JPDA grows fast with detections per gate, and 200
/// spread detections a frame did not finish in 60 s (measured).
pub const MAX_DETECTIONS_PER_FRAME: usize = 100;

/// Reads the detections, grouped into frames.
fn read_frames(path: &std::path::Path) -> Result<Vec<(f64, Vec<DVec2>)>, EngineError> {
    let text = pedrisk_scenes::input::read_text(path, "detection file", pedrisk_scenes::input::MAX_CSV_BYTES)?;
    let mut lines = text.lines().enumerate();
    let bad = |n: usize, what: &str| EngineError::Usage(format!("{}:{}: {what}", path.display(), n + 1));
    match lines.next() {
        Some((_, h)) if h.trim() == "t_s,x_m,y_m" => {}
        _ => return Err(bad(0, "expected the header t_s,x_m,y_m")),
    }
    let mut frames: Vec<(f64, Vec<DVec2>)> = Vec::new();
    for (n, line) in lines {
        if line.trim().is_empty() {
            continue;
        }
        let v: Vec<f64> = line
            .split(',')
            .map(|x| x.trim().parse::<f64>())
            .collect::<Result<_, _>>()
            .map_err(|_| bad(n, "not three numbers"))?;
        let [t, x, y] = v[..] else { return Err(bad(n, "not three numbers")) };
        if !(t.is_finite() && x.is_finite() && y.is_finite()) {
            return Err(bad(n, "a value is not finite"));
        }
        // Detections are in the wearer's frame: 100 km is far beyond any
        // sensor, and the filters' squares of 1e308 overflow.
        if !((0.0..=1e9).contains(&t) && x.abs() <= 1e5 && y.abs() <= 1e5) {
            return Err(bad(n, "t_s must be in [0, 1e9] s and x_m, y_m within ±1e5 m"));
        }
        match frames.last_mut() {
            Some((ft, z)) if *ft == t && z.len() >= MAX_DETECTIONS_PER_FRAME => {
                return Err(bad(n, &format!("more than {MAX_DETECTIONS_PER_FRAME} detections in one frame")));
            }
            Some((ft, z)) if *ft == t => z.push(DVec2::new(x, y)),
            Some((ft, _)) if t < *ft => return Err(bad(n, "time goes backwards")),
            _ => frames.push((t, vec![DVec2::new(x, y)])),
        }
    }
    Ok(frames)
}

pub fn track(args: &TrackArgs) -> Result<String, EngineError> {
    let config = Config::load_or_default(args.config.as_deref())?;
    let frames = read_frames(&args.detections)?;
    // Renamed into place when whole, and only over a regular file
    // (pedrisk_output): a killed run never leaves half a line.
    let mut out = pedrisk_output::AtomicFile::create(&args.out)?;
    let summary = write_tracks(args, &config, &frames, &mut out)?;
    out.commit()?;
    Ok(summary)
}

/// Tracks `frames` and writes the rows to `path`; returns the summary.
fn write_tracks(
    args: &TrackArgs,
    config: &Config,
    frames: &[(f64, Vec<DVec2>)],
    w: &mut pedrisk_output::AtomicFile,
) -> Result<String, EngineError> {
    // A detection file says nothing of the view it was seen in (it may be
    // every direction, as a simulation's or a tracker benchmark's is), so
    // no track is held as unseen: a miss is a miss everywhere.
    let kalman_params = TrackerParams { hold: UnseenHold::OFF, ..config.perception.tracker };
    let particle_params = ParticleParams { hold: UnseenHold::OFF, ..config.perception.particle };
    let mut kalman = Tracker::new(kalman_params);
    let mut particle = ParticleTracker::new(particle_params);
    let path = args.out.as_path();
    let io = |e: std::io::Error| EngineError::Output(format!("{}: {e}", path.display()));
    writeln!(w, "t_s,id,px_m,py_m,vx_mps,vy_mps").map_err(io)?;
    let (mut last, mut rows) = (None, 0usize);
    let started = std::time::Instant::now();
    for (t, z) in frames {
        let dt = last.map_or(0.0, |l: f64| t - l);
        last = Some(*t);
        let states: Vec<_> = match args.tracker {
            TrackerArg::Kalman => {
                kalman.step(dt, z);
                kalman.confirmed().collect()
            }
            TrackerArg::Particle => {
                particle.step(dt, z);
                particle.confirmed().collect()
            }
        };
        for (id, s) in states {
            writeln!(w, "{t},{id},{},{},{},{}", s.p.x, s.p.y, s.v.x, s.v.y).map_err(io)?;
            rows += 1;
        }
    }
    w.flush().map_err(io)?;
    let ms = started.elapsed().as_secs_f64() * 1e3 / frames.len().max(1) as f64;
    let degraded = match particle.degraded_clusters() {
        0 => String::new(),
        n => format!(
            "degraded: {n} JPDA cluster(s) used fewer than m_best events for the frame's work budget (jpda.max_frame_work)\n"
        ),
    };
    Ok(format!(
        "{} frames, {rows} track rows ({:?}): {ms:.3} ms per frame\n{degraded}{}\n",
        frames.len(),
        args.tracker,
        args.out.display()
    ))
}
