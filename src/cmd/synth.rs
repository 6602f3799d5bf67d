//! `hpps synth`: renders a labelled synthetic airport dataset (YOLO + COCO keypoints),
//! or with `--approach F` an F-frame sequence of the robot approaching an idle
//! trolley, for the demo and for tracking tests. See `hpps_sim::synth` for the formats.
use super::CliResult;
use hpps::{CameraSetup, TrolleyModel};
use hpps_sim::synth::approach::write_sequence;
use hpps_sim::synth::dataset::write_dataset;
use hpps_sim::synth::progress::Progress;
use hpps_sim::synth::SynthConfig;
use std::path::PathBuf;

/// `hpps synth` options.
#[derive(clap::Args)]
pub struct Args {
    /// Number of random images to render (dataset mode).
    #[arg(long)]
    pub count: Option<usize>,
    /// Render one approach sequence of this many frames instead of a dataset.
    #[arg(long, value_name = "FRAMES")]
    pub approach: Option<usize>,
    /// Output directory; must be absent or empty unless --force.
    #[arg(long)]
    pub out: PathBuf,
    /// Seed: the same seed gives the same images and labels.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Camera TOML (`[camera]` intrinsics and `[mount]`); default: the example rig.
    #[arg(long)]
    pub camera: Option<PathBuf>,
    /// Trolley model TOML; default: the built-in 6-keypoint model.
    #[arg(long)]
    pub trolley: Option<PathBuf>,
    /// Per-pixel sensor noise (standard deviation, 0 to 0.2).
    #[arg(long, default_value_t = 0.015)]
    pub noise: f32,
    /// Vary the camera mount per image, 0 to 1 (height ±30 %, pitch ±0.1 rad, roll
    /// ±0.03 rad at 1); dataset mode only.
    #[arg(long, default_value_t = 0.0)]
    pub mount_jitter: f64,
    /// Share of trolleys placed at docking range (0.85–2.5 m, overflowing the image),
    /// 0 to 1: training data for the robot's last metres; dataset mode only.
    #[arg(long, default_value_t = 0.0)]
    pub close: f64,
    /// Anti-aliasing: colour samples per pixel along each axis, 1 to 4 (2 costs ~5×).
    #[arg(long, default_value_t = 1)]
    pub supersample: u32,
    /// Write into a non-empty --out, overwriting files of the same names.
    #[arg(long)]
    pub force: bool,
    /// No progress bar (there is none when stderr is not a terminal).
    #[arg(long)]
    pub quiet: bool,
}

/// Runs `hpps synth`.
pub fn run(args: Args) -> CliResult {
    let mut cfg = SynthConfig::default();
    if let Some(p) = &args.camera {
        cfg.setup = CameraSetup::load(p)?;
    }
    if let Some(p) = &args.trolley {
        cfg.model = TrolleyModel::load(p)?;
    }
    if !(0.0..=0.2).contains(&args.noise) {
        return Err(format!("--noise must be between 0 and 0.2, got {}", args.noise).into());
    }
    cfg.noise = args.noise;
    if !(0.0..=1.0).contains(&args.mount_jitter) {
        return Err(format!("--mount-jitter must be between 0 and 1, got {}", args.mount_jitter).into());
    }
    if args.mount_jitter > 0.0 && args.approach.is_some() {
        return Err("--mount-jitter applies to datasets; an approach sequence keeps one camera".into());
    }
    cfg.mount_jitter = args.mount_jitter;
    if !(0.0..=1.0).contains(&args.close) {
        return Err(format!("--close must be between 0 and 1, got {}", args.close).into());
    }
    if args.close > 0.0 && args.approach.is_some() {
        return Err("--close applies to datasets; an approach sequence drives its own path".into());
    }
    cfg.close = args.close;
    cfg.supersample = args.supersample;
    cfg.validate().map_err(|e| format!("{e} (from --supersample/--camera/--trolley)"))?;
    let t0 = std::time::Instant::now();
    match (args.count, args.approach) {
        (Some(_), Some(_)) => {
            Err("give either --count N (a dataset) or --approach FRAMES (a sequence), not both".into())
        }
        (None, None) => Err("nothing to do: give --count N for a dataset or --approach FRAMES for a sequence".into()),
        (Some(0), None) => Err("--count must be at least 1".into()),
        (Some(n), None) => {
            let mut bar = Progress::new("synth", !args.quiet);
            let s = write_dataset(&cfg, &args.out, n, args.seed, args.force, &mut |d, t| bar.update(d, t))?;
            println!(
                "wrote {} images to {} in {:.1} s ({:.0} ms render per image)",
                s.images,
                args.out.display(),
                t0.elapsed().as_secs_f64(),
                s.mean_render_s * 1e3
            );
            println!(
                "trolleys: {} labelled ({} idle, {} occupied); {} outdoor images",
                s.trolleys, s.idle, s.occupied, s.outdoor_images
            );
            println!(
                "images with 0/1/2/3 trolleys: {}/{}/{}/{}",
                s.images_by_count[0], s.images_by_count[1], s.images_by_count[2], s.images_by_count[3]
            );
            println!(
                "visibility <40%/40-80%/>80%: {}/{}/{}",
                s.by_visibility[0], s.by_visibility[1], s.by_visibility[2]
            );
            println!(
                "keypoints outside/occluded/visible: {}/{}/{}",
                s.keypoints_by_visibility[0], s.keypoints_by_visibility[1], s.keypoints_by_visibility[2]
            );
            let cats: Vec<String> = s.paper_categories.iter().map(|(k, v)| format!("{k} {v}")).collect();
            println!("paper categories (images): {}", cats.join(", "));
            Ok(())
        }
        (None, Some(f)) => {
            let mut bar = Progress::new("approach", !args.quiet);
            let seq = write_sequence(&cfg, &args.out, f, args.seed, args.force, &mut |d, t| bar.update(d, t))?;
            println!(
                "wrote {} frames ({:.2} s apart) to {} in {:.1} s; target trolley {} (idle), occupied trolley {}",
                seq.len(),
                seq.dt,
                args.out.display(),
                t0.elapsed().as_secs_f64(),
                seq.target,
                seq.distractor
            );
            Ok(())
        }
    }
}
