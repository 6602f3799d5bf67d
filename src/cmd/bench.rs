//! `hpps bench`: the portability report. Latency (first frame, min, median, mean, p90, max),
//! GFLOP/s per layer from timestamp queries, and device memory, for the HPPS networks on the
//! chosen adapter. Weights are seeded random tensors in the official layout (speed does not
//! depend on their values), or a real file with `--weights`, in which case the report names
//! the network the file holds. `--model a,b,c` sweeps several models in one call. `--json`
//! prints the report that users post for their device, with the hpps version and commit.
use super::{CliResult, DeviceArgs};
use hpps_models::hrnet::{random_weights::Spec, GraphOptions, PoseModel};
use hpps_models::yolov5::{random_weights, Yolov5};
use hpps_runtime::{weights, Executable, Gpu, Shape, Weights};
use serde_json::json;
use std::path::PathBuf;
use std::sync::Arc;
use std::time::Instant;

/// `hpps bench` options.
#[derive(clap::Args)]
pub struct Args {
    /// yolov5n, yolov5s, hrnet-w32, mebow or hpps-frame (yolov5s + 3 crops through HRNet-W32 and
    /// MEBOW); several, comma-separated, sweep them in one call (one report each).
    #[arg(long, default_value = "yolov5n", value_delimiter = ',')]
    pub model: Vec<String>,
    /// Input size WxH (width x height) as in every hpps command, or N for a square input.
    /// Default 640 for YOLOv5, 192x256 for HRNet/MEBOW.
    #[arg(long)]
    pub size: Option<String>,
    /// Batch (crops for hrnet-w32 and mebow; default 1).
    #[arg(long, default_value_t = 1)]
    pub batch: usize,
    /// Timed runs after the first frame.
    #[arg(long, default_value_t = 10)]
    pub runs: usize,
    /// Print GFLOP/s of every layer (timestamp queries).
    #[arg(long)]
    pub per_layer: bool,
    /// Print the report as JSON.
    #[arg(long)]
    pub json: bool,
    /// Use this weights file instead of seeded random weights (yolov5*, hrnet-w32, mebow).
    #[arg(long)]
    pub weights: Option<PathBuf>,
    /// The adapter, precision and autotune options.
    #[command(flatten)]
    pub device: DeviceArgs,
}

/// `--size` as (height, width), read as `N` or `WxH` by the shared [`super::parse_wxh`].
fn parse_size(s: &Option<String>, default: (usize, usize)) -> Result<(usize, usize), String> {
    let Some(s) = s else { return Ok(default) };
    let (w, h) = super::parse_wxh("--size", s)?;
    Ok((h, w))
}

/// One network compiled for the benchmark, with what it took to get there.
struct Loaded {
    label: String,
    exe: Executable,
    input: Vec<f32>,
    load_s: f64,
}

fn temp_weights(
    name: &str,
    tensors: &[(String, hpps_runtime::HostTensor)],
) -> Result<PathBuf, Box<dyn std::error::Error>> {
    let path = std::env::temp_dir().join(format!("hpps-bench-{name}-{}.safetensors", std::process::id()));
    weights::save(&path, tensors, None, true)?;
    Ok(path)
}

fn yolo(
    gpu: &Arc<Gpu>,
    name: &str,
    size: (usize, usize),
    batch: usize,
    file: &Option<PathBuf>,
) -> Result<Loaded, Box<dyn std::error::Error>> {
    let t = Instant::now();
    let (path, temp) = match file {
        Some(p) => (p.clone(), false),
        None => {
            let (gd, gw) = if name == "yolov5s" { (0.33, 0.50) } else { (0.33, 0.25) };
            (temp_weights(name, &random_weights::state_dict(gd, gw, 80, 2026))?, true)
        }
    };
    let w = Weights::open(&path)?;
    let net = Yolov5::new(gpu, &w)?;
    if temp {
        let _ = std::fs::remove_file(&path);
    }
    // Name what the file holds, not what --model said.
    let variant = match net.model().variant() {
        Some(v) => format!("yolov5{v}"),
        None => "yolov5-custom".to_string(),
    };
    if file.is_some() && !variant.starts_with(name) {
        eprintln!("note: --model {name}, but {} holds a {variant}; reporting {variant}", path.display());
    }
    let s = Shape::new(batch, 3, size.0, size.1);
    let mut graph = hpps_models::yolov5::graph::build(net.model(), gpu.conv_variant(), s, false)?;
    gpu.tune(&mut graph)?;
    let exe = Executable::compile(gpu, graph)?;
    let input = (0..s.numel()).map(|i| ((i * 7919) % 256) as f32 / 255.0).collect();
    Ok(Loaded {
        label: format!("{variant} {}x{} b{batch}", size.1, size.0),
        exe,
        input,
        load_s: t.elapsed().as_secs_f64(),
    })
}

