//! `pedrisk results`: the table, both sweeps and the correlation into one directory (the work is `pedrisk_lab::results`).

pub use pedrisk_lab::results::ResultsArgs;

use crate::error::EngineError;

/// Runs `results` and returns what it prints.
pub fn results(args: &ResultsArgs) -> Result<String, EngineError> {
    pedrisk_lab::results::results(args)
}
