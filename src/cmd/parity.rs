//! `hpps parity --weights W --reference REF`: run the network on REF's `images` with its named
//! intermediates and report, per layer that REF also holds (in REF's execution order when it
//! records one), the max-abs error with the index where it occurs, and the relative L2 error,
//! marking the first layer over the tolerance. A non-finite value on either side fails the
//! layer. REF comes from `tools/reference/make_reference.py CHECKPOINT IMAGE...` (your own
//! checkpoint and images) or from the committed goldens: this is how a user checks a new
//! device, a converted checkpoint or a kernel change against PyTorch.
use super::{CliResult, DeviceArgs};
use hpps_runtime::{HostTensor, Weights};
use serde::Serialize;
use std::path::PathBuf;

/// `hpps parity` options.
#[derive(clap::Args)]
pub struct Args {
    /// yolov5, hrnet or mebow; by default the `kind` REF records (make_reference.py writes it),
    /// else inferred from the weights.
    pub model: Option<String>,
    /// The checkpoint to check (safetensors, as converted by tools/export).
    #[arg(long)]
    pub weights: PathBuf,
    /// safetensors file with `images` and reference activations under the model's names.
    #[arg(long)]
    pub reference: PathBuf,
    /// Relative L2 error above which a layer fails: a finite number > 0.
    #[arg(long, default_value_t = 1e-4)]
    pub tol: f64,
    /// Print one JSON document instead of the table.
    #[arg(long)]
    pub json: bool,
    /// The adapter, precision and autotune options.
    #[command(flatten)]
    pub device: DeviceArgs,
}

/// One compared layer.
#[derive(Clone, Debug, Serialize)]
pub struct LayerReport {
    /// Tensor name, as in the reference.
    pub name: String,
    /// Its shape.
    pub shape: Vec<usize>,
    /// Largest |got − want| (NaN-free layers only).
    pub max_abs: f64,
    /// Multi-dimensional index of `max_abs`, or of the first non-finite value.
    pub worst_index: Vec<usize>,
    /// The model's value at `worst_index`.
    pub got: f64,
    /// The reference's value there.
    pub want: f64,
    /// ‖got − want‖ / ‖want‖.
    pub rel_l2: f64,
    /// Non-finite values in the model's output.
    pub non_finite_got: usize,
    /// Non-finite values in the reference.
    pub non_finite_want: usize,
    /// Finite on both sides and within the tolerance.
    pub ok: bool,
}

