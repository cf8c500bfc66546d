//! The drumcal binary: parse, run, map errors to exit codes (0 ok, 1 failed, 2 bad input).

use clap::Parser;

fn main() {
    let cli = drumcal::cli::Cli::parse();
    if let Err(e) = drumcal::cli::run(cli) {
        eprintln!("error: {e}");
        std::process::exit(e.exit_code());
    }
}
