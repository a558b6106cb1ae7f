//! The pedrisk laboratory: everything that runs the engine to measure it.
//!
//! * [`config`]: `pedrisk.toml`, validated, and its conversion into the
//!   core's `PipelineSettings` (the one assembly path).
//! * [`app`]: the engine app for a config and the headless runner.
//! * [`experiment`]: the experiment harness: episodes from ground truth,
//!   the simulator, recorded states or recordings, run and pooled.
//! * [`report`]: per-run `report.json` and the experiment table.
//! * [`optimize`]: the genetic tuning of the methods on recorded states.
//! * [`analysis`]: the noise sweeps and the parameter correlations.
//! * [`results`]: the full results (table, tuning, analyses, plots).
//! * [`plot`]: the band plots and heatmaps.
//! * [`summary`]: sharded batch runs and their exact merge.
//! * [`inputs`], [`batch`]: finding inputs; worker pools and progress bars.
//! * [`error`]: [`EngineError`], the error of every entry point.
//!
//! The CLI (`pedrisk`) is a thin layer over this crate; firmware needs none
//! of it (`pedrisk-core`).
#![allow(
    missing_docs,
    reason = "not every public item is documented yet; pedrisk-core, the firmware API, is (the lint is on there)"
)]

pub mod analysis;
pub mod app;
pub mod batch;
pub mod cmaes;
pub mod config;
pub mod error;
pub mod experiment;
pub mod inputs;
pub mod optimize;
pub mod plot;
pub mod predict;
pub mod report;
pub mod results;
pub mod summary;

pub use app::{engine_app, run_headless};

/// The git commit pedrisk was built from ("unknown" outside a checkout), as
/// report.json and run.json record it.
pub const COMMIT: &str = env!("PEDRISK_COMMIT");
pub use config::Config;
pub use error::EngineError;