fn pose(
    gpu: &Arc<Gpu>,
    orientation: bool,
    size: (usize, usize),
    batch: usize,
    file: &Option<PathBuf>,
) -> Result<Loaded, Box<dyn std::error::Error>> {
    let t = Instant::now();
    let name = if orientation { "mebow" } else { "hrnet-w32" };
    let (path, temp) = match file {
        Some(p) => (p.clone(), false),
        None => {
            let spec = if orientation { Spec::mebow_w32(17, 360) } else { Spec::w32(17) };
            (temp_weights(name, &spec.state_dict(42))?, true)
        }
    };
    let w = Weights::open(&path)?;
    if file.is_some() && !orientation && w.contains("hoe_fc.weight") {
        eprintln!(
            "note: {} holds a MEBOW-style network; --model hrnet-w32 times its keypoint part only",
            path.display()
        );
    }
    let model = PoseModel::load(&w, orientation)?;
    // With a file, name its width (the branch-0 channels: W32, W48, ...), not the --model default.
    let name = match (file, w.shape("stage2.0.branches.0.0.conv1.weight")) {
        (Some(_), Ok(s)) => format!("{}-w{}", if orientation { "mebow" } else { "hrnet" }, s[0]),
        _ => name.to_string(),
    };
    if temp {
        let _ = std::fs::remove_file(&path);
    }
    let s = Shape::new(batch, 3, size.0, size.1);
    let opt = GraphOptions {
        intermediates: false,
        heatmaps: !orientation,
        orientation,
        decode: false,
    };
    let mut graph = model.build(gpu.conv_variant(), s, &opt)?;
    gpu.tune(&mut graph)?;
    let exe = Executable::compile(gpu, graph)?;
    let input = vec![0.1f32; s.numel()];
    Ok(Loaded {
        label: format!("{name} {}x{} b{batch}", size.1, size.0),
        exe,
        input,
        load_s: t.elapsed().as_secs_f64(),
    })
}

fn percentile(sorted: &[f64], p: f64) -> f64 {
    sorted[((sorted.len() - 1) as f64 * p).round() as usize]
}

/// The hpps version, and the git commit of the source tree the binary was built in when it is
/// still a git checkout (`HPPS_COMMIT` at build time overrides).
fn version() -> (String, Option<String>) {
    let commit = option_env!("HPPS_COMMIT").map(String::from).or_else(|| {
        let out = std::process::Command::new("git")
            .args(["-C", env!("CARGO_MANIFEST_DIR"), "rev-parse", "--short=12", "HEAD"])
            .output()
            .ok()?;
        out.status.success().then(|| String::from_utf8_lossy(&out.stdout).trim().to_string())
    });
    (env!("CARGO_PKG_VERSION").to_string(), commit)
}

fn load(gpu: &Arc<Gpu>, a: &Args, model: &str) -> Result<Vec<Loaded>, Box<dyn std::error::Error>> {
    Ok(match model {
        "yolov5n" | "yolov5s" => vec![yolo(gpu, model, parse_size(&a.size, (640, 640))?, a.batch, &a.weights)?],
        "hrnet-w32" => vec![pose(gpu, false, parse_size(&a.size, (256, 192))?, a.batch, &a.weights)?],
        "mebow" => vec![pose(gpu, true, parse_size(&a.size, (256, 192))?, a.batch, &a.weights)?],
        "hpps-frame" => {
            if a.weights.is_some() {
                return Err("--weights does not apply to hpps-frame (three networks)".into());
            }
            vec![
                yolo(gpu, "yolov5s", parse_size(&a.size, (640, 640))?, 1, &None)?,
                pose(gpu, false, (256, 192), 3, &None)?,
                pose(gpu, true, (256, 192), 3, &None)?,
            ]
        }
        m => return Err(format!("--model: unknown `{m}`; expected {}", MODELS.join(", ")).into()),
    })
}

const MODELS: &[&str] = &["yolov5n", "yolov5s", "hrnet-w32", "mebow", "hpps-frame"];

/// Runs `hpps bench`.
pub fn run(a: Args) -> CliResult {
    if a.batch == 0 || a.runs == 0 {
        return Err("--batch and --runs must be at least 1".into());
    }
    if let Some(m) = a.model.iter().find(|m| !MODELS.contains(&m.as_str())) {
        return Err(format!("--model: unknown `{m}`; expected {}", MODELS.join(", ")).into());
    }
    if a.model.len() > 1 && a.weights.is_some() {
        return Err("--weights names one network; sweep several models with seeded weights only".into());
    }
    parse_size(&a.size, (1, 1))?;
    let gpu = a.device.open()?;
    let mut reports = vec![];
    for model in &a.model {
        let nets = load(&gpu, &a, model)?;
        reports.push(bench_one(&gpu, &a, model, &nets)?);
    }
    if a.json {
        let doc = if reports.len() == 1 { reports.remove(0) } else { serde_json::Value::Array(reports) };
        println!("{}", serde_json::to_string_pretty(&doc)?);
    }
    Ok(())
}

