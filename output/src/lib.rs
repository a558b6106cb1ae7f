//! How every pedrisk command writes a file, so that output integrity is one
//! mechanism rather than a habit of each command:
//!
//! - [`AtomicFile`] and [`write_via`]: a file is written to a temporary beside
//!   it (`.pedrisk-tmp-PID-N-NAME`, same directory, so the rename cannot cross a
//!   file system) and renamed into place only when it is whole. A reader
//!   sees the old file or the new one, never half of either; a failed or
//!   dropped write leaves nothing behind.
//! - Only a regular file (or nothing) is replaced: a symlink, a device, a
//!   FIFO or a directory where the output should go is an error, not
//!   overwritten.
//! - [`RunDir`]: a command that writes a directory of files (`evaluate`,
//!   `replay`, `perceive`, `simulate`, `live`) marks it with `run.json`,
//!   `"complete": false` when it starts and the list of files it wrote,
//!   with their sizes, when it ends. A second run into a used directory is
//!   refused unless it is asked to replace it (`--force`).
//! - With the `signals` feature, [`install_interrupt_handler`]: Ctrl-C or
//!   SIGTERM removes every temporary in flight and exits with 130; what was
//!   renamed into place before is whole, and `run.json` still says the run
//!   did not finish.
//!
//! Atomic against a killed process, not against a power cut: files are not
//! fsynced (a corpus run writes thousands of small files, and a sync each
//! would cost more than the run).

mod atomic;
#[cfg(feature = "signals")]
mod interrupt;
mod run_dir;

pub use atomic::{AtomicFile, PendingFile, TEMP_PREFIX, refuse_non_regular, write_atomic, write_via};
#[cfg(feature = "signals")]
pub use interrupt::{finish_step_on_interrupt, install_interrupt_handler, stop_requested};
pub use run_dir::{MANIFEST, RunDir, RunInfo, fingerprint};

use std::path::{Path, PathBuf};

/// Why an output could not be written. [`OutputError::is_usage`] tells the
/// CLI which of them are the user's to fix (exit 2: a used directory) and
/// which are write failures (exit 1).
#[derive(Debug, thiserror::Error)]
pub enum OutputError {
    /// The operating system refused a write, a rename or a directory.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file or directory.
        path: PathBuf,
        /// What the operating system said.
        source: std::io::Error,
    },
    /// Something other than a regular file is where the output should go.
    #[error("{}: exists and is not a regular file; not replaced", path.display())]
    NotRegular {
        /// The output's path.
        path: PathBuf,
    },
    /// The directory holds an earlier run and replacing it was not asked for.
    #[error(
        "{}: holds an earlier run ({state}, see its run.json); pass --force to replace it, or choose another directory",
        dir.display()
    )]
    UsedRunDir {
        /// The directory.
        dir: PathBuf,
        /// `complete` or `interrupted`.
        state: &'static str,
    },
    /// The directory holds files that no pedrisk run wrote: never replaced,
    /// not even with `--force`.
    #[error(
        "{}: is not empty and holds no pedrisk run.json; choose a new or empty directory (even --force does not replace files pedrisk did not write)",
        dir.display()
    )]
    ForeignDir {
        /// The directory.
        dir: PathBuf,
    },
    /// A recording that is never written over a file was asked for where
    /// one exists.
    #[error("{}: exists; a {what} is never written over a file", path.display())]
    Exists {
        /// The output's path.
        path: PathBuf,
        /// What the output is (`Foxglove recording`).
        what: &'static str,
    },
    /// Ctrl-C arrived: no new output is started.
    #[error("interrupted")]
    Interrupted,
}

impl OutputError {
    /// The user's to fix (exit 2), not a failure to write (exit 1).
    pub fn is_usage(&self) -> bool {
        matches!(self, OutputError::UsedRunDir { .. } | OutputError::ForeignDir { .. })
    }

    pub(crate) fn io(path: &Path, source: std::io::Error) -> OutputError {
        OutputError::Io { path: path.to_path_buf(), source }
    }
}
