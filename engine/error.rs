use pedrisk_scenes::SceneError;

/// Every error the engine reports to a user. Input errors (files, config,
/// arguments) exit with 2, failures to write output with 1.
#[derive(Debug, thiserror::Error)]
pub enum EngineError {
    #[error(transparent)]
    Scene(#[from] SceneError),
    #[error("{file}:{line}: {msg}")]
    Config { file: String, line: usize, msg: String },
    #[error("{0}")]
    Usage(String),
    #[error("writing output: {0}")]
    Output(String),
}

impl EngineError {
    pub fn exit_code(&self) -> i32 {
        match self {
            EngineError::Output(_) => 1,
            _ => 2,
        }
    }
}
