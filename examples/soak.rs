//! Soak: many frames through the `hpps track` pipeline (perception on the GPU, then the
//! world-frame tracker), a rendered approach sequence played in a loop. Every `--sample` frames
//! it prints the process RSS and the runtime's device memory; every frame's perception output
//! is fingerprinted and compared with the first pass over the same picture, so a leak, a
//! growing arena or a nondeterministic kernel shows up. Exit code 1 when the output of an
//! identical frame differs, or when RSS or device memory grew after warm-up by more than
//! `--max-growth-mib`.
//!
//! `nice -n 19 cargo run --release --example soak -- --frames 10000`
use clap::Parser;
use hpps::tracker::Tracker;
use hpps::Pose2;
use hpps_cli::cmd::DeviceArgs;
use hpps_cli::perception::{FrameResult, NetworkArgs};
use hpps_models::nms::NmsConfig;
use hpps_sim::synth::approach::ApproachSequence;
use hpps_sim::synth::scene::SynthConfig;
use std::collections::hash_map::DefaultHasher;
use std::hash::{Hash, Hasher};
use std::time::Instant;

#[derive(Parser)]
struct Args {
    /// Frames to push through the pipeline.
    #[arg(long, default_value_t = 10_000)]
    frames: usize,
    /// Length of the rendered sequence that is looped.
    #[arg(long, default_value_t = 20)]
    sequence: usize,
    /// Scene seed.
    #[arg(long, default_value_t = 7)]
    seed: u64,
    /// Print a memory sample every this many frames.
    #[arg(long, default_value_t = 250)]
    sample: usize,
    /// Frames before the baseline memory sample (pipelines, caches and allocator settle).
    #[arg(long, default_value_t = 500)]
    warmup: usize,
    /// Allowed growth of RSS and device memory after warm-up.
    #[arg(long, default_value_t = 16.0)]
    max_growth_mib: f64,
    #[command(flatten)]
    nets: NetworkArgs,
    #[command(flatten)]
    device: DeviceArgs,
}

/// Resident set size of this process, from /proc (Linux); 0 elsewhere.
fn rss_bytes() -> u64 {
    let status = std::fs::read_to_string("/proc/self/status").unwrap_or_default();
    status
        .lines()
        .find_map(|l| l.strip_prefix("VmRSS:"))
        .and_then(|v| v.trim().trim_end_matches("kB").trim().parse::<u64>().ok())
        .map_or(0, |kib| kib * 1024)
}

/// Bit-exact fingerprint of what perception returned for one frame.
fn fingerprint(fr: &FrameResult) -> u64 {
    let mut h = DefaultHasher::new();
    for d in &fr.detections {
        (d.class, d.x0.to_bits(), d.y0.to_bits(), d.x1.to_bits(), d.y1.to_bits(), d.conf.to_bits()).hash(&mut h);
    }
    for t in &fr.idle {
        for k in &t.keypoints {
            (k.x.to_bits(), k.y.to_bits(), k.conf.to_bits()).hash(&mut h);
        }
        t.orientation.as_ref().map(|o| o.yaw.to_bits()).hash(&mut h);
        t.estimate.as_ref().map(|e| (e.pose.x.to_bits(), e.pose.y.to_bits(), e.pose.theta.to_bits())).hash(&mut h);
    }
    h.finish()
}

fn mib(b: u64) -> f64 {
    b as f64 / (1024.0 * 1024.0)
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let a = Args::parse();
    if a.sequence == 0 || a.frames == 0 || a.sample == 0 {
        return Err("--frames, --sequence and --sample must be at least 1".into());
    }
    let cfg = SynthConfig::default();
    let seq = ApproachSequence::new(&cfg, a.sequence.max(2), a.seed)?;
    let frames: Vec<hpps_runtime::Image> = (0..seq.len())
        .map(|k| {
            let rgba = image::DynamicImage::ImageRgb8(seq.render(&cfg, k).image).to_rgba8();
            hpps_cli::annotate::to_runtime(&rgba)
        })
        .collect::<Result<_, _>>()?;
    let gpu = a.device.open()?;
    let mut perception = a.nets.load(&gpu, cfg.setup, cfg.model.clone(), NmsConfig::default())?;
    // The tracker the pipeline was loaded with (`--min-range` included).
    let params = perception.tracker_params();
    let mut tracker = Tracker::new(params);
    let mut first: Vec<Option<u64>> = vec![None; frames.len()];
    let (mut mismatches, mut located, mut confirmed) = (0usize, 0usize, 0usize);
    let (mut base_rss, mut base_dev) = (0u64, 0u64);
    let (mut max_rss, mut max_dev) = (0u64, 0u64);
    let t0 = Instant::now();
    println!("frame,seconds,rss_mib,device_mib,mismatches");
    for n in 0..a.frames {
        let k = n % frames.len();
        let fr = perception.frame(&frames[k])?;
        let fp = fingerprint(&fr);
        match first[k] {
            None => first[k] = Some(fp),
            Some(f) if f != fp => mismatches += 1,
            Some(_) => {}
        }
        let poses: Vec<Pose2> = fr.idle.iter().filter_map(|t| t.estimate.as_ref().map(|e| e.pose)).collect();
        located += usize::from(!poses.is_empty());
        tracker.update(seq.robot_poses[k], &poses);
        confirmed += usize::from(tracker.target().is_some_and(|t| t.confirmed(&params)));
        let done = n + 1;
        if done % a.sample == 0 || done == a.frames || done == a.warmup {
            let (rss, dev) = (rss_bytes(), gpu.arena_bytes());
            if done == a.warmup {
                (base_rss, base_dev) = (rss, dev);
            }
            if done > a.warmup {
                max_rss = max_rss.max(rss);
                max_dev = max_dev.max(dev);
            }
            println!("{done},{:.0},{:.1},{:.1},{mismatches}", t0.elapsed().as_secs_f64(), mib(rss), mib(dev));
        }
    }
    let secs = t0.elapsed().as_secs_f64();
    let (rss, dev) = (rss_bytes(), gpu.arena_bytes());
    println!(
        "soak: {} frames ({} distinct) in {secs:.0} s, {:.0} ms/frame; target located in {located}, confirmed track in {confirmed}; \
         identical-frame mismatches {mismatches}",
        a.frames,
        frames.len(),
        secs * 1e3 / a.frames as f64
    );
    if a.frames <= a.warmup {
        println!("memory: RSS {:.1} MiB, device {:.1} MiB (no sample after warm-up)", mib(rss), mib(dev));
        return if mismatches == 0 { Ok(()) } else { Err("identical frames gave different outputs".into()) };
    }
    let grow_rss = mib(max_rss) - mib(base_rss);
    let grow_dev = mib(max_dev) - mib(base_dev);
    println!(
        "memory after warm-up ({} frames): RSS {:.1} -> max {:.1} MiB (+{grow_rss:.1}), device {:.1} -> max {:.1} MiB (+{grow_dev:.1})",
        a.warmup,
        mib(base_rss),
        mib(max_rss),
        mib(base_dev),
        mib(max_dev)
    );
    if mismatches > 0 {
        return Err(format!("{mismatches} frames differed from the first pass over the same picture").into());
    }
    if grow_rss > a.max_growth_mib || grow_dev > a.max_growth_mib {
        return Err(format!("memory grew by more than {} MiB after warm-up", a.max_growth_mib).into());
    }
    Ok(())
}
