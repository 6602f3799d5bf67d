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
use hpps::output::{AtomicFile, OutputPlan};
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
    /// Frames whose size differs from the camera file's width x height are refused; with this
    /// flag the intrinsics are scaled to the frames' size instead (the same lens, resized images).
    #[arg(long)]
    pub scale_intrinsics: bool,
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
pub fn odometry(path: &Path, stamps: Option<&Path>, frames: &[PathBuf]) -> Result<Vec<Pose2>, String> {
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
        let f = |k: &str| match v.get(k) {
            None => Err(format!("{}:{}: missing number `{k}`", path.display(), i + 1)),
            Some(x) => {
                x.as_f64().ok_or_else(|| format!("{}:{}: `{k}` must be a number, got {x}", path.display(), i + 1))
            }
        };
        poses.push(Pose2::new(f("x")?, f("y")?, f("theta")?));
    }
    if poses.len() != frames {
        return Err(format!("{}: {} poses for {frames} frames", path.display(), poses.len()));
    }
    Ok(poses)
}

/// The frames' common size, read from their headers (no decoding).
fn frame_size(frames: &[PathBuf]) -> Result<(u32, u32), String> {
    let mut size = None;
    for p in frames {
        let wh = annotate::dimensions(p).map_err(|e| e.to_string())?;
        match size {
            None => size = Some((p, wh)),
            Some((first, s)) if s != wh => {
                return Err(format!(
                    "{}: {}x{} differs from {} ({}x{}); all frames must have the same size",
                    p.display(),
                    wh.0,
                    wh.1,
                    first.display(),
                    s.0,
                    s.1
                ))
            }
            Some(_) => {}
        }
    }
    Ok(size.map(|(_, s)| s).unwrap_or((0, 0)))
}

/// The camera for frames of `size`: the file's own when the sizes agree, scaled intrinsics
/// when asked for, else an error (a resized frame with unscaled intrinsics gives wrong poses).
fn camera_for(mut setup: CameraSetup, size: (u32, u32), scale: bool, camera: &Path) -> Result<CameraSetup, String> {
    let c = &mut setup.camera;
    if (c.width, c.height) == size {
        return Ok(setup);
    }
    if !scale {
        return Err(format!(
            "the frames are {}x{} but {} describes a {}x{} camera; pass frames of the camera's size, \
             or --scale-intrinsics if they are the same lens resized",
            size.0,
            size.1,
            camera.display(),
            c.width,
            c.height
        ));
    }
    let (sx, sy) = (size.0 as f64 / c.width as f64, size.1 as f64 / c.height as f64);
    // Pixel-centre convention: scale about the image corner (-0.5, -0.5).
    c.fx *= sx;
    c.fy *= sy;
    c.cx = (c.cx + 0.5) * sx - 0.5;
    c.cy = (c.cy + 0.5) * sy - 0.5;
    (c.width, c.height) = size;
    setup.validate().map_err(|e| e.to_string())?;
    Ok(setup)
}

pub fn run(a: Args) -> CliResult {
    let mut plan = OutputPlan::new(a.force).input("--camera", &a.camera);
    for p in [&a.trolley, &a.odometry, &a.nets.orientation].into_iter().flatten() {
        plan = plan.input("an input file", p);
    }
    plan = plan.input("--detector", &a.nets.detector).input("--keypoints", &a.nets.keypoints);
    let frames = frames_in(&a.frames)?;
    for f in &frames {
        plan = plan.input("a frame", f);
    }
    if let Some(p) = &a.out {
        plan.output("--out", p)?;
    }
    let size = frame_size(&frames)?;
    let setup = camera_for(CameraSetup::load(&a.camera)?, size, a.scale_intrinsics, &a.camera)?;
    let model = match &a.trolley {
        Some(p) => TrolleyModel::load(p)?,
        None => TrolleyModel::default(),
    };
    let odo = match &a.odometry {
        Some(p) => odometry(p, a.stamps.as_deref(), &frames)?,
        None => vec![Pose2::new(0.0, 0.0, 0.0); frames.len()],
    };
    let gpu = a.device.open()?;
    let mut perception = a.nets.load(&gpu, setup, model, NmsConfig::default())?;
    // The file appears only once the whole run succeeded; a failed run leaves nothing.
    let mut file = a.out.as_deref().map(|p| AtomicFile::create(p, a.force)).transpose()?;
    let result = match file.as_mut() {
        Some(f) => run_frames(&frames, &odo, &mut perception, f),
        None => run_frames(&frames, &odo, &mut perception, &mut std::io::stdout()),
    };
    match (result, file, &a.out) {
        (Ok(()), Some(f), _) => Ok(f.commit()?),
        (Ok(()), None, _) => Ok(()),
        (Err(e), Some(_), Some(p)) => Err(format!("{e}; nothing was written to {}", p.display()).into()),
        (Err(e), _, _) => Err(e),
    }
}

fn run_frames(
    frames: &[PathBuf],
    odo: &[Pose2],
    perception: &mut hpps_models::perception::Perception,
    out: &mut dyn Write,
) -> CliResult {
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
