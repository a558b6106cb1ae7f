//! The errors of the sources and sinks, by direction: what a user gave
//! (exit 2 in the CLI) and what the engine failed to write (exit 1).

/// An input (a recording, an image, a camera description) that is missing,
/// unreadable or malformed; the message names the file.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[error("{0}")]
pub struct InputError(pub String);

/// A run's output that could not be written; the message names the file.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[error("{0}")]
pub struct OutputError(pub String);

impl From<String> for InputError {
    fn from(message: String) -> Self {
        Self(message)
    }
}

impl From<String> for OutputError {
    fn from(message: String) -> Self {
        Self(message)
    }
}

/// Every file a source or sink writes goes through `pedrisk_output`.
impl From<pedrisk_output::OutputError> for OutputError {
    fn from(e: pedrisk_output::OutputError) -> Self {
        Self(e.to_string())
    }
}
