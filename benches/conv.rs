//! Convolution kernel micro-benchmark: GFLOP/s per variant on layer shapes taken from
//! YOLOv5 and HRNet, timed with timestamp queries (median of several runs).
//! `cargo bench --bench conv`; under `cargo test` (no `--bench` argument) it runs one
//! small shape once, as a smoke test that the bench still builds and runs.
use hpps_cli::runtime::{Act, Conv2d, ConvVariant, Executable, Gpu, Graph, HostTensor, Shape};
use std::sync::Arc;

fn lcg(seed: &mut u64) -> f32 {
    *seed = seed.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
    ((*seed >> 40) as f32 / (1u64 << 24) as f32) - 0.5
}

fn main() {
    let full = std::env::args().any(|a| a == "--bench");
    let gpu = match Gpu::new(None) {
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
            ("hrnet 3x3 32->32 64x48", 32, 64, 48, 32, 3, 1),
            ("hrnet 3x3 256->256 8x6", 256, 8, 6, 256, 3, 1),
        ]
    } else {
        &[("smoke 3x3 8->8 16x16", 8, 16, 16, 8, 3, 1)]
    };
    let mut variants = vec![ConvVariant::Direct, ConvVariant::Tiled];
    if gpu.subgroup8 {
        variants.push(ConvVariant::Subgroup);
    }
    let reps = if full { 7 } else { 1 };
    let mut seed = 1u64;
    println!("{:<40} {:>10} {:>12} {:>10}", "shape", "variant", "median ms", "GFLOP/s");
    for &(label, cin, h, w, cout, k, s) in shapes {
        let wt = HostTensor::new(vec![cout, cin, k, k], (0..cout * cin * k * k).map(|_| lcg(&mut seed) * 0.1).collect());
        let conv = Conv2d::new(wt, None, s, if k == 6 { 2 } else { k / 2 }, Act::Silu).expect("valid conv");
        for &v in &variants {
            let mut g = Graph::new(v);
            let x = g.input("x", Shape::new(1, cin, h, w));
            let y = g.conv(label, x, &conv, None, None).expect("graph");
            g.output("y", y);
            let exe = Executable::compile(&gpu, g).expect("compile");
            let mut times = vec![];
            for _ in 0..reps {
                match exe.profile().expect("profile") {
                    Some(t) => times.push(t[0].seconds),
                    None => {
                        let t0 = std::time::Instant::now();
                        exe.run(&[]).expect("run");
                        times.push(t0.elapsed().as_secs_f64());
                    }
                }
            }
            times.sort_by(|a, b| a.total_cmp(b));
            let med = times[times.len() / 2];
            println!("{label:<40} {:>10} {:>12.2} {:>10.1}", format!("{v:?}"), med * 1e3, exe.flops / med / 1e9);
        }
    }
}
