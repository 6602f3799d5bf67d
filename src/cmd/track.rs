//! `hpps track FRAMES_DIR --camera cam.toml`: the HPPS pipeline on your own image sequence.
//! Frames are the images in the folder in file-name order. Each frame's idle trolleys are
//! located, tracked across frames in the odometry frame and filtered by each track's MMAF.
//!
//! Time: each frame's stamp comes from `stamps.jsonl` (`--stamps`, else the one in FRAMES_DIR,
//! else the one beside `--odometry`, as `hpps synth --approach` writes them), one line per
//! frame `{"frame": "000012.png", "stamp": 12.43}`; without one, frame k is taken at k / `--fps`
//! seconds (said on stderr). Odometry (`--odometry odometry.jsonl`, see [`hpps::odometry`]):
//! one line per sample `{"stamp": s, "x": m, "y": m, "theta": rad}`, the robot's
//! `base_footprint` pose in `odom`, interpolated at each frame's stamp; a frame outside its
//! time range is an error naming the frame. An odometry file without stamps has one pose per
//! frame, in frame order. Without odometry the camera is static.
//!
//! Output: one JSON line per frame, each trolley's pose as a
//! `geometry_msgs/PoseWithCovarianceStamped` in `odom` and in `base_footprint`:
//! `{"frame": "000012.png", "stamp": 12.43, "detections": 2, "target": 1, "latency_ms": ..,
//!   "trolleys": [{"track": 1, "confirmed": true, "target": true, "hits": 5,
//!     "odom": {"header": {"stamp": {"sec": 12, "nanosec": 430000000}, "frame_id": "odom"},
//!              "pose": {"pose": {"position": {..}, "orientation": {..}}, "covariance": [36 numbers]}},
//!     "base_footprint": {..}}]}`.
use super::{CliResult, DeviceArgs, Progress};
use crate::annotate;
use crate::perception::NetworkArgs;
use hpps::odometry::{pose_at, read_odometry, read_stamps};
use hpps::output::{AtomicFile, OutputPlan};
use hpps::{CameraSetup, Pose2, TrolleyModel};
use hpps_models::nms::NmsConfig;
use std::io::Write;
use std::path::{Path, PathBuf};

/// `hpps track` options.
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
    /// Robot poses with stamps, JSON lines `{"stamp", "x", "y", "theta"}` (base_footprint in
    /// odom), interpolated at each frame's stamp; without it the camera is taken as static.
    #[arg(long)]
    pub odometry: Option<PathBuf>,
    /// Frame stamps, JSON lines `{"frame", "stamp"}`; default: stamps.jsonl in FRAMES_DIR, else
    /// beside --odometry.
    #[arg(long)]
    pub stamps: Option<PathBuf>,
    /// Frame rate assumed when there are no stamps: frame k is at k / fps seconds.
    #[arg(long, default_value_t = 10.0)]
    pub fps: f64,
    /// Write the JSON lines here instead of standard output.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Replace the --out file if it exists.
    #[arg(long)]
    pub force: bool,
    /// Frames whose size differs from the camera file's width x height are refused; with this
    /// flag the intrinsics are scaled to the frames' size instead (the same lens, resized images).
    #[arg(long)]
    pub scale_intrinsics: bool,
    /// The networks to load.
    #[command(flatten)]
    pub nets: NetworkArgs,
    /// The adapter, precision and autotune options.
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

fn name_of(p: &Path) -> String {
    p.file_name().map(|n| n.to_string_lossy().to_string()).unwrap_or_default()
}

/// Each frame's stamp: from the stamps file, else k / fps.
fn stamps(a: &Args, frames: &[PathBuf]) -> Result<Vec<f64>, Box<dyn std::error::Error>> {
    let beside_odometry = a.odometry.as_ref().map(|o| o.with_file_name("stamps.jsonl"));
    let file = a
        .stamps
        .clone()
        .or_else(|| [Some(a.frames.join("stamps.jsonl")), beside_odometry].into_iter().flatten().find(|p| p.exists()));
    match file {
        Some(p) => {
            let by_name: std::collections::HashMap<String, f64> =
                read_stamps(&p)?.into_iter().map(|s| (s.frame, s.stamp)).collect();
            let v = frames
                .iter()
                .map(|f| {
                    by_name
                        .get(&name_of(f))
                        .copied()
                        .ok_or_else(|| format!("{}: no stamp for frame {}", p.display(), name_of(f)))
                })
                .collect::<Result<Vec<f64>, _>>()?;
            if let Some(k) = (1..v.len()).find(|&k| v[k] < v[k - 1]) {
                return Err(format!(
                    "{}: `{}` is stamped {} s, before `{}` at {} s (frames run in file-name order)",
                    p.display(),
                    name_of(&frames[k]),
                    v[k],
                    name_of(&frames[k - 1]),
                    v[k - 1]
                )
                .into());
            }
            Ok(v)
        }
        None => {
            if !(a.fps.is_finite() && a.fps > 0.0) {
                return Err(format!("--fps must be a finite number > 0, got {}", a.fps).into());
            }
            eprintln!("note: no stamps.jsonl in {}: frame k is taken at k / {} s (--fps)", a.frames.display(), a.fps);
            Ok((0..frames.len()).map(|k| k as f64 / a.fps).collect())
        }
    }
}

