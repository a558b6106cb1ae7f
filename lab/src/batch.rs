//! Running batches: the worker pool and progress bars.

use crate::error::EngineError;

/// The pool that runs episodes or recordings in parallel: `--threads N`,
/// or one worker per core.
pub fn worker_pool(threads: Option<usize>) -> Result<rayon::ThreadPool, EngineError> {
    let threads = threads.unwrap_or(0);
    if threads > 256 {
        return Err(EngineError::Usage(format!("--threads must be at most 256, got {threads}")));
    }
    rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .map_err(|e| EngineError::Usage(format!("cannot start {threads} threads: {e}")))
}

/// A progress bar on stderr (hidden when it is not a terminal); `template`
/// is indicatif's, with `{bar:30}` for the bar.
pub fn progress_bar(len: u64, template: &str) -> indicatif::ProgressBar {
    let bar = indicatif::ProgressBar::new(len);
    if let Ok(style) = indicatif::ProgressStyle::with_template(template) {
        bar.set_style(style.progress_chars("=> "));
    }
    bar
}

/// What every batch command takes: its config and its worker threads.
#[derive(clap::Args, Clone, Debug, Default)]
pub struct RunSetup {
    /// Config file (pedrisk.toml); defaults otherwise. A tuning run keeps its other sections.
    #[arg(long, value_name = "FILE")]
    pub config: Option<std::path::PathBuf>,
    /// Worker threads running episodes or recordings in parallel (default: one per core).
    #[arg(long)]
    pub threads: Option<usize>,
}
