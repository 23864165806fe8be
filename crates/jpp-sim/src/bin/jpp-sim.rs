//! The `jpp-sim` binary. Errors are printed on one line and exit with
//! status 1 (2 for usage errors, from clap).

use clap::Parser;
use jpp_sim::cli::{Cli, run};

fn main() -> std::process::ExitCode {
    let cli = Cli::parse();
    match run(&cli) {
        Ok(out) => {
            println!("{out}");
            std::process::ExitCode::SUCCESS
        }
        Err(e) => {
            let reason = format!("{e:#}").split_whitespace().collect::<Vec<_>>().join(" ");
            eprintln!("error: {reason}");
            std::process::ExitCode::FAILURE
        }
    }
}
