//! `hpps eval-localization`: reproduces the paper's localisation table on synthetic
//! sequences (a trolley moving in front of a static camera with no occlusion,
//! static obstacles, or an occupied trolley in the way), for HPPS and for Xiao's
//! EPnP baseline, and writes the four-panel plots. The generator lives in
//! `hpps_sim::eval`.
use super::CliResult;
use hpps_sim::eval::progressive::{format_approach, run_approach, APPROACH_MMAF};
use hpps_sim::eval::{format_report, prepare_out_dir, run_all, write_plots, EvalConfig};
use std::path::PathBuf;
use std::time::Instant;

/// `hpps eval-localization` options.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// Folder for the PNG plots (created; an existing non-empty one needs --force).
    #[arg(long, default_value = "eval-localization")]
    pub out: PathBuf,
    /// Replace plots in an existing output folder.
    #[arg(long)]
    pub force: bool,
    /// Skip the plots, print the table only.
    #[arg(long)]
    pub no_plots: bool,
    /// Frames per condition (10 Hz).
    #[arg(long, default_value_t = 300)]
    pub frames: usize,
    /// Random seed of the sequences.
    #[arg(long, default_value_t = 2024)]
    pub seed: u64,
    /// Keypoint pixel noise, 1 sigma (px).
    #[arg(long, default_value_t = 1.5)]
    pub pixel_sigma: f64,
}

/// Runs `hpps eval-localization`.
pub fn run(args: Args) -> CliResult {
    if args.frames == 0 || args.frames > 1_000_000 {
        return Err(format!("--frames must be in 1..=1000000, got {}", args.frames).into());
    }
    if !(args.pixel_sigma >= 0.0 && args.pixel_sigma.is_finite()) {
        return Err(format!("--pixel-sigma must be >= 0, got {}", args.pixel_sigma).into());
    }
    if !args.no_plots {
        prepare_out_dir(&args.out, args.force)?;
    }
    let start = Instant::now();
    let mut cfg = EvalConfig::default();
    cfg.sequence.frames = args.frames;
    cfg.sequence.seed = args.seed;
    cfg.sequence.noise.pixel_sigma = args.pixel_sigma;
    let results = run_all(&cfg);
    print!("{}", format_report(&results, &cfg));
    println!();
    let approach = run_approach(&cfg.sequence, &cfg.geometry, APPROACH_MMAF);
    print!("{}", format_approach(&approach, APPROACH_MMAF));
    if !args.no_plots {
        for p in write_plots(&results, &args.out, args.force)? {
            println!("wrote {}", p.display());
        }
    }
    println!("done in {:.2} s", start.elapsed().as_secs_f64());
    Ok(())
}
