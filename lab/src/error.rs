use pedrisk_scenes::SceneError;

/// Every error the engine reports to a user. Input errors (files, config,
/// arguments) exit with 2, failures to write output with 1, no usable
/// device (`pedrisk live` without cameras) with 3, a failed check the user
/// asked for (`bench --max-rss-mb`) with 4, a closed stdout with 141.
#[derive(Debug, thiserror::Error)]
pub enum EngineError {
    #[error(transparent)]
    Scene(#[from] SceneError),
    /// A scene the simulator cannot run, or its `[sim]` parameters.
    #[error(transparent)]
    Sim(#[from] pedrisk_scenes::sim::SimError),
    #[error("{file}:{line}: {msg}")]
    Config { file: String, line: usize, msg: String },
    #[error("{0}")]
    Usage(String),
    #[error("writing output: {0}")]
    Output(String),
    /// No usable device (cameras): exit code 3.
    #[error("{0}")]
    Device(String),
    /// A check the user asked for failed (`bench --max-rss-mb`): exit code 4.
    #[error("{0}")]
    CheckFailed(String),
    /// Whoever read stdout has gone (`pedrisk scenes | head -1`): the run
    /// ends quietly with 141, the status of a process ended by SIGPIPE.
    #[error("stdout closed")]
    BrokenPipe,
}

/// A bad input is the user's to fix (exit 2).
impl From<pedrisk_plugins::InputError> for EngineError {
    fn from(e: pedrisk_plugins::InputError) -> Self {
        EngineError::Usage(e.0)
    }
}

/// A failed write is an output error (exit 1).
impl From<pedrisk_plugins::OutputError> for EngineError {
    fn from(e: pedrisk_plugins::OutputError) -> Self {
        EngineError::Output(e.0)
    }
}

/// A used run directory is the user's to fix (exit 2); anything else that
/// stopped a write is a write failure (exit 1).
impl From<pedrisk_output::OutputError> for EngineError {
    fn from(e: pedrisk_output::OutputError) -> Self {
        if e.is_usage() { EngineError::Usage(e.to_string()) } else { EngineError::Output(e.to_string()) }
    }
}

impl EngineError {
    pub fn exit_code(&self) -> i32 {
        match self {
            EngineError::Output(_) => 1,
            EngineError::Device(_) => 3,
            EngineError::CheckFailed(_) => 4,
            EngineError::BrokenPipe => 141,
            _ => 2,
        }
    }
}
