//! The `jpp` binary. Errors are printed on one line and exit with status 1
//! (2 for command-line usage errors, from clap).

use clap::Parser;
use jpp_server::cli::{Cli, run};

fn main() -> std::process::ExitCode {
    let cli = Cli::parse();
    match run(&cli) {
        Ok(line) => {
            println!("{line}");
            std::process::ExitCode::SUCCESS
        }
        Err(e) => {
            // `{:#}` joins the error's causes with ": "; some parsers' messages
            // span lines, so fold all whitespace to keep the reason on one line.
            let reason = format!("{e:#}").split_whitespace().collect::<Vec<_>>().join(" ");
            eprintln!("error: {reason}");
            std::process::ExitCode::FAILURE
        }
    }
}
