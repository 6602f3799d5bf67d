//! YOLOv5n and YOLOv5s at 640x640, batch 1, on the default adapter (or HPPS_ADAPTER), with
//! seeded random weights in the official layout. Prints the median latency of a full
//! forward pass (input upload, every dispatch, `pred` readback) and the GFLOP/s achieved
//! (graph FLOPs, multiply-add = 2, over the median). `HPPS_BENCH_ITERS` sets the timed runs
//! (default 10), `HPPS_BENCH_MODELS` a comma list (default `n,s`); `HPPS_BENCH_PROFILE=1` adds
//! the ten slowest ops from timestamp queries.
use hpps_cli::models::yolov5::{random_weights, Yolov5};
use hpps_cli::models::Network;
use hpps_cli::runtime::{Gpu, Shape, Weights};
use std::sync::Arc;
use std::time::Instant;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    // `cargo bench` passes --bench; under `cargo test` the bench only checks that it still
    // runs: yolov5n at 128x128, once.
    let full = std::env::args().any(|a| a == "--bench");
    let iters: usize =
        if full { std::env::var("HPPS_BENCH_ITERS").ok().and_then(|s| s.parse().ok()).unwrap_or(10).max(1) } else { 1 };
    let models = if full { std::env::var("HPPS_BENCH_MODELS").unwrap_or_else(|_| "n,s".into()) } else { "n".into() };
    let side = if full { 640 } else { 128 };
    let gpu = Arc::new(Gpu::new(None)?);
    println!("{}", gpu.describe());
    println!("conv kernel: {:?}; {iters} timed runs after one warm-up", gpu.conv_variant());
    let dir = std::env::temp_dir().join(format!("hpps-bench-yolov5-{}", std::process::id()));
    std::fs::create_dir_all(&dir)?;
    let result = (|| -> Result<(), Box<dyn std::error::Error>> {
        for v in models.split(',').map(str::trim).filter(|v| !v.is_empty()) {
            let (_, gd, gw) = *synth_variant(v)?;
            let path = dir.join(format!("yolov5{v}.safetensors"));
            random_weights::write(&path, gd, gw, 80, 2026)?;
            let weights = Weights::open(&path)?;
            let mut net = Yolov5::new(&gpu, &weights)?;
            let s = Shape::new(1, 3, side, side);
            let t = Instant::now();
            let exe = net.executable(s)?;
            let compile = t.elapsed().as_secs_f64();
            let input: Vec<f32> = (0..s.numel()).map(|i| ((i * 7919) % 256) as f32 / 255.0).collect();
            exe.run(&[("images", &input)])?;
            let mut times = vec![];
            for _ in 0..iters {
                let t = Instant::now();
                let out = exe.run(&[("images", &input)])?;
                times.push(t.elapsed().as_secs_f64());
                std::hint::black_box(out);
            }
            times.sort_by(f64::total_cmp);
            let median = times[times.len() / 2];
            println!(
                "yolov5{v} {side}x{side} b1: median {:.1} ms (min {:.1}, max {:.1}), {:.2} GFLOP / pass, {:.1} GFLOP/s; {} ops, activations {:.1} MiB, weights {:.1} MiB, compile {:.2} s",
                median * 1e3,
                times[0] * 1e3,
                times[times.len() - 1] * 1e3,
                exe.flops / 1e9,
                exe.flops / median / 1e9,
                exe.num_ops(),
                exe.activation_bytes as f64 / (1 << 20) as f64,
                exe.const_bytes as f64 / (1 << 20) as f64,
                compile
            );
            if std::env::var_os("HPPS_BENCH_PROFILE").is_some() {
                print_profile(exe)?;
            }
            println!("  {}", net.describe());
        }
        Ok(())
    })();
    let _ = std::fs::remove_dir_all(&dir);
    result
}

fn synth_variant(v: &str) -> Result<&'static (&'static str, f64, f64), String> {
    hpps_cli::models::yolov5::arch::VARIANTS
        .iter()
        .find(|x| x.0 == v)
        .ok_or_else(|| format!("HPPS_BENCH_MODELS: unknown variant `{v}` (n, s, m, l, x)"))
}

/// The ten slowest ops of one profiled pass, with their share and GFLOP/s.
fn print_profile(exe: &hpps_cli::runtime::Executable) -> Result<(), Box<dyn std::error::Error>> {
    let Some(mut ops) = exe.profile()? else {
        println!("  (no timestamp queries on this adapter)");
        return Ok(());
    };
    let total: f64 = ops.iter().map(|o| o.seconds).sum();
    ops.sort_by(|a, b| b.seconds.total_cmp(&a.seconds));
    println!("  GPU time of all ops {:.1} ms; slowest:", total * 1e3);
    for o in ops.iter().take(10) {
        println!(
            "    {:<22} {:8.2} ms {:5.1} % {:7.1} GFLOP/s",
            o.label,
            o.seconds * 1e3,
            100.0 * o.seconds / total.max(1e-12),
            o.flops / o.seconds.max(1e-12) / 1e9
        );
    }
    Ok(())
}
