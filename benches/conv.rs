//! Convolution kernel micro-benchmark: GFLOP/s per variant on layer shapes taken from
//! YOLOv5 and HRNet, timed with timestamp queries (median of several runs).
//! Winograd rows (3x3 stride 1 only) count the direct convolution's FLOPs, so GFLOP/s
//! compare. `cargo bench --bench conv`; under `cargo test` (no `--bench` argument) it runs one
//! small shape once, as a smoke test that the bench still builds and runs. The device options
//! come from the `hpps` CLI's environment variables (`HPPS_ADAPTER`, `HPPS_PRECISION`, ...).
use hpps_cli::runtime::{Act, Conv2d, ConvAlgo, Executable, Gpu, Graph, HostTensor, Shape};
use std::sync::Arc;

fn lcg(seed: &mut u64) -> f32 {
    *seed = seed.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
    ((*seed >> 40) as f32 / (1u64 << 24) as f32) - 0.5
}

fn main() {
    let full = std::env::args().any(|a| a == "--bench");
    // Any other argument keeps only the shapes whose label contains it.
    let filter: Vec<String> = std::env::args().skip(1).filter(|a| !a.starts_with("--")).collect();
    let gpu = match Gpu::new(hpps_cli::cmd::DeviceArgs::from_env().unwrap_or_else(|e| e.exit()).options()) {
        Ok(g) => Arc::new(g),
        Err(e) => {
            eprintln!("conv bench: {e}");
            std::process::exit(if std::env::var_os("CI").is_some() { 1 } else { 0 });
        }
    };
    println!("{}", gpu.describe());
    // (label, cin, h, w, cout, k, stride)
    let shapes: &[(&str, usize, usize, usize, usize, usize, usize)] = if full {
        &[
            ("yolov5s P3 3x3 64->64 80x80", 64, 80, 80, 64, 3, 1),
            ("yolov5s C3 1x1 128->64 80x80", 128, 80, 80, 64, 1, 1),
            ("yolov5s down 3x3 s2 128->256 80x80", 128, 80, 80, 256, 3, 2),
            ("yolov5n stem 6x6 s2 3->16 640x640", 3, 640, 640, 16, 6, 2),
            ("yolov5s P4 3x3 128->128 40x40", 128, 40, 40, 128, 3, 1),
            ("3x3 64->64 64x48", 64, 64, 48, 64, 3, 1),
            ("hrnet 3x3 32->32 64x48", 32, 64, 48, 32, 3, 1),
            ("hrnet 3x3 64->64 32x24", 64, 32, 24, 64, 3, 1),
            ("hrnet 3x3 128->128 16x12", 128, 16, 12, 128, 3, 1),
            ("hrnet 3x3 256->256 8x6", 256, 8, 6, 256, 3, 1),
            ("yolov5n 3x3 32->32 80x80", 32, 80, 80, 32, 3, 1),
            ("yolov5n 3x3 16->16 160x160", 16, 160, 160, 16, 3, 1),
        ]
    } else {
        &[("smoke 3x3 8->8 16x16", 8, 16, 16, 8, 3, 1)]
    };
    // (row name, algorithm): Winograd rows only where it is legal (3x3 s1).
    let mut variants =
        vec![("Direct", ConvAlgo::Direct), ("WinoDirect", ConvAlgo::Winograd), ("Tiled", ConvAlgo::Tiled)];
    if gpu.subgroup8 {
        variants.push(("Subgroup", ConvAlgo::Subgroup));
        variants.push(("WinoSubgroup", ConvAlgo::WinogradSubgroup));
    }
    let reps = if full { 7 } else { 1 };
    let mut seed = 1u64;
    println!("{:<40} {:>12} {:>12} {:>10}  per dispatch ms", "shape", "variant", "median ms", "GFLOP/s");
    for &(label, cin, h, w, cout, k, s) in shapes {
        if !filter.is_empty() && !filter.iter().any(|f| label.contains(f.as_str())) {
            continue;
        }
        let wt =
            HostTensor::new(vec![cout, cin, k, k], (0..cout * cin * k * k).map(|_| lcg(&mut seed) * 0.1).collect());
        let conv = Conv2d::new(wt, None, s, if k == 6 { 2 } else { k / 2 }, Act::Silu).expect("valid conv");
        let mut exes = vec![];
        for &(name, algo) in &variants {
            let mut g = Graph::new(gpu.conv_variant());
            let x = g.input("x", Shape::new(1, cin, h, w));
            let y = g.conv(label, x, &conv, None, None).expect("graph");
            g.output("y", y);
            if g.set_conv_algo(0, algo).is_err() {
                continue; // not legal for this layer (Winograd on a non-3x3 stride-1 layer)
            }
            exes.push((name, Executable::compile(&gpu, g).expect("compile"), vec![]));
        }
        // Variants alternate within each repetition, so host noise hits them alike.
        for _ in 0..reps {
            for (_, exe, times) in exes.iter_mut() {
                match exe.profile().expect("profile") {
                    Some(t) => times.push(t.iter().map(|o| o.seconds).collect::<Vec<f64>>()),
                    None => {
                        let t0 = std::time::Instant::now();
                        exe.run(&[]).expect("run");
                        times.push(vec![t0.elapsed().as_secs_f64()]);
                    }
                }
            }
        }
        let median = |mut v: Vec<f64>| {
            v.sort_by(|a, b| a.total_cmp(b));
            v[v.len() / 2]
        };
        for (name, exe, times) in &exes {
            let med = median(times.iter().map(|t| t.iter().sum()).collect());
            // Per-dispatch medians of multi-dispatch rows (Winograd: input / GEMM / output).
            let parts: Vec<String> = (0..times[0].len())
                .map(|i| format!("{:.2}", median(times.iter().map(|t| t[i]).collect()) * 1e3))
                .collect();
            let parts = if parts.len() > 1 { parts.join(" / ") } else { String::new() };
            println!("{label:<40} {name:>12} {:>12.2} {:>10.1}  {parts}", med * 1e3, exe.flops / med / 1e9);
        }
    }
}
