//! `pedrisk correlate`: the risk parameters' Spearman correlations with IoU (the work is `pedrisk_lab::analysis`).

pub use pedrisk_lab::analysis::CorrelateArgs;

use crate::error::EngineError;

/// Runs `correlate` and returns what it prints.
pub fn correlate(args: &CorrelateArgs) -> Result<String, EngineError> {
    pedrisk_lab::analysis::correlate(args)
}