/// Robot pose per frame: time-stamped odometry interpolated at each frame's stamp, or (a file
/// without stamps) one pose per frame in frame order.
pub fn odometry(path: &Path, frames: &[PathBuf], stamps: &[f64]) -> Result<Vec<Pose2>, Box<dyn std::error::Error>> {
    let text = std::fs::read_to_string(path).map_err(|e| format!("{}: {e}", path.display()))?;
    let first = text.lines().find(|l| !l.trim().is_empty()).unwrap_or("");
    let stamped = serde_json::from_str::<serde_json::Value>(first).ok().is_some_and(|v| v.get("stamp").is_some());
    if stamped {
        let samples = read_odometry(path)?;
        let (t0, t1) = (samples[0].stamp, samples[samples.len() - 1].stamp);
        return Ok(frames
            .iter()
            .zip(stamps)
            .map(|(f, &t)| {
                pose_at(&samples, t).ok_or_else(|| {
                    format!(
                        "frame {} at stamp {t} s is outside the odometry in {} ({t0} .. {t1} s)",
                        name_of(f),
                        path.display()
                    )
                })
            })
            .collect::<Result<Vec<Pose2>, _>>()?);
    }
    eprintln!("note: {} has no stamps: one pose per frame, in frame order", path.display());
    let mut poses = vec![];
    for (i, line) in text.lines().enumerate().filter(|(_, l)| !l.trim().is_empty()) {
        let v: serde_json::Value =
            serde_json::from_str(line).map_err(|e| format!("{}:{}: not JSON: {e}", path.display(), i + 1))?;
        let f = |k: &str| match v.get(k) {
            Some(x) => x
                .as_f64()
                .filter(|f| f.is_finite())
                .ok_or_else(|| format!("{}:{}: `{k}` must be a finite number, got {x}", path.display(), i + 1)),
            None => Err(format!("{}:{}: missing number `{k}`", path.display(), i + 1)),
        };
        poses.push(Pose2::new(f("x")?, f("y")?, f("theta")?));
    }
    if poses.len() != frames.len() {
        return Err(format!("{}: {} poses for {} frames", path.display(), poses.len(), frames.len()).into());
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

/// Runs `hpps track`.
pub fn run(a: Args) -> CliResult {
    let mut plan = OutputPlan::new(a.force).input("--camera", &a.camera);
    for p in [&a.trolley, &a.odometry, &a.stamps, &a.nets.orientation].into_iter().flatten() {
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
    let stamps = stamps(&a, &frames)?;
    let odo = match &a.odometry {
        Some(p) => odometry(p, &frames, &stamps)?,
        None => vec![Pose2::new(0.0, 0.0, 0.0); frames.len()],
    };
    let gpu = a.device.open()?;
    let mut perception = a.nets.load(&gpu, setup, model, NmsConfig::default())?;
    // The file appears only once the whole run succeeded; a failed run leaves nothing.
    let mut file = a.out.as_deref().map(|p| AtomicFile::create(p, a.force)).transpose()?;
    let result = match file.as_mut() {
        Some(f) => run_frames(&frames, &stamps, &odo, &mut perception, &gpu, f),
        None => run_frames(&frames, &stamps, &odo, &mut perception, &gpu, &mut std::io::stdout()),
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
    stamps: &[f64],
    odo: &[Pose2],
    perception: &mut hpps_models::perception::Perception,
    gpu: &hpps_runtime::Gpu,
    out: &mut dyn Write,
) -> CliResult {
    let mut progress = Progress::new("track", frames.len() > 1);
    for (k, path) in frames.iter().enumerate() {
        let img = annotate::to_runtime(&annotate::load_rgba(path)?)?;
        let t0 = std::time::Instant::now();
        let (fr, tracks) = perception.process_frame(&img, odo[k], stamps[k])?;
        if k == 0 {
            super::note_software_cost(gpu, "the first frame", t0.elapsed().as_secs_f64());
        }
        let trolleys: Vec<serde_json::Value> = tracks
            .iter()
            .map(|t| {
                serde_json::json!({"track": t.track, "confirmed": t.confirmed, "target": t.target, "hits": t.hits,
                    "odom": t.to_ros_odom(), "base_footprint": t.to_ros_base()})
            })
            .collect();
        let line = serde_json::json!({
            "frame": name_of(path),
            "stamp": stamps[k],
            "detections": fr.detections.len(),
            "target": tracks.iter().find(|t| t.target).map(|t| t.track),
            "trolleys": trolleys,
            "latency_ms": fr.detect_ms + fr.pose_ms + fr.geometry_ms,
        });
        writeln!(out, "{line}")?;
        progress.update(k + 1, frames.len());
    }
    Ok(())
}
