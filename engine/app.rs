//! Assembling the engine: the core stages with the configured parameters
//! and executor, and the headless runner that steps the schedule once per
//! frame.

use bevy_app::App;
use pedrisk_components::{FrameClock, StreamEnd};
use pedrisk_plugins::host::{Parallelism, set_parallelism};
use pedrisk_systems::{CorePlugin, warn::CueMethod};

use crate::config::{Config, ExecutorKind};

/// The engine with its core stages and no source or sink.
pub fn engine_app(config: &Config) -> App {
    let mut app = App::new();
    app.add_plugins(CorePlugin);
    insert_params(&mut app, config);
    set_executor(&mut app, config);
    app
}

/// The configured parameters of the core stages as resources.
pub fn insert_params(app: &mut App, config: &Config) {
    app.insert_resource(config.distance)
        .insert_resource(config.ttc)
        .insert_resource(config.risk)
        .insert_resource(config.hysteresis)
        .insert_resource(config.metrics)
        .insert_resource(CueMethod(config.warn.cue_method))
        .insert_resource(config.cue);
}

fn set_executor(app: &mut App, config: &Config) {
    let parallelism = match config.engine.executor {
        ExecutorKind::Single => Parallelism::Single,
        ExecutorKind::Multi => Parallelism::Multi { threads: config.engine.compute_threads },
    };
    set_parallelism(app, parallelism);
}

/// Steps the schedule once per frame until the source reports the end of
/// its stream, or `max_frames` have run. Returns the number of frames.
pub fn run_headless(app: &mut App, max_frames: u64, realtime: bool) -> u64 {
    let mut frames = 0;
    let mut start: Option<(std::time::Instant, u64)> = None;
    while frames < max_frames {
        app.update();
        frames += 1;
        if realtime && let Some(clock) = app.world().get_resource::<FrameClock>() {
            // Sleep until the wall clock has caught up with the sensor clock.
            let (wall0, t0) = *start.get_or_insert((std::time::Instant::now(), clock.t_ns));
            let due = std::time::Duration::from_nanos(clock.t_ns.saturating_sub(t0));
            match due.checked_sub(wall0.elapsed()) {
                // A clock jump in the recording: start the pacing again from here.
                Some(wait) if wait > std::time::Duration::from_secs(1) => {
                    start = Some((std::time::Instant::now(), clock.t_ns));
                }
                Some(wait) => std::thread::sleep(wait),
                None => {}
            }
        }
        if app.world().get_resource::<StreamEnd>().is_some_and(|e| e.0) {
            break;
        }
    }
    frames
}
