//! `hpps parity MODEL --weights W --reference REF`: run the model on REF's `images` with
//! its named intermediates and print, per tensor that REF also holds, the max-abs and
//! relative L2 error, marking the first one over the tolerance. This is how a user checks
//! a new device, a converted checkpoint or a kernel change against PyTorch.
use super::{CliResult, DeviceArgs};
use hpps_runtime::Weights;
use std::path::PathBuf;

#[derive(clap::Args)]
pub struct Args {
    /// yolov5, hrnet or mebow.
    pub model: String,
    #[arg(long)]
    pub weights: PathBuf,
    /// safetensors file with `images` and reference activations under the model's names.
    #[arg(long)]
    pub reference: PathBuf,
    /// Relative L2 error above which a tensor fails.
    #[arg(long, default_value_t = 1e-4)]
    pub tol: f64,
    #[command(flatten)]
    pub device: DeviceArgs,
}

/// Max abs error and relative L2 error of `got` against `want`.
pub fn errors(got: &[f32], want: &[f32]) -> (f64, f64) {
    let mut max = 0.0f64;
    let (mut num, mut den) = (0.0f64, 0.0f64);
    for (g, w) in got.iter().zip(want) {
        let d = (*g as f64 - *w as f64).abs();
        max = max.max(d);
        num += d * d;
        den += (*w as f64) * (*w as f64);
    }
    (max, (num / den.max(1e-300)).sqrt())
}

pub fn run(a: Args) -> CliResult {
    let reference = Weights::open(&a.reference)?;
    let images = reference.get("images")?;
    let gpu = a.device.open()?;
    let w = Weights::open(&a.weights)?;
    let mut net = hpps_models::load(&a.model, &gpu, &w)?;
    eprintln!("{}", net.describe());
    let outputs = net.forward(&images, true)?;
    println!("{:<16} {:>20} {:>12} {:>12}", "tensor", "shape", "max abs", "rel L2");
    let mut first_bad: Option<String> = None;
    let mut compared = 0;
    for (name, got) in &outputs {
        if !reference.contains(name) {
            continue;
        }
        let want = reference.get(name)?;
        if want.shape != got.shape {
            return Err(format!(
                "{}: `{name}` has shape {:?} in the reference, the model gives {:?}",
                a.reference.display(),
                want.shape,
                got.shape
            )
            .into());
        }
        let (max, rel) = errors(&got.data, &want.data);
        compared += 1;
        let mark = if rel > a.tol && first_bad.is_none() {
            first_bad = Some(name.clone());
            "  <-- first over tolerance"
        } else if rel > a.tol {
            "  over"
        } else {
            ""
        };
        println!("{name:<16} {:>20} {max:>12.3e} {rel:>12.3e}{mark}", format!("{:?}", got.shape));
    }
    let skipped: Vec<&String> =
        reference.names().iter().filter(|n| *n != "images" && !outputs.iter().any(|(o, _)| o == *n)).collect();
    if !skipped.is_empty() {
        println!(
            "not compared (the model does not produce them): {}",
            skipped.iter().map(|s| s.as_str()).collect::<Vec<_>>().join(", ")
        );
    }
    if compared == 0 {
        return Err(format!("{} holds none of the model's tensors", a.reference.display()).into());
    }
    match first_bad {
        Some(n) => Err(format!("`{n}` and later tensors exceed the tolerance {:e}", a.tol).into()),
        None => {
            println!("all {compared} tensors within relative L2 {:e}", a.tol);
            Ok(())
        }
    }
}
