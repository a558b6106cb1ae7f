//! The pedrisk engine as device firmware embeds it.
//!
//! This crate is the firmware-facing layer: it depends on the plain data
//! (`pedrisk-components`) and the stages (`pedrisk-systems`) and on nothing
//! that reads or writes files, simulates, plots, or talks to hardware or a
//! sound card (CI checks its `cargo tree`).
//!
//! * [`pipeline`]: [`PipelinePlugin`], the one way the stages are assembled
//!   from validated parameters ([`PipelineSettings`]), used by every caller:
//!   the CLI's commands, the host API, benches and tests.
//! * [`source`]: the [`FrameSource`] trait and its one generic plugin
//!   ([`FrameSourcePlugin`]), through which the simulator, recordings, the
//!   RealSense cameras and the host feed depth and IMU frames.
//! * [`host`]: the embedding API ([`host::Engine`], [`host::PedriskPlugin`]):
//!   push depth and IMU, step, read warnings and cues.

pub mod host;
pub mod pipeline;
pub mod source;

pub use pipeline::{Parallelism, PerceptionSettings, PipelinePlugin, PipelineSettings, set_parallelism};
pub use source::{
    FrameSource, FrameSourcePlugin, ReportedStates, SensorFrame, StateSource, StateSourcePlugin, StateStep,
};
