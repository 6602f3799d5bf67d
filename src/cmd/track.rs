//! `hpps track FRAMES_DIR --camera cam.toml`: the HPPS pipeline on your own image sequence.
//! Frames are the images in the folder in file-name order. Each frame's idle trolleys are
//! located, tracked across frames (world frame: odometry from `--odometry`, else a static
//! camera) and filtered by each track's MMAF. Writes one JSON line per frame:
//! `{"frame": "000012.png", "target": 1, "trolleys": [{"track": 1, "confirmed": true,
//!   "x": .., "y": .., "theta": .., "frame_of_reference": "world"}]}`.
//! The `--odometry` file is `odometry.jsonl` as `hpps synth --approach` writes it
//! (`hpps::odometry`): time-stamped robot base poses in the `odom` frame, interpolated at each
//! frame's stamp from `--stamps` (default: `stamps.jsonl` beside the odometry file). A file
//! without stamps has one line per frame, `{"x": .., "y": .., "theta": ..}`.
use super::{CliResult, DeviceArgs};
use crate::annotate;
use crate::perception::NetworkArgs;
use hpps::tracker::{Tracker, TrackerParams};
use hpps::{CameraSetup, Pose2, TrolleyModel};
use hpps_models::nms::NmsConfig;
use std::io::Write;
use std::path::{Path, PathBuf};

#[derive(clap::Args)]
pub struct Args {
    /// Folder of frames (png, jpg, bmp), processed in file-name order.
    pub frames: PathBuf,
    /// Camera intrinsics and mount (TOML, as configs/camera.toml).
    #[arg(long)]
    pub camera: PathBuf,
    /// Trolley model (TOML); default: the built-in 6-keypoint model.
    #[arg(long)]
    pub trolley: Option<PathBuf>,
    /// Robot odometry (`odometry.jsonl`: time-stamped poses, or one pose per frame); without it
    /// the camera is taken as static.
    #[arg(long)]
    pub odometry: Option<PathBuf>,
    /// Frame stamps (`stamps.jsonl`); default: the one beside --odometry.
    #[arg(long)]
    pub stamps: Option<PathBuf>,
    /// Write the JSON lines here instead of standard output.
    #[arg(long)]
    pub out: Option<PathBuf>,
    #[arg(long)]
    pub force: bool,
    #[command(flatten)]
    pub nets: NetworkArgs,
    #[command(flatten)]
    pub device: DeviceArgs,
}

fn frames_in(dir: &Path) -> Result<Vec<PathBuf>, String> {
    let rd = std::fs::read_dir(dir).map_err(|e| format!("{}: cannot read folder: {e}", dir.display()))?;
    let mut v: Vec<PathBuf> = rd
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| {
            matches!(
                p.extension().and_then(|e| e.to_str()).map(|e| e.to_ascii_lowercase()).as_deref(),
                Some("png" | "jpg" | "jpeg" | "bmp")
            )
        })
        .collect();
    v.sort();
    if v.is_empty() {
        return Err(format!("{}: no png, jpg or bmp images", dir.display()));
    }
    Ok(v)
}

/// Robot pose per frame: time-stamped odometry interpolated at the frames' stamps, or one pose
/// per frame when the file has no stamps.
fn odometry(path: &Path, stamps: Option<&Path>, frames: &[PathBuf]) -> Result<Vec<Pose2>, String> {
    let text = std::fs::read_to_string(path).map_err(|e| format!("{}: {e}", path.display()))?;
    let first = text.lines().find(|l| !l.trim().is_empty()).unwrap_or("");
    if serde_json::from_str::<serde_json::Value>(first).ok().and_then(|v| v.get("stamp").cloned()).is_some() {
        let samples = hpps::odometry::read_odometry(path).map_err(|e| e.to_string())?;
        let sp = stamps.map(Path::to_path_buf).unwrap_or_else(|| path.with_file_name("stamps.jsonl"));
        let st = hpps::odometry::read_stamps(&sp)
            .map_err(|e| format!("{e} (frame stamps for the odometry; see --stamps)"))?;
        let by_name: std::collections::HashMap<&str, f64> = st.iter().map(|s| (s.frame.as_str(), s.stamp)).collect();
        return frames
            .iter()
            .map(|f| {
                let name = f.file_name().map(|n| n.to_string_lossy().to_string()).unwrap_or_default();
                let t = *by_name
                    .get(name.as_str())
                    .ok_or_else(|| format!("{}: no stamp for frame {name}", sp.display()))?;
                hpps::odometry::pose_at(&samples, t).ok_or_else(|| {
                    format!("{}: frame {name} at stamp {t} is outside the odometry's time span", path.display())
                })
            })
            .collect();
    }
    let frames = frames.len();
    let mut poses = vec![];
    for (i, line) in text.lines().enumerate().filter(|(_, l)| !l.trim().is_empty()) {
        let v: serde_json::Value =
            serde_json::from_str(line).map_err(|e| format!("{}:{}: not JSON: {e}", path.display(), i + 1))?;
        let f = |k: &str| {
            v.get(k)
                .and_then(|x| x.as_f64())
                .ok_or_else(|| format!("{}:{}: missing number `{k}`", path.display(), i + 1))
        };
        poses.push(Pose2::new(f("x")?, f("y")?, f("theta")?));
    }
    if poses.len() != frames {
        return Err(format!("{}: {} poses for {frames} frames", path.display(), poses.len()));
    }
    Ok(poses)
}

pub fn run(a: Args) -> CliResult {
    let frames = frames_in(&a.frames)?;
    let setup = CameraSetup::load(&a.camera)?;
    let model = match &a.trolley {
        Some(p) => TrolleyModel::load(p)?,
        None => TrolleyModel::default(),
    };
    let odo = match &a.odometry {
        Some(p) => odometry(p, a.stamps.as_deref(), &frames)?,
        None => vec![Pose2::new(0.0, 0.0, 0.0); frames.len()],
    };
    let mut out: Box<dyn Write> = match &a.out {
        Some(p) => {
            if p.exists() && !a.force {
                return Err(format!("{} already exists; pass --force to overwrite", p.display()).into());
            }
            Box::new(std::fs::File::create(p).map_err(|e| format!("{}: {e}", p.display()))?)
        }
        None => Box::new(std::io::stdout()),
    };
    let gpu = a.device.open()?;
    let mut perception = a.nets.load(&gpu, setup, model, NmsConfig::default())?;
    let params = TrackerParams::default();
    let mut tracker = Tracker::new(params);
    for (k, path) in frames.iter().enumerate() {
        let img = annotate::to_runtime(&annotate::load_rgba(path)?)?;
        let fr = perception.frame(&img)?;
        let poses: Vec<Pose2> = fr.idle.iter().filter_map(|t| t.estimate.as_ref().map(|e| e.pose)).collect();
        tracker.update(odo[k], &poses);
        let trolleys: Vec<serde_json::Value> = tracker
            .tracks()
            .iter()
            .map(|t| {
                serde_json::json!({"track": t.id, "confirmed": t.confirmed(&params), "hits": t.hits,
                    "x": t.pose.x, "y": t.pose.y, "theta": t.pose.theta, "frame_of_reference": "world"})
            })
            .collect();
        let line = serde_json::json!({
            "frame": path.file_name().map(|n| n.to_string_lossy().to_string()),
            "detections": fr.detections.len(),
            "target": tracker.target().map(|t| t.id),
            "trolleys": trolleys,
            "latency_ms": fr.detect_ms + fr.pose_ms + fr.geometry_ms,
        });
        writeln!(out, "{line}")?;
    }
    Ok(())
}
