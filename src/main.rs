//! `superdense`: the command-line door onto the library.

mod cli;

use std::process::ExitCode;

use clap::Parser;

fn main() -> ExitCode {
    let args = cli::Cli::parse();
    match cli::dispatch(args) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            // Bad input (a file, an option) exits 2; anything else 1.
            let bad_input = e
                .downcast_ref::<superdense::Error>()
                .map(|e| e.is_bad_input())
                .unwrap_or(false);
            ExitCode::from(if bad_input { 2 } else { 1 })
        }
    }
}
