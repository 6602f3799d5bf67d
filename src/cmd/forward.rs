//! `hpps forward MODEL --weights W --input IN --output OUT`: the raw-tensor interface.
//! IN holds `images` f32 [N, 3, H, W] (as the model expects it: YOLOv5 letterboxed RGB in
//! 0..1, HRNet/MEBOW normalised crops); OUT gets the model's outputs by name.
use super::{CliResult, DeviceArgs};
use hpps_runtime::{weights, Weights};
use std::path::PathBuf;

/// `hpps forward` options.
#[derive(clap::Args)]
pub struct Args {
    /// yolov5, hrnet or mebow.
    pub model: String,
    /// The network's weights (safetensors).
    #[arg(long)]
    pub weights: PathBuf,
    /// safetensors file holding `images`, f32 [N, 3, H, W], as the model expects it.
    #[arg(long)]
    pub input: PathBuf,
    /// Where to write the outputs by name (safetensors).
    #[arg(long)]
    pub output: PathBuf,
    /// Overwrite OUT if it exists.
    #[arg(long)]
    pub force: bool,
    /// The adapter, precision and autotune options.
    #[command(flatten)]
    pub device: DeviceArgs,
}

/// Runs `hpps forward`.
pub fn run(a: Args) -> CliResult {
    hpps::output::OutputPlan::new(a.force)
        .input("--input", &a.input)
        .input("--weights", &a.weights)
        .output("--output", &a.output)?;
    let input = Weights::open(&a.input)?;
    let images = input.get("images")?;
    let gpu = a.device.open()?;
    let w = Weights::open(&a.weights)?;
    let mut net = hpps_models::load(&a.model, &gpu, &w)?;
    eprintln!("{}", net.describe());
    let t = std::time::Instant::now();
    let outputs = net.forward(&images, false)?;
    eprintln!("forward of {:?} in {:.3} s", images.shape, t.elapsed().as_secs_f64());
    for (name, t) in &outputs {
        println!("{name}: {:?}", t.shape);
    }
    weights::save(&a.output, &outputs, None, a.force)?;
    println!("wrote {}", a.output.display());
    Ok(())
}
