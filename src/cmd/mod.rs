//! One module per subcommand. Each exposes `Args` and `run(Args) -> CliResult`.
pub mod bench;
pub mod demo;
pub mod detect;
pub mod devices;
pub mod eval_localization;
pub mod eval_pipeline;
pub mod forward;
pub mod keypoints;
pub mod locate;
pub mod parity;
pub mod sim_plan;
pub mod synth;
pub mod track;

/// Every subcommand returns this; the message is printed as `error: ...`.
pub type CliResult = Result<(), Box<dyn std::error::Error>>;

/// `--adapter`, shared by every command that runs on the GPU.
#[derive(clap::Args, Clone, Debug, Default)]
pub struct DeviceArgs {
    /// Adapter to use: a case-insensitive substring of its name (see `hpps devices`).
    #[arg(long, env = "HPPS_ADAPTER")]
    pub adapter: Option<String>,
    /// Convolution precision: f32 (default), f16-storage (f16 weights, f32 arithmetic) or
    /// f16 (also f16 arithmetic where the adapter and kernel support it). Also HPPS_PRECISION.
    #[arg(long, value_parser = ["f32", "f16-storage", "f16"])]
    pub precision: Option<String>,
    /// Time every conv algorithm on each new layer shape once and keep the fastest, cached
    /// per adapter in $HPPS_CACHE_DIR (default ~/.cache/hpps)/autotune.json. Also HPPS_AUTOTUNE=1.
    #[arg(long)]
    pub autotune: bool,
}

impl DeviceArgs {
    /// Open the adapter and say on stderr which one runs (and whether it is software).
    pub fn open(&self) -> Result<std::sync::Arc<hpps_runtime::Gpu>, hpps_runtime::Error> {
        let mut gpu = hpps_runtime::Gpu::new(self.adapter.as_deref())?;
        if let Some(p) = &self.precision {
            gpu.precision = hpps_runtime::Precision::parse(p)?;
        }
        if self.autotune && gpu.autotune_stats().is_none() {
            gpu.enable_autotune(None);
        }
        eprintln!("{}", gpu.describe());
        Ok(std::sync::Arc::new(gpu))
    }
}