/// Times one model's networks; prints the text report (unless `--json`) and returns the JSON one.
fn bench_one(
    gpu: &Arc<Gpu>,
    a: &Args,
    model: &str,
    nets: &[Loaded],
) -> Result<serde_json::Value, Box<dyn std::error::Error>> {
    let frame = |nets: &[Loaded]| -> Result<f64, Box<dyn std::error::Error>> {
        let t = Instant::now();
        for n in nets {
            std::hint::black_box(n.exe.run(&[("images", &n.input)])?);
        }
        Ok(t.elapsed().as_secs_f64())
    };
    let first = frame(nets)?;
    let mut times = (0..a.runs).map(|_| frame(nets)).collect::<Result<Vec<f64>, _>>()?;
    times.sort_by(f64::total_cmp);
    let (median, p90) = (percentile(&times, 0.5), percentile(&times, 0.9));
    let (min, max) = (times[0], times[times.len() - 1]);
    let mean = times.iter().sum::<f64>() / times.len() as f64;
    let flops: f64 = nets.iter().map(|n| n.exe.flops).sum();
    let weights_b: u64 = nets.iter().map(|n| n.exe.const_bytes).sum();
    // The networks share the device's activation arena; inputs have buffers of their own.
    let act_b: u64 = gpu.arena_bytes() + nets.iter().map(|n| n.exe.input_bytes).sum::<u64>();
    let live_b: u64 = nets.iter().map(|n| n.exe.peak_live_bytes).max().unwrap_or(0);
    let load_s: f64 = nets.iter().map(|n| n.load_s).sum();
    let mut layers = vec![];
    if a.per_layer {
        for n in nets {
            if let Some(t) = n.exe.profile()? {
                layers.extend(t.into_iter().map(|o| (n.label.clone(), o)));
            }
        }
    }
    let s = &gpu.summary;
    let (version, commit) = version();
    if a.json {
        return Ok(json!({
            "hpps": {"version": version, "commit": commit},
            "device": {"name": s.name, "type": s.device_type, "backend": s.backend, "driver": s.driver,
                       "driver_info": s.driver_info, "features": s.features, "conv_kernel": format!("{:?}", gpu.conv_variant()),
                       "precision": gpu.precision().name(),
                       "autotune": gpu.autotune_stats().map(|t| json!({"cache": t.path, "measured": t.measured, "reused": t.reused}))},
            "model": model, "networks": nets.iter().map(|n| n.label.clone()).collect::<Vec<_>>(),
            "gflop_per_frame": flops / 1e9,
            "load_s": load_s, "first_frame_s": first, "min_s": min, "median_s": median, "mean_s": mean,
            "p90_s": p90, "max_s": max, "runs": a.runs,
            "gflops": flops / median / 1e9,
            "memory": {"weights_bytes": weights_b, "activation_bytes": act_b, "peak_live_activation_bytes": live_b},
            "layers": layers.iter().map(|(net, o)| json!({"network": net, "layer": o.label, "ms": o.seconds * 1e3,
                "gflops": if o.seconds > 0.0 { o.flops / o.seconds / 1e9 } else { 0.0 }})).collect::<Vec<_>>(),
        }));
    }
    println!("hpps {version}{}", commit.as_ref().map(|c| format!(" ({c})")).unwrap_or_default());
    println!(
        "device: {} ({}, {}), conv kernel {:?}, precision {}",
        s.name,
        s.device_type,
        s.driver_info,
        gpu.conv_variant(),
        gpu.precision().name()
    );
    for n in nets {
        println!(
            "network: {} — {:.2} GFLOP, {} dispatches, loaded and warmed in {:.2} s",
            n.label,
            n.exe.flops / 1e9,
            n.exe.num_ops(),
            n.load_s
        );
    }
    println!(
        "frame: first {:.1} ms ({:.2}x median); over {} runs min {:.1}, median {:.1}, mean {:.1}, p90 {:.1}, max {:.1} ms; {:.1} GFLOP/s",
        first * 1e3,
        first / median,
        a.runs,
        min * 1e3,
        median * 1e3,
        mean * 1e3,
        p90 * 1e3,
        max * 1e3,
        flops / median / 1e9
    );
    if let Some(t) = gpu.autotune_stats() {
        let from = t.path.map(|p| p.display().to_string()).unwrap_or_else(|| "memory".into());
        println!("autotune: {} layer shapes measured, {} layers chosen from {from}", t.measured, t.reused);
        if let Some(p) = t.problem {
            println!("autotune: {p}");
        }
    }
    let mib = |b: u64| b as f64 / (1u64 << 20) as f64;
    println!(
        "memory: weights {:.1} MiB, activations {:.1} MiB ({:.2}x the largest live set of {:.1} MiB)",
        mib(weights_b),
        mib(act_b),
        act_b as f64 / live_b.max(1) as f64,
        mib(live_b)
    );
    if a.per_layer {
        if layers.is_empty() {
            println!("per-layer timing: this adapter has no timestamp queries");
        }
        println!("{:<24} {:<28} {:>10} {:>10}", "network", "layer", "ms", "GFLOP/s");
        for (net, o) in &layers {
            let g = if o.seconds > 0.0 { o.flops / o.seconds / 1e9 } else { 0.0 };
            println!("{net:<24} {:<28} {:>10.3} {g:>10.2}", o.label, o.seconds * 1e3);
        }
    }
    Ok(serde_json::Value::Null)
}
