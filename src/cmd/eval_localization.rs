//! `hpps eval-localization`: reproduces the paper's localisation table on synthetic
//! sequences (a trolley moving in front of a static camera with no occlusion,
//! static obstacles, or an occupied trolley in the way), for HPPS and for Xiao's
//! EPnP baseline, and writes the four-panel plots and `localization.json` (the table) into
//! `--out` (default `out/eval-localization`). `--json` prints that summary instead of the text
//! table. The generator lives in `hpps_sim::eval`.
use super::CliResult;
use hpps_sim::eval::progressive::{format_approach, run_approach, BucketErrors, APPROACH_MMAF, BUCKETS};
use hpps_sim::eval::{format_report, prepare_out_dir, run_all, stats, write_plots, ConditionResult, EvalConfig};
use std::path::PathBuf;
use std::time::Instant;

/// `hpps eval-localization` options.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// Folder for the PNG plots and localization.json (created; an existing non-empty one
    /// needs --force).
    #[arg(long, default_value = "out/eval-localization")]
    pub out: PathBuf,
    /// Replace plots in an existing output folder.
    #[arg(long)]
    pub force: bool,
    /// Skip the plots and localization.json, print the table only.
    #[arg(long)]
    pub no_plots: bool,
    /// Print the table as one JSON document on stdout instead of text.
    #[arg(long)]
    pub json: bool,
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

/// JSON `null` for a non-finite number (a method without any pose on a sequence).
fn num(v: f64) -> serde_json::Value {
    serde_json::Number::from_f64(v).map_or(serde_json::Value::Null, serde_json::Value::Number)
}

/// The localisation table, one row per condition and method: mean and standard deviation of
/// the |x|, |y| (m) and |theta| (rad) errors over the frames with a pose (`null` when the
/// method gave none). `eval-pipeline` writes the same rows.
pub fn table_json(results: &[ConditionResult]) -> Vec<serde_json::Value> {
    results
        .iter()
        .flat_map(|r| {
            r.methods.iter().map(move |m| {
                let s = stats(&r.sequence, m);
                let errs = |v: [f64; 3]| match s.with_pose {
                    0 => serde_json::json!({"x_m": null, "y_m": null, "theta_rad": null}),
                    _ => serde_json::json!({"x_m": num(v[0]), "y_m": num(v[1]), "theta_rad": num(v[2])}),
                };
                serde_json::json!({"condition": r.sequence.condition.slug(), "method": m.name,
                    "mean_abs_err": errs(s.mean), "std_abs_err": errs(s.std),
                    "with_pose": s.with_pose, "frames": s.frames})
            })
        })
        .collect()
}

fn approach_json(rows: &[BucketErrors]) -> Vec<serde_json::Value> {
    rows.iter()
        .map(|r| {
            let buckets: Vec<serde_json::Value> = BUCKETS
                .iter()
                .zip(&r.buckets)
                .map(|((lo, hi), (p, t, k))| {
                    serde_json::json!({"range_m": [lo, hi], "position_err_m": num(*p), "theta_err_rad": num(*t), "frames": k})
                })
                .collect();
            serde_json::json!({"method": r.name, "buckets": buckets})
        })
        .collect()
}

/// Runs `hpps eval-localization`.
pub fn run(args: Args) -> CliResult {
    if args.frames == 0 || args.frames > 1_000_000 {
        return Err(format!("--frames must be in 1..=1000000, got {}", args.frames).into());
    }
    if !(args.pixel_sigma >= 0.0 && args.pixel_sigma.is_finite()) {
        return Err(format!("--pixel-sigma must be >= 0, got {}", args.pixel_sigma).into());
    }
    let json_path = args.out.join("localization.json");
    if !args.no_plots {
        prepare_out_dir(&args.out, args.force)?;
        hpps::output::check_new(&json_path, args.force)?;
    }
    let start = Instant::now();
    let mut cfg = EvalConfig::default();
    cfg.sequence.frames = args.frames;
    cfg.sequence.seed = args.seed;
    cfg.sequence.noise.pixel_sigma = args.pixel_sigma;
    let results = run_all(&cfg);
    let approach = run_approach(&cfg.sequence, &cfg.geometry, APPROACH_MMAF);
    let doc = serde_json::json!({
        "seed": args.seed, "frames_per_condition": args.frames, "pixel_sigma": args.pixel_sigma,
        "localization": table_json(&results), "approach": approach_json(&approach),
    });
    // With --json, stdout carries the document alone; what was written goes to stderr.
    let say = |line: String| if args.json { eprintln!("{line}") } else { println!("{line}") };
    if args.json {
        println!("{doc}");
    } else {
        print!("{}", format_report(&results, &cfg));
        println!();
        print!("{}", format_approach(&approach, APPROACH_MMAF));
    }
    if !args.no_plots {
        for p in write_plots(&results, &args.out, args.force)? {
            say(format!("wrote {}", p.display()));
        }
        hpps::output::write_bytes(&json_path, (serde_json::to_string_pretty(&doc)? + "\n").as_bytes(), args.force)?;
        say(format!("wrote {}", json_path.display()));
    }
    say(format!("done in {:.2} s", start.elapsed().as_secs_f64()));
    Ok(())
}
