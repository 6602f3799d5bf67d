//! The main job, run by `cargo run --release` with no arguments. Until the full
//! HPPS demo lands it lists the adapters, which is the first thing a newcomer needs.
use super::CliResult;

pub fn run_default() -> CliResult {
    super::devices::run(super::devices::Args::default())
}
