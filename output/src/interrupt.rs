//! Ctrl-C and SIGTERM: one handler for the whole process.

use std::sync::atomic::{AtomicBool, Ordering};

/// Set by the first interrupt when a command asked to finish its step.
static STOP_REQUESTED: AtomicBool = AtomicBool::new(false);
/// Whether the running command finishes its step on the first interrupt.
static GRACEFUL: AtomicBool = AtomicBool::new(false);

/// Installs the process's interrupt handler (once; later calls do
/// nothing). An interrupt removes every temporary in flight and exits with
/// 130: whatever was renamed into place is whole, nothing is cut mid-line,
/// and a run directory's `run.json` still says `"complete": false`.
pub fn install_interrupt_handler() {
    static INSTALL: std::sync::Once = std::sync::Once::new();
    INSTALL.call_once(|| {
        // If a handler cannot be installed (another library owns the
        // signal), an interrupt kills the process as it would anyway; the
        // temporaries it leaves are dot-files the next --force run removes.
        let _ = ctrlc::set_handler(|| {
            if GRACEFUL.load(Ordering::SeqCst) && !STOP_REQUESTED.swap(true, Ordering::SeqCst) {
                eprintln!(
                    "\ninterrupted: finishing the current step, then writing what is done (Ctrl-C again to quit now)"
                );
                return;
            }
            let _held = crate::atomic::remove_in_flight();
            eprintln!("\npedrisk: interrupted; files not finished were removed, a run directory's run.json says it is unfinished");
            std::process::exit(130);
        });
    });
}

/// For long commands that can stop between steps (tuning, sweeps): the
/// first interrupt only sets the returned flag; a second one quits now.
pub fn finish_step_on_interrupt() -> &'static AtomicBool {
    install_interrupt_handler();
    GRACEFUL.store(true, Ordering::SeqCst);
    &STOP_REQUESTED
}

/// Whether an interrupt asked the running command to stop after its step.
pub fn stop_requested() -> bool {
    STOP_REQUESTED.load(Ordering::Relaxed)
}
