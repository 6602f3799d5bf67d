//! HRNet-W32 and MEBOW (W32 backbone, 360 bins) forward latency at 256x192, batch 1 and 3,
//! with seeded random weights in the official layout (no checkpoint download): median
//! wall time of `Executable::run` (upload, one submit, readback of the outputs).
//! `cargo bench --bench hrnet` (`HPPS_BENCH_REPS` runs per case, default 5); under
//! `cargo test` (no `--bench` argument) it runs a tiny HRNet once as a smoke test.
//! `HPPS_BENCH_PROFILE=1` also lists the ten slowest ops (GPU timestamps, where supported).
use hpps_cli::models::hrnet::random_weights::{BlockKind, Spec, StageSpec};
use hpps_cli::models::hrnet::{GraphOptions, PoseModel};
use hpps_cli::runtime::{weights, Executable, Gpu, Shape, Weights};
use std::sync::Arc;
use std::time::Instant;

fn tiny() -> Spec {
    let st = |ch: &[usize]| StageSpec {
        modules: 1,
        block: BlockKind::Basic,
        blocks: vec![1; ch.len()],
        channels: ch.to_vec(),
    };
    Spec {
        stem: 8,
        layer1_planes: 4,
        layer1_blocks: 1,
        stages: vec![st(&[4, 8])],
        joints: 2,
        hoe: Some((vec![8], 8)),
    }
}

fn main() {
    let full = std::env::args().any(|a| a == "--bench");
    let gpu = match Gpu::new(None) {
        Ok(g) => Arc::new(g),
        Err(e) => {
            eprintln!("hrnet bench: {e}");
            std::process::exit(if std::env::var_os("CI").is_some() { 1 } else { 0 });
        }
    };
    println!("{}", gpu.describe());
    let reps: usize = std::env::var("HPPS_BENCH_REPS").ok().and_then(|s| s.parse().ok()).unwrap_or(5).max(1);
    let cases: Vec<(&str, Spec, bool)> = if full {
        vec![("HRNet-W32", Spec::w32(17), false), ("MEBOW W32/360", Spec::mebow_w32(17, 360), true)]
    } else {
        vec![("tiny smoke", tiny(), true)]
    };
    let batches: &[usize] = if full { &[1, 3] } else { &[1] };
    let (h, w) = if full { (256, 192) } else { (64, 48) };
    let dir = std::env::temp_dir();
    println!(
        "{:<16} {:>5} {:>10} {:>12} {:>12} {:>9}",
        "model", "batch", "GFLOP", "median ms", "per crop ms", "GFLOP/s"
    );
    for (name, spec, orientation) in cases {
        let path = dir.join(format!("hpps_bench_{}_{}.safetensors", name.replace(['/', ' '], "_"), std::process::id()));
        weights::save(&path, &spec.state_dict(42), None, true).expect("write synthetic weights");
        let wts = Weights::open(&path).expect("open synthetic weights");
        let model = PoseModel::load(&wts, orientation).expect("load synthetic weights");
        let _ = std::fs::remove_file(&path);
        for &n in batches {
            let opt = GraphOptions {
                intermediates: false,
                heatmaps: true,
                orientation,
                decode: false,
            };
            let g = model.build(gpu.conv_variant(), Shape::new(n, 3, h, w), &opt).expect("graph");
            let exe = Executable::compile(&gpu, g).expect("compile");
            let input = vec![0.1f32; n * 3 * h * w];
            let mut times = vec![];
            for _ in 0..if full { reps } else { 1 } {
                let t0 = Instant::now();
                exe.run(&[("images", &input)]).expect("run");
                times.push(t0.elapsed().as_secs_f64());
            }
            if full && std::env::var_os("HPPS_BENCH_PROFILE").is_some() {
                // The slowest ops by GPU timestamps, for the performance work.
                if let Some(mut ops) = exe.profile().expect("profile") {
                    ops.sort_by(|a, b| b.seconds.total_cmp(&a.seconds));
                    for op in ops.iter().take(10) {
                        println!(
                            "    {:<40} {:>9.2} ms {:>7.2} GFLOP/s",
                            op.label,
                            op.seconds * 1e3,
                            op.flops / op.seconds.max(1e-12) / 1e9
                        );
                    }
                }
            }
            times.sort_by(f64::total_cmp);
            let med = times[times.len() / 2];
            println!(
                "{name:<16} {n:>5} {:>10.2} {:>12.1} {:>12.1} {:>9.1}",
                exe.flops / 1e9,
                med * 1e3,
                med * 1e3 / n as f64,
                exe.flops / med / 1e9
            );
        }
    }
}
