//! One module per `pedrisk` command. Each exposes its clap arguments and a
//! function that runs the command and returns what it prints; the
//! dispatcher ([`crate::cli`]) prints it.

pub mod bench;
pub mod config;
pub mod correlate;
pub mod cues;
pub mod depth_stats;
pub mod evaluate;
pub mod inspect;
pub mod live;
pub mod merge;
pub mod noise;
pub mod optimize;
pub mod perceive;
pub mod predict;
pub mod replay;
pub mod results;
pub mod scenes;
pub mod simulate;
pub mod table;
pub mod track;
