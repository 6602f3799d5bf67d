//! `hpps locate`: the keypoint geometry alone. Reads a camera file, a trolley model
//! and a `kp.json` of detected keypoints plus an orientation, and prints the
//! trolley pose in the robot base frame as JSON, so anyone can check it by hand.
//!
//! kp.json format (see `hpps::kpfile` for the full description):
//! `{"keypoints": [{"id": 0, "u": 301.5, "v": 322.0, "conf": 0.91}, ...],`
//! then either `"yaw_deg": 30.0` (+ optional `"yaw_frame"`: `robot` | `viewing_ray`
//! | `optical_axis`, `"yaw_sigma_deg"`) or `"orientation": [p_0, ..., p_{B-1}]}`.
use super::CliResult;
use hpps::camera::CameraSetup;
use hpps::geometry::GeometryParams;
use hpps::kpfile::{locate_file, KpFile};
use hpps::trolley::TrolleyModel;
use std::path::PathBuf;

const KP_HELP: &str = "\
kp.json holds the detected keypoints and the trolley orientation:

  {
    \"keypoints\": [
      {\"id\": 0, \"u\": 301.5, \"v\": 322.0, \"conf\": 0.91},
      {\"id\": 4, \"u\": 290.2, \"v\": 180.7, \"conf\": 0.85}
    ],
    \"yaw_deg\": 30.0,
    \"yaw_frame\": \"robot\",
    \"yaw_sigma_deg\": 3.0
  }

  id    index into the trolley model's keypoints (default model: 0/1 front-left/right
        wheel, 2/3 rear-left/right wheel, 4/5 left/right handle end)
  u, v  pixel coordinates, pixel centres at integers, u right, v down
  conf  detector confidence in [0, 1] (default 1); below --min-conf it is rejected

Orientation: either \"yaw_deg\" with \"yaw_frame\" = robot (default; trolley yaw in
the robot base frame), viewing_ray (relative to the ray from the camera to the
trolley) or optical_axis, or \"orientation\": the network's B-bin distribution
[p_0, ..., p_{B-1}], bin j centred on j*360/B degrees, viewing-ray convention.

Optional \"stamp\" (seconds) goes to the output header. The output of
`hpps keypoints --json` is accepted as it is (its box/center/scale fields are
ignored); an array of entries gives an array of poses.

Output: JSON with x, y (m), theta (rad, CCW, 0 = trolley front along robot +x),
their 1-sigma uncertainties, the 3x3 (x, y, theta) covariance, the keypoints used
and each rejected keypoint with its reason, and \"pose\": the same as a
geometry_msgs/PoseWithCovarianceStamped (row-major 6x6 covariance over x, y, z,
roll, pitch, yaw). Frame: base_footprint (REP-105: x forward, y left, z up).
Examples: configs/camera.toml, configs/trolley.toml, configs/kp_example.json.";

/// `hpps locate` options.
#[derive(clap::Args, Debug)]
#[command(after_long_help = KP_HELP)]
pub struct Args {
    /// Camera file (intrinsics and mount), TOML; see configs/camera.toml.
    #[arg(long)]
    pub camera: PathBuf,
    /// Trolley model, TOML; default: the built-in 6-keypoint airport trolley.
    #[arg(long)]
    pub trolley: Option<PathBuf>,
    /// Detected keypoints and orientation, JSON (format: see --help).
    #[arg(long)]
    pub keypoints: PathBuf,
    /// Keypoints below this confidence are rejected.
    #[arg(long, default_value_t = 0.2)]
    pub min_conf: f64,
    /// Assumed keypoint pixel noise (1 sigma) for the uncertainty estimate.
    #[arg(long, default_value_t = 1.5)]
    pub pixel_sigma: f64,
}

/// Runs `hpps locate`.
pub fn run(args: Args) -> CliResult {
    let setup = CameraSetup::load(&args.camera)?;
    let model = match &args.trolley {
        Some(p) => TrolleyModel::load(p)?,
        None => TrolleyModel::default(),
    };
    let kps = KpFile::load_many(&args.keypoints)?;
    if !(0.0..=1.0).contains(&args.min_conf) {
        return Err(format!("--min-conf must be a number in [0, 1], got {}", args.min_conf).into());
    }
    if !(args.pixel_sigma >= 0.0 && args.pixel_sigma.is_finite()) {
        return Err(format!("--pixel-sigma must be >= 0, got {}", args.pixel_sigma).into());
    }
    let params = GeometryParams {
        min_conf: args.min_conf,
        pixel_sigma: args.pixel_sigma,
        ..Default::default()
    };
    let mut outs = vec![];
    for (i, kp) in kps.iter().enumerate() {
        let which = if kps.len() > 1 { format!(" entry [{i}]") } else { String::new() };
        outs.push(
            locate_file(&setup, &model, kp, &params)
                .map_err(|e| format!("{}{which}: {e}", args.keypoints.display()))?,
        );
    }
    let text =
        if outs.len() == 1 { serde_json::to_string_pretty(&outs[0])? } else { serde_json::to_string_pretty(&outs)? };
    println!("{text}");
    Ok(())
}
