//! `pedrisk optimize`: genetic tuning of a method on the training scenes (the work is `pedrisk_lab::optimize`).

pub use pedrisk_lab::optimize::OptimizeArgs;

use crate::error::EngineError;

/// Runs `optimize` and returns what it prints.
pub fn optimize(args: &OptimizeArgs) -> Result<String, EngineError> {
    pedrisk_lab::optimize::optimize(args)
}
