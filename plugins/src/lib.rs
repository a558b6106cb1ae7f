//! pedrisk sources and sinks: the parts with I/O.
//!
//! * [`truth`]: experiment 1's source, ground-truth object states from a
//!   sampled scene or real trajectories, with the paper's noise types.
//! * [`run_files`]: the CSV files every run writes with `--out`.
//!
//! Hardware and heavy formats (RealSense, audio, MCAP) will come as cargo
//! features so that a firmware build takes none of them.

pub mod run_files;
pub mod truth;

pub use run_files::{RunFiles, RunFilesPlugin};
pub use truth::{StateNoise, TruthSource, TruthSourcePlugin, VelocitySource};
