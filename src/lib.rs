#![warn(missing_docs)]
//! The `hpps` command-line tool's library half: the subcommands, plus re-exports of
//! the workspace crates so tests, benchmarks and users can reach everything from one crate.
pub mod annotate;
pub mod cli;
pub mod cmd;
pub mod perception;
pub use hpps;
pub use hpps_models as models;
pub use hpps_runtime as runtime;
pub use hpps_sim;
