//! The `kp.json` input of `hpps locate`, and its JSON output: the keypoint
//! geometry alone, so anyone can check a pose by hand.
//!
//! Input format:
//!
//! ```json
//! {
//!   "keypoints": [
//!     {"id": 0, "u": 301.5, "v": 322.0, "conf": 0.91},
//!     {"id": 4, "u": 290.2, "v": 180.7, "conf": 0.85}
//!   ],
//!   "yaw_deg": 30.0,
//!   "yaw_frame": "robot",
//!   "yaw_sigma_deg": 3.0
//! }
//! ```
//!
//! - `keypoints`: `id` is the index into the trolley model's keypoints; `u`, `v`
//!   are pixels (pixel centres at integer coordinates, u right, v down); `conf` in
//!   [0, 1] weighs the keypoint (missing: 1).
//! - Orientation: **either** `yaw_deg` (with `yaw_frame` one of `robot` (default),
//!   `viewing_ray`, `optical_axis`, and optional `yaw_sigma_deg`, default 5) **or**
//!   `orientation`: the network's B-bin distribution (array of B ≥ 2 numbers, bin j
//!   centred on j·360/B degrees in the viewing-ray convention of
//!   [`crate::orientation`]), decoded with the log-parabola refinement.
//!
//! - Optional `stamp` (seconds) is copied into the output's header.
//! - The fields `hpps keypoints --json` adds (`box`, `center`, `scale`, `orientation_bin`,
//!   `orientation_prob`, `orientation_deg`, `orientation_refined_deg`) are accepted and
//!   ignored, so its output feeds `hpps locate` as it is (an array: one pose per entry).
//!
//! Output: see [`LocateOutput`]; the pose is in the robot frame (REP-105 `base_footprint`),
//! also as a `geometry_msgs/PoseWithCovarianceStamped`.
use crate::camera::CameraSetup;
use crate::error::{read_text, Error, Result};
use crate::geometry::{locate, GeometryParams, KeypointObs, Located, Rejection, YawFrame, YawInput};
use crate::orientation::decode_standard;
use crate::ros::{PoseWithCovarianceStamped, BASE_FOOTPRINT};
use crate::trolley::TrolleyModel;
use serde::{Deserialize, Serialize};
use std::path::Path;

fn one() -> f64 {
    1.0
}

/// Largest |`yaw_deg`| accepted.
pub const MAX_YAW_DEG: f64 = 720.0;

/// One keypoint entry of `kp.json`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct KpEntry {
    /// Index into the trolley model's keypoints.
    pub id: usize,
    /// Column, pixels (u right).
    pub u: f64,
    /// Row, pixels (v down).
    pub v: f64,
    /// Confidence in [0, 1], the keypoint's weight; 1 when missing.
    #[serde(default = "one")]
    pub conf: f64,
}

/// The whole `kp.json` document.
#[derive(Clone, Debug, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct KpFile {
    /// The detected keypoints.
    pub keypoints: Vec<KpEntry>,
    /// The orientation network's B-bin distribution (B ≥ 2, bin j centred on j·360/B degrees,
    /// viewing-ray convention); exclusive with `yaw_deg`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub orientation: Option<Vec<f64>>,
    /// Trolley yaw, degrees, CCW, in the convention of `yaw_frame`; exclusive with `orientation`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub yaw_deg: Option<f64>,
    /// What `yaw_deg` is relative to; `robot` when missing.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub yaw_frame: Option<YawFrame>,
    /// 1σ of `yaw_deg`, degrees; 5 when missing.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub yaw_sigma_deg: Option<f64>,
    /// When the keypoints were observed, seconds (copied to the output header).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub stamp: Option<f64>,
    /// What `hpps keypoints --json` writes beside the keypoints; not used here.
    #[serde(default, rename = "box", skip_serializing)]
    pub detection_box: Option<serde_json::Value>,
    /// Centre of the keypoint network's crop, pixels; ignored.
    #[serde(default, skip_serializing)]
    pub center: Option<serde_json::Value>,
    /// Size of that crop, in units of 200 px (HRNet's convention); ignored.
    #[serde(default, skip_serializing)]
    pub scale: Option<serde_json::Value>,
    /// Argmax bin of `orientation`; ignored (the bins are decoded here).
    #[serde(default, skip_serializing)]
    pub orientation_bin: Option<serde_json::Value>,
    /// Probability of that bin; ignored.
    #[serde(default, skip_serializing)]
    pub orientation_prob: Option<serde_json::Value>,
    /// Centre of that bin, degrees; ignored.
    #[serde(default, skip_serializing)]
    pub orientation_deg: Option<serde_json::Value>,
    /// The refined yaw `hpps keypoints` decoded, degrees; ignored.
    #[serde(default, skip_serializing)]
    pub orientation_refined_deg: Option<serde_json::Value>,
}

