//! The drumcal binary: parse, run, map errors to exit codes (0 ok, 1 failed, 2 bad input).

use clap::Parser;

mod cli;

fn main() {
    // A closed pipe (`drumcal verify --json | head`) ends the process quietly, as it does
    // other Unix tools, instead of a panic in `println!`.
    #[cfg(unix)]
    // SAFETY: setting a signal's disposition to the default before any thread starts.
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
    }
    // Ctrl-C or SIGTERM removes the folder locks this run holds before it ends.
    drumcal::exec::interrupt::install();
    let cli = cli::Cli::parse();
    if let Err(e) = cli::run(cli) {
        eprintln!("error: {e}");
        std::process::exit(e.exit_code());
    }
}
