//! pedrisk: a collision-warning engine for wearable assist devices for
//! people with vision impairment.
//!
//! This crate assembles the engine from the workspace's crates:
//! `pedrisk-components` (plain data), `pedrisk-systems` (the stages and
//! their `SystemSet`s), `pedrisk-scenes` (scenes and trajectories) and
//! `pedrisk-plugins` (sources and sinks). It holds configuration loading
//! ([`config`]), the app assembly and headless runner ([`app`]), the
//! experiment harness ([`experiment`]), reports ([`report`]), the CLI
//! ([`cli`]) and its commands: replays ([`replay`]), tuning and analyses
//! ([`optimize`], [`analysis`], [`results`]), cue rendering ([`cues`]), the
//! live device run ([`live`]) and the schedule bench ([`bench`]). Firmware
//! embeds `pedrisk_plugins::host` instead, which needs none of this crate.

pub mod analysis;
pub mod app;
pub mod bench;
pub mod cli;
pub mod config;
pub mod cues;
pub mod error;
pub mod experiment;
pub mod live;
pub mod optimize;
pub mod perceive;
pub mod plot;
pub mod replay;
pub mod report;
pub mod results;
pub mod track_file;

pub use app::{engine_app, run_headless};
pub use config::Config;
pub use error::EngineError;