/// A rejected keypoint in the output.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RejectedKp {
    /// The keypoint's id.
    pub id: usize,
    /// Why it was rejected, in words.
    pub reason: String,
    /// The same reason, machine-readable.
    pub detail: Rejection,
}

/// What `hpps locate` prints.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct LocateOutput {
    /// Always `"base_footprint"` (REP-105: x forward, y left, z up; yaw CCW).
    pub frame: String,
    /// Trolley centre x, metres.
    pub x: f64,
    /// Trolley centre y, metres.
    pub y: f64,
    /// Yaw θ, radians, (−π, π].
    pub theta: f64,
    /// `theta` in degrees.
    pub theta_deg: f64,
    /// 1σ of `x`, metres.
    pub sigma_x: f64,
    /// 1σ of `y`, metres.
    pub sigma_y: f64,
    /// 1σ of `theta`, radians.
    pub sigma_theta: f64,
    /// Ids used for the position.
    pub used: Vec<usize>,
    /// The keypoints not used, with the reason.
    pub rejected: Vec<RejectedKp>,
    /// RMS disagreement between single-keypoint centre estimates, metres.
    pub spread: f64,
    /// Row-major 3×3 covariance of (x, y, θ).
    pub covariance: [[f64; 3]; 3],
    /// The same pose as a `geometry_msgs/PoseWithCovarianceStamped` in `base_footprint`.
    pub pose: PoseWithCovarianceStamped,
}

impl KpFile {
    /// Parses `kp.json` text; `path` is used in messages.
    pub fn from_json_str(text: &str, path: &Path) -> Result<Self> {
        let f: KpFile =
            serde_json::from_str(text).map_err(|e| Error::Parse { path: path.to_path_buf(), msg: e.to_string() })?;
        let err = |msg: String| Error::Parse { path: path.to_path_buf(), msg };
        match (&f.orientation, f.yaw_deg) {
            (Some(_), Some(_)) => return Err(err("give either \"orientation\" or \"yaw_deg\", not both".into())),
            (None, None) => return Err(err("missing orientation: give \"orientation\" (bins) or \"yaw_deg\"".into())),
            _ => {}
        }
        if f.orientation.is_some() && (f.yaw_frame.is_some() || f.yaw_sigma_deg.is_some()) {
            return Err(err("\"yaw_frame\"/\"yaw_sigma_deg\" only go with \"yaw_deg\"".into()));
        }
        if let Some(y) = f.yaw_deg {
            // Beyond a few turns the number is a mistake, and sin/cos of it are noise.
            if !(y.is_finite() && y.abs() <= MAX_YAW_DEG) {
                return Err(err(format!("yaw_deg must be an angle in degrees within ±{MAX_YAW_DEG}, got {y:e}")));
            }
        }
        if let Some(s) = f.yaw_sigma_deg {
            if !(s >= 0.0 && s.is_finite()) {
                return Err(err(format!("yaw_sigma_deg must be ≥ 0, got {s}")));
            }
        }
        if f.keypoints.is_empty() {
            return Err(err("\"keypoints\" is empty: at least one keypoint is needed".into()));
        }
        for (i, k) in f.keypoints.iter().enumerate() {
            if !(k.u.is_finite() && k.v.is_finite()) {
                return Err(err(format!("keypoints[{i}]: u and v must be finite numbers")));
            }
            if !(0.0..=1.0).contains(&k.conf) {
                return Err(err(format!("keypoints[{i}].conf must be in [0, 1], got {}", k.conf)));
            }
        }
        Ok(f)
    }

