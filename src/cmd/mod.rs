//! One module per subcommand. Each exposes `Args` and `run(Args) -> CliResult`.
pub mod approach_view;
pub mod bench;
pub mod demo;
pub mod detect;
pub mod devices;
pub mod eval_dataset;
pub mod eval_localization;
pub mod eval_pipeline;
pub mod forward;
pub mod keypoints;
pub mod locate;
pub mod parity;
pub mod sim_approach;
pub mod sim_plan;
pub mod synth;
pub mod track;

/// Every subcommand returns this; the message is printed as `error: ...`.
pub type CliResult = Result<(), Box<dyn std::error::Error>>;

pub use hpps_sim::synth::progress::Progress;

/// `--size` of every command: `N` (square) or `WxH`, width first, both positive whole numbers.
/// Returns (width, height); `flag` names the option in the error.
pub fn parse_wxh(flag: &str, s: &str) -> Result<(usize, usize), String> {
    let bad =
        || format!("{flag} `{s}`: expected N or WxH (width x height, e.g. 640 or 640x384), positive whole numbers");
    let num = |t: &str| match t.trim().parse::<usize>() {
        Ok(n) if n > 0 => Ok(n),
        _ => Err(bad()),
    };
    match s.split_once(['x', 'X']) {
        Some((w, h)) => Ok((num(w)?, num(h)?)),
        None => {
            let n = num(s)?;
            Ok((n, n))
        }
    }
}

/// On a software (CPU) adapter, says once on stderr what `what` (e.g. "the first frame") cost
/// on this device, measured: the adapter line only warns that the networks run on the CPU.
pub fn note_software_cost(gpu: &hpps_runtime::Gpu, what: &str, secs: f64) {
    if gpu.summary.is_software() {
        eprintln!("note: software adapter: {what} took {secs:.2} s on this device");
    }
}

/// The device options shared by every command that runs on the GPU: each flag also reads
/// its `HPPS_*` environment variable, and a value that is not one of the listed ones is an
/// error that names it.
#[derive(clap::Args, Clone, Debug)]
pub struct DeviceArgs {
    /// Adapter to use: its index in `hpps devices`, or a case-insensitive substring of its name.
    #[arg(long, env = "HPPS_ADAPTER")]
    pub adapter: Option<String>,
    /// Convolution precision: f32, f16-storage (f16 weights, f32 arithmetic) or f16 (also f16
    /// arithmetic where the adapter and kernel support it).
    #[arg(long, env = "HPPS_PRECISION", value_enum, default_value_t = PrecisionArg::F32)]
    pub precision: PrecisionArg,
    /// Convolution kernel family instead of the adapter's rule (see `hpps devices`).
    #[arg(long = "conv", env = "HPPS_CONV", value_enum)]
    pub conv: Option<ConvArg>,
    /// Winograd F(2x2,3x3) for 3x3 stride-1 convolutions: where measured faster (auto),
    /// wherever legal (on, also 1) or never (off, also 0).
    #[arg(long, env = "HPPS_WINOGRAD", value_enum, default_value_t = WinogradArg::Auto)]
    pub winograd: WinogradArg,
    /// The subgroup kernels' 1x1 GEMM for 1x1 stride-1 layers (off: for A/B measurements).
    #[arg(long, env = "HPPS_CONV_GEMM", value_enum, default_value_t = Toggle::On)]
    pub conv_gemm: Toggle,
    /// The subgroup kernels' narrow form for layers of at most 16 output channels.
    #[arg(long, env = "HPPS_CONV_NARROW", value_enum, default_value_t = Toggle::On)]
    pub conv_narrow: Toggle,
    /// Time every conv algorithm on each new layer shape once and keep the fastest, cached per
    /// adapter in the autotune cache. `--autotune` alone means on.
    #[arg(long, env = "HPPS_AUTOTUNE", value_enum, default_value_t = Toggle::Off, num_args = 0..=1,
          require_equals = true, default_missing_value = "on")]
    pub autotune: Toggle,
    /// Folder of the autotune cache (autotune.json) [default: $XDG_CACHE_HOME/hpps, else ~/.cache/hpps].
    #[arg(long, env = "HPPS_CACHE_DIR")]
    pub cache_dir: Option<std::path::PathBuf>,
}

/// `--precision`.
#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum PrecisionArg {
    /// f32 weights and arithmetic.
    F32,
    /// f16 weights, f32 arithmetic.
    F16Storage,
    /// f16 weights and, where supported, f16 arithmetic.
    F16,
}

/// `--conv`: the convolution kernel family.
#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum ConvArg {
    /// Portable: no subgroups, no shared memory.
    Direct,
    /// 8-lane subgroup broadcasts (CPU adapters).
    Subgroup,
    /// Shared-memory tiled implicit GEMM (GPUs).
    Tiled,
}

