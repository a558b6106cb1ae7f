//! `pedrisk noise`: the position-noise and id-swap sweeps (the work is `pedrisk_lab::analysis`).

pub use pedrisk_lab::analysis::NoiseArgs;

use crate::error::EngineError;

/// Runs `noise` and returns what it prints.
pub fn noise(args: &NoiseArgs) -> Result<String, EngineError> {
    pedrisk_lab::analysis::noise(args)
}
