//! `hpps`: the command-line front end; the command line itself is [`hpps_cli::cli`].
use clap::Parser;
use hpps_cli::cli::{self, Cli};

fn main() {
    if let Err(e) = cli::run(Cli::parse()) {
        eprintln!("error: {e}");
        std::process::exit(1);
    }
}