/// `--winograd`.
#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum WinogradArg {
    /// Where measured faster.
    Auto,
    /// Wherever legal.
    #[value(alias = "1")]
    On,
    /// Never.
    #[value(alias = "0")]
    Off,
}

/// An on/off switch (`1`/`0` and `true`/`false` also accepted).
#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum Toggle {
    /// On.
    #[value(alias = "1", alias = "true")]
    On,
    /// Off.
    #[value(alias = "0", alias = "false")]
    Off,
}

/// Only the device options, to read them from the environment alone.
#[derive(clap::Parser)]
struct DeviceOnly {
    #[command(flatten)]
    device: DeviceArgs,
}

impl Default for DeviceArgs {
    fn default() -> Self {
        DeviceArgs {
            adapter: None,
            precision: PrecisionArg::F32,
            conv: None,
            winograd: WinogradArg::Auto,
            conv_gemm: Toggle::On,
            conv_narrow: Toggle::On,
            autotune: Toggle::Off,
            cache_dir: None,
        }
    }
}

impl DeviceArgs {
    /// The options as the environment alone sets them (for commands run without flags).
    pub fn from_env() -> Result<DeviceArgs, clap::Error> {
        use clap::Parser;
        Ok(DeviceOnly::try_parse_from(["hpps"])?.device)
    }

    /// The runtime's options for these flags.
    pub fn options(&self) -> hpps_runtime::GpuOptions {
        use hpps_runtime::{ConvPolicy, ConvVariant, Precision, Winograd};
        hpps_runtime::GpuOptions {
            adapter: self.adapter.clone().filter(|a| !a.is_empty()),
            precision: match self.precision {
                PrecisionArg::F32 => Precision::F32,
                PrecisionArg::F16Storage => Precision::F16Storage,
                PrecisionArg::F16 => Precision::F16,
            },
            conv: ConvPolicy {
                family: self.conv.map(|c| match c {
                    ConvArg::Direct => ConvVariant::Direct,
                    ConvArg::Subgroup => ConvVariant::Subgroup,
                    ConvArg::Tiled => ConvVariant::Tiled,
                }),
                winograd: match self.winograd {
                    WinogradArg::Auto => Winograd::Auto,
                    WinogradArg::On => Winograd::Always,
                    WinogradArg::Off => Winograd::Never,
                },
                gemm1x1: self.conv_gemm == Toggle::On,
                narrow: self.conv_narrow == Toggle::On,
            },
        }
    }

    /// The autotune cache file: `--cache-dir`, else `$XDG_CACHE_HOME/hpps`, else
    /// `~/.cache/hpps`, else the temp dir.
    pub fn cache_file(&self) -> std::path::PathBuf {
        let env = |k: &str| std::env::var_os(k).filter(|v| !v.is_empty()).map(std::path::PathBuf::from);
        let dir = self
            .cache_dir
            .clone()
            .filter(|d| !d.as_os_str().is_empty())
            .or_else(|| env("XDG_CACHE_HOME").map(|d| d.join("hpps")))
            .or_else(|| env("HOME").map(|d| d.join(".cache").join("hpps")))
            .unwrap_or_else(|| std::env::temp_dir().join("hpps"));
        dir.join("autotune.json")
    }

    /// Open the adapter (with a tuner when autotune is on) and say on stderr which one runs
    /// (and whether it is software).
    pub fn open(&self) -> Result<std::sync::Arc<hpps_runtime::Gpu>, hpps_runtime::Error> {
        quiet_headless_vulkan();
        let mut gpu = hpps_runtime::Gpu::new(self.options())?;
        if self.autotune == Toggle::On {
            let tuner = hpps_runtime::Tuner::open(&gpu, Some(self.cache_file()));
            if let Some(p) = &tuner.stats().problem {
                eprintln!("hpps: {p}");
            }
            gpu.set_tuner(tuner);
        }
        eprintln!("{}", gpu.describe());
        Ok(std::sync::Arc::new(gpu))
    }
}

/// Mesa's WSI prints "XDG_RUNTIME_DIR is invalid or not set" on headless machines even for
/// compute-only use; point it at a private directory so our output stays readable. Called
/// before the first adapter is enumerated, while this process has one thread.
pub fn quiet_headless_vulkan() {
    if std::env::var_os("XDG_RUNTIME_DIR").is_some() {
        return;
    }
    let dir = std::env::temp_dir().join(format!("hpps-xdg-{}", std::process::id()));
    if std::fs::create_dir_all(&dir).is_ok() {
        #[cfg(unix)]
        {
            use std::os::unix::fs::PermissionsExt;
            let _ = std::fs::set_permissions(&dir, std::fs::Permissions::from_mode(0o700));
        }
        std::env::set_var("XDG_RUNTIME_DIR", &dir);
    }
}