    /// Loads `kp.json`.
    pub fn load(path: &Path) -> Result<Self> {
        Self::from_json_str(&read_text(path)?, path)
    }

    /// Loads a file holding one kp.json object or an array of them (`hpps keypoints --json`).
    pub fn load_many(path: &Path) -> Result<Vec<Self>> {
        let text = read_text(path)?;
        if text.trim_start().starts_with('[') {
            let items: Vec<serde_json::Value> = serde_json::from_str(&text)
                .map_err(|e| Error::Parse { path: path.to_path_buf(), msg: e.to_string() })?;
            if items.is_empty() {
                return Err(Error::Parse {
                    path: path.to_path_buf(),
                    msg: "empty array: no keypoint sets".into(),
                });
            }
            items
                .iter()
                .enumerate()
                .map(|(i, v)| {
                    Self::from_json_str(&v.to_string(), path).map_err(|e| match e {
                        Error::Parse { path, msg } => Error::Parse { path, msg: format!("entry [{i}]: {msg}") },
                        e => e,
                    })
                })
                .collect()
        } else {
            Ok(vec![Self::from_json_str(&text, path)?])
        }
    }

    /// The yaw input this file describes.
    pub fn yaw_input(&self) -> Result<YawInput> {
        if let Some(bins) = &self.orientation {
            return Ok(decode_standard(bins)?.yaw_input());
        }
        let yaw = self.yaw_deg.ok_or_else(|| Error::invalid("yaw_deg", "missing"))?;
        Ok(YawInput {
            yaw: yaw.to_radians(),
            sigma: self.yaw_sigma_deg.unwrap_or(5.0).to_radians(),
            frame: self.yaw_frame.unwrap_or(YawFrame::Robot),
        })
    }

    /// The keypoints as observations.
    pub fn observations(&self) -> Vec<KeypointObs> {
        self.keypoints.iter().map(|k| KeypointObs::new(k.id, k.u, k.v, k.conf)).collect()
    }
}

/// Runs the geometry on a parsed file. Errors when no keypoint is usable, listing
/// every keypoint's reason.
pub fn locate_file(setup: &CameraSetup, model: &TrolleyModel, kp: &KpFile, p: &GeometryParams) -> Result<LocateOutput> {
    p.validate()?;
    let cam = &setup.camera;
    for (i, k) in kp.keypoints.iter().enumerate() {
        // Pixel centres at integer coordinates: the image spans [-0.5, width - 0.5].
        let inside = (-0.5..=cam.width as f64 - 0.5).contains(&k.u) && (-0.5..=cam.height as f64 - 0.5).contains(&k.v);
        if !inside {
            return Err(Error::invalid(
                format!("keypoints[{i}]"),
                format!("({}, {}) lies outside the camera's {}x{} image", k.u, k.v, cam.width, cam.height),
            ));
        }
    }
    let yaw = kp.yaw_input()?;
    let located: Located = locate(setup, model, &kp.observations(), &yaw, p);
    let rejected: Vec<RejectedKp> =
        located.rejections().into_iter().map(|(id, r)| RejectedKp { id, reason: r.to_string(), detail: r }).collect();
    let Some(est) = located.estimate else {
        let why: Vec<String> = rejected.iter().map(|r| format!("keypoint {}: {}", r.id, r.reason)).collect();
        return Err(Error::invalid("keypoints", format!("no usable keypoint ({})", why.join("; "))));
    };
    let covariance = est.covariance();
    Ok(LocateOutput {
        frame: BASE_FOOTPRINT.into(),
        covariance,
        pose: PoseWithCovarianceStamped::planar(&est.pose, &covariance, kp.stamp.unwrap_or(0.0), BASE_FOOTPRINT),
        x: est.pose.x,
        y: est.pose.y,
        theta: est.pose.theta,
        theta_deg: est.pose.theta.to_degrees(),
        sigma_x: est.sigma_x(),
        sigma_y: est.sigma_y(),
        sigma_theta: est.sigma_theta,
        used: est.used.clone(),
        rejected,
        spread: est.spread,
    })
}
