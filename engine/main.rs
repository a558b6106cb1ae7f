//! The `pedrisk` binary: parses the command line and reports an error once.

use clap::Parser;

fn main() {
    let cli = pedrisk::cli::Cli::parse();
    // Ctrl-C removes the files in flight: nothing is left cut short.
    pedrisk_output::install_interrupt_handler();
    if let Err(e) = pedrisk::cli::run(cli) {
        if !matches!(e, pedrisk::EngineError::BrokenPipe) {
            // stderr may be closed too: nothing is left to tell then.
            use std::io::Write;
            let _ = writeln!(std::io::stderr(), "pedrisk: {e}");
        }
        std::process::exit(e.exit_code());
    }
}