/// The whole report (`--json`).
#[derive(Clone, Debug, Serialize)]
pub struct Report {
    /// Network kind (yolov5, hrnet, mebow).
    pub model: String,
    /// The weights file.
    pub weights: String,
    /// The reference file.
    pub reference: String,
    /// The adapter it ran on.
    pub adapter: String,
    /// Relative L2 tolerance.
    pub tol: f64,
    /// Compared layers, in execution order.
    pub layers: Vec<LayerReport>,
    /// The first failing layer.
    pub first_over_tolerance: Option<String>,
    /// Reference tensors the model does not report.
    pub not_compared: Vec<String>,
    /// Every layer passed.
    pub ok: bool,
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

fn unravel(mut flat: usize, shape: &[usize]) -> Vec<usize> {
    let mut idx = vec![0; shape.len()];
    for (i, &d) in shape.iter().enumerate().rev() {
        if d > 0 {
            idx[i] = flat % d;
            flat /= d;
        }
    }
    idx
}

/// Compares one layer: errors, worst index and non-finite counts; `ok` against `tol`.
pub fn compare(name: &str, got: &HostTensor, want: &HostTensor, tol: f64) -> LayerReport {
    let non_finite_got = got.data.iter().filter(|v| !v.is_finite()).count();
    let non_finite_want = want.data.iter().filter(|v| !v.is_finite()).count();
    let (max_abs, rel_l2) = errors(&got.data, &want.data);
    let worst = if non_finite_got + non_finite_want > 0 {
        got.data.iter().zip(&want.data).position(|(g, w)| !g.is_finite() || !w.is_finite()).unwrap_or(0)
    } else {
        let mut best = (0usize, -1.0f64);
        for (i, (g, w)) in got.data.iter().zip(&want.data).enumerate() {
            let d = (*g as f64 - *w as f64).abs();
            if d > best.1 {
                best = (i, d);
            }
        }
        best.0
    };
    let ok = non_finite_got == 0 && non_finite_want == 0 && rel_l2 <= tol;
    LayerReport {
        name: name.to_string(),
        shape: got.shape.clone(),
        max_abs,
        worst_index: unravel(worst, &got.shape),
        got: got.data.get(worst).map_or(f64::NAN, |&v| v as f64),
        want: want.data.get(worst).map_or(f64::NAN, |&v| v as f64),
        rel_l2,
        non_finite_got,
        non_finite_want,
        ok,
    }
}

fn kind_of(a: &Args, reference: &Weights, weights: &Weights) -> String {
    if let Some(m) = &a.model {
        return m.clone();
    }
    if let Some(k) = reference.metadata().get("kind") {
        return k.clone();
    }
    let meta = weights.metadata().get("model").map(|s| s.as_str()).unwrap_or("");
    if meta.starts_with("yolo") || weights.contains("model.24.anchors") {
        "yolov5".into()
    } else if meta == "mebow" || weights.contains("hoe_fc.weight") {
        "mebow".into()
    } else {
        "hrnet".into()
    }
}

/// JSON numbers cannot be NaN/inf: those print as null.
fn finite(v: f64) -> serde_json::Value {
    serde_json::Number::from_f64(v).map_or(serde_json::Value::Null, serde_json::Value::Number)
}

/// Runs `hpps parity`.
pub fn run(a: Args) -> CliResult {
    if !(a.tol.is_finite() && a.tol > 0.0) {
        return Err(format!("--tol must be a finite number > 0, got {}", a.tol).into());
    }
    let reference = Weights::open(&a.reference)?;
    let images = reference.get("images")?;
    if let Some(i) = images.data.iter().position(|v| !v.is_finite()) {
        return Err(format!("{}: `images` holds a non-finite value at flat index {i}", a.reference.display()).into());
    }
    let w = Weights::open(&a.weights)?;
    let kind = kind_of(&a, &reference, &w);
    let gpu = a.device.open()?;
    let mut net = hpps_models::load(&kind, &gpu, &w)?;
    eprintln!("{}", net.describe());
    let outputs = net.forward(&images, true)?;
    // Execution order as the reference records it (make_reference.py), else the model's.
    let order: Vec<String> =
        reference.metadata().get("order").and_then(|s| serde_json::from_str::<Vec<String>>(s).ok()).unwrap_or_default();
    let mut compared: Vec<&(String, HostTensor)> = outputs.iter().filter(|(n, _)| reference.contains(n)).collect();
    compared.sort_by_key(|(n, _)| order.iter().position(|o| o == n).unwrap_or(usize::MAX));
    let mut layers = vec![];
    for (name, got) in compared {
        let want = reference.get_any(name)?;
        if want.shape != got.shape {
            return Err(format!(
                "{}: `{name}` has shape {:?} in the reference, the model gives {:?} (was REF made from these weights?)",
                a.reference.display(),
                want.shape,
                got.shape
            )
            .into());
        }
        layers.push(compare(name, got, &want, a.tol));
    }
    if layers.is_empty() {
        return Err(format!("{} holds none of the {kind} model's tensors", a.reference.display()).into());
    }
    let mut not_compared: Vec<String> =
        reference.names().iter().filter(|n| *n != "images" && !outputs.iter().any(|(o, _)| o == *n)).cloned().collect();
    not_compared.sort_by_key(|n| order.iter().position(|o| o == n).unwrap_or(usize::MAX));
    let first = layers.iter().find(|l| !l.ok).map(|l| l.name.clone());
    let report = Report {
        model: kind,
        weights: a.weights.display().to_string(),
        reference: a.reference.display().to_string(),
        adapter: gpu.describe().lines().next().unwrap_or("").trim_start_matches("adapter: ").to_string(),
        tol: a.tol,
        ok: first.is_none(),
        first_over_tolerance: first.clone(),
        layers,
        not_compared,
    };
    if a.json {
        let mut v = serde_json::to_value(&report)?;
        // Non-finite errors and values are null in JSON; the counts say why.
        if let Some(ls) = v.get_mut("layers").and_then(|l| l.as_array_mut()) {
            for (lv, l) in ls.iter_mut().zip(&report.layers) {
                for (k, x) in [("max_abs", l.max_abs), ("rel_l2", l.rel_l2), ("got", l.got), ("want", l.want)] {
                    lv[k] = finite(x);
                }
            }
        }
        println!("{}", serde_json::to_string_pretty(&v)?);
    } else {
        print_table(&report);
    }
    match report.layers.iter().find(|l| !l.ok) {
        Some(l) => {
            let n = &l.name;
            if l.non_finite_got + l.non_finite_want > 0 {
                Err(format!(
                    "`{n}` holds non-finite values ({} in the model's output, {} in the reference; first at {:?})",
                    l.non_finite_got, l.non_finite_want, l.worst_index
                )
                .into())
            } else {
                Err(format!("`{n}` is the first layer over the tolerance {:e} (relative L2 {:.3e})", a.tol, l.rel_l2)
                    .into())
            }
        }
        None => Ok(()),
    }
}

fn print_table(r: &Report) {
    println!(
        "{:<14} {:>18} {:>11} {:>20} {:>12} {:>12} {:>11}",
        "layer", "shape", "max abs", "at", "got", "want", "rel L2"
    );
    for l in &r.layers {
        let mark = if r.first_over_tolerance.as_deref() == Some(&l.name) {
            "  <-- first over tolerance"
        } else if !l.ok {
            "  over"
        } else {
            ""
        };
        let nf = if l.non_finite_got + l.non_finite_want > 0 {
            format!("  non-finite: {} got, {} want", l.non_finite_got, l.non_finite_want)
        } else {
            String::new()
        };
        println!(
            "{:<14} {:>18} {:>11.3e} {:>20} {:>12.5e} {:>12.5e} {:>11.3e}{mark}{nf}",
            l.name,
            format!("{:?}", l.shape),
            l.max_abs,
            format!("{:?}", l.worst_index),
            l.got,
            l.want,
            l.rel_l2
        );
    }
    if !r.not_compared.is_empty() {
        println!("not compared (the model does not produce them): {}", r.not_compared.join(", "));
    }
    if r.ok {
        println!("all {} layers within relative L2 {:e}", r.layers.len(), r.tol);
    }
}
