//! `hpps devices`
use super::CliResult;

#[derive(clap::Args, Default)]
pub struct Args {}

pub fn run(_args: Args) -> CliResult {
    Ok(())
}
