//! pedrisk sources and sinks: the parts with I/O.
//!
//! The embedding API for device firmware lives in `pedrisk-core`
//! (`pedrisk_core::host`), which depends on none of this crate.
//! * [`cue_audio`]: cue commands into stereo sound (shared by the WAV
//!   renderer and `audio_out`, the cpal output of feature `audio`).
//! * `realsense_source` (feature `realsense`): D4xx cameras and `.bag` playback.
//! * [`truth`]: experiment 1's source, ground-truth object states from a
//!   sampled scene or real trajectories, with the paper's noise types.
//! * [`sim_source`]: experiments 2–5's source, the sensor simulator.
//! * [`run_files`]: the CSV files every run writes with `--out`.
//! * [`ros2`]: CDR and the ROS 2 messages of rosbag2 recordings.
//! * `sim_record` (feature `mcap`): a simulated run as a rosbag2 MCAP bag.
//! * `foxglove_sink` (feature `foxglove`, live server with `live`): the
//!   engine's outputs as a Foxglove-viewable MCAP.
//! * `rerun_sink` (feature `rerun`, off by default): the same outputs as a
//!   Rerun recording (`.rrd`).
//! * [`states_source`]: a run's object states and ground truth recorded and
//!   played back, for tuning the methods without re-running perception.
//! * [`preview`]: a PNG of a simulated frame and the scene from above.
//! * [`depth_stats`]: valid-pixel ratio and plane residuals of depth images,
//!   real and simulated, to ground the noise profile.
//!
//! Hardware and heavy formats (RealSense, audio, MCAP, Foxglove, Rerun) are cargo
//! features, so that a firmware build (`--no-default-features`) takes none.
#![allow(
    missing_docs,
    reason = "not every public item is documented yet; pedrisk-core, the firmware API, is (the lint is on there)"
)]

#[cfg(feature = "audio")]
pub mod audio_out;
#[cfg(feature = "mcap")]
pub mod bag_reader;
pub mod cue_audio;
pub mod depth_stats;
pub mod error;
#[cfg(feature = "foxglove")]
pub mod foxglove_sink;
#[cfg(feature = "mcap")]
pub mod inspect;
pub mod preview;
#[cfg(feature = "realsense")]
pub mod realsense_source;
#[cfg(feature = "mcap")]
pub mod replay_source;
#[cfg(feature = "rerun")]
pub mod rerun_sink;
pub mod ros2;
pub mod run_files;
#[cfg(feature = "mcap")]
pub mod sim_record;
pub mod sim_source;
pub mod states_source;
pub mod truth;

pub use error::{InputError, OutputError};
pub use run_files::{RunFiles, RunFilesPlugin};
pub use truth::{StateMode, StateNoise, TruthSource, TruthSourcePlugin, VelocitySource};
