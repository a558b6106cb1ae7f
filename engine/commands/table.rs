//! `pedrisk table`: Table I with parameters tuned on the training scenes, scored on the test scenes (the work is `pedrisk_lab::results`).

pub use pedrisk_lab::results::TableArgs;

use crate::error::EngineError;

/// Runs `table` and returns what it prints.
pub fn table(args: &TableArgs) -> Result<String, EngineError> {
    pedrisk_lab::results::table(args)
}
