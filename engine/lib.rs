//! pedrisk: a collision-warning engine for wearable assist devices for
//! people with vision impairment.
//!
//! This crate is the `pedrisk` command line: [`cli`] parses and dispatches,
//! and each command is one module. The work is done by the workspace's
//! crates: `pedrisk-core` (the pipeline plugin, frame sources and the host
//! API firmware embeds), `pedrisk-components` (plain data),
//! `pedrisk-systems` (the stages), `pedrisk-scenes` (scenes, trajectories,
//! the simulator), `pedrisk-plugins` (sources and sinks with I/O) and
//! `pedrisk-lab` (configuration, experiments, tuning, analyses, reports and
//! plots), whose modules are re-exported here under their own names.
#![allow(
    missing_docs,
    reason = "not every public item is documented yet; pedrisk-core, the firmware API, is (the lint is on there)"
)]

pub mod cli;
pub mod commands;

pub use pedrisk_lab::{
    Config, EngineError, analysis, app, batch, config, engine_app, error, experiment, inputs, optimize, plot, report,
    results, run_headless, summary,
};
