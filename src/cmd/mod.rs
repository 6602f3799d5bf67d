//! One module per subcommand. Each exposes `Args` and `run(Args) -> CliResult`.
pub mod demo;
pub mod devices;
pub mod eval_localization;
pub mod locate;
pub mod synth;

/// Every subcommand returns this; the message is printed as `error: ...`.
pub type CliResult = Result<(), Box<dyn std::error::Error>>;
