//! `pedrisk predict`: trajectory predictors by ADE / FDE, leave one scene out (the work is `pedrisk_lab::predict`).

pub use pedrisk_lab::predict::PredictArgs;

use crate::error::EngineError;

/// Runs `predict` and returns what it prints.
pub fn predict(args: &PredictArgs) -> Result<String, EngineError> {
    pedrisk_lab::predict::predict(args)
}
