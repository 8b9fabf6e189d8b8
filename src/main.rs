//! `superdense`: the command-line door onto the library (its commands live in
//! [`superdense::cli`]).

use std::process::ExitCode;

fn main() -> ExitCode {
    superdense::cli::main()
}
