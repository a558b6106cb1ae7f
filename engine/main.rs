use clap::Parser;

fn main() {
    let cli = pedrisk::cli::Cli::parse();
    if let Err(e) = pedrisk::cli::run(cli) {
        eprintln!("pedrisk: {e}");
        std::process::exit(e.exit_code());
    }
}
